// Convolution, GroupNorm and residual join of the vision encoder (see exec_conv.h for the
// order every path follows). The SIMD code is written once with GCC/Clang vector types and
// compiled per target: lanes never interact, so each clone performs exactly the scalar
// sequence of IEEE operations per element (the runtime is built with -ffp-contract=off, so
// no multiply-add is fused).
#include "exec_conv.h"

#include <cmath>
#include <cstring>

// The vector helpers below are always inlined, so their by-value vector types never cross a
// call boundary whose ABI would differ between clones.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

namespace smodp::runtime::exec {
namespace {

#define SMODP_INLINE inline __attribute__((always_inline))
#if defined(__x86_64__)
#define SMODP_TARGET_AVX2 __attribute__((target("avx2")))
#define SMODP_TARGET_AVX512 __attribute__((target("avx512f")))
#endif

typedef float F8 __attribute__((vector_size(32)));
typedef float F16 __attribute__((vector_size(64)));
typedef float F4 __attribute__((vector_size(16)));
typedef double D4 __attribute__((vector_size(32)));

template <class V>
constexpr int lanes() {
  return static_cast<int>(sizeof(V) / sizeof(float));
}

template <class V>
SMODP_INLINE V load(const float* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}

template <class V>
SMODP_INLINE void store(float* p, V v) {
  std::memcpy(p, &v, sizeof(V));
}

template <class V>
SMODP_INLINE V splat(float s) {
  V v;
  for (int i = 0; i < lanes<V>(); ++i) v[i] = s;
  return v;
}

// Zero-padded copy of `in` in the layout of exec_conv.h; the slack after each channel's data
// is zeroed too, so the dropped columns read defined values.
void prepare(const float* in, int cin, int side, int stride, const ConvGeometry& g, float* pad) {
  for (int ci = 0; ci < cin; ++ci) {
    const float* src = in + static_cast<long>(ci) * side * side;
    float* dst = pad + ci * g.ci_stride;
    if (stride == 1) {
      const int row = g.row;
      std::memset(dst, 0, sizeof(float) * row);
      for (int y = 0; y < side; ++y) {
        float* d = dst + static_cast<long>(y + 1) * row;
        d[0] = 0.0f;
        std::memcpy(d + 1, src + static_cast<long>(y) * side, sizeof(float) * side);
        d[side + 1] = 0.0f;
      }
      std::memset(dst + static_cast<long>(side + 1) * row, 0, sizeof(float) * row);
    } else {
      for (int ky = 0; ky < 3; ++ky)
        for (int p = 0; p < 2; ++p) {
          float* plane = dst + (ky * 2 + p) * g.phase;
          for (int oy = 0; oy < g.out_side; ++oy) {
            const int sy = 2 * oy + ky - 1;  // source row of padded row 2 oy + ky
            float* d = plane + static_cast<long>(oy) * g.row;
            if (sy < 0 || sy >= side) {
              std::memset(d, 0, sizeof(float) * g.row);
              continue;
            }
            const float* s = src + static_cast<long>(sy) * side;
            for (int j = 0; j < g.row; ++j) {
              const int sx = 2 * j + p - 1;
              d[j] = sx >= 0 && sx < side ? s[sx] : 0.0f;
            }
          }
        }
    }
    std::memset(dst + g.prepared, 0, sizeof(float) * (g.ci_stride - g.prepared));
  }
}

struct ConvArgs {
  const float* pad;
  const ConvGeometry* g;
  int cin;
  const float* w;
  const float* bias;
  int cout;
  float* flat;
};

// CB output channels x two vectors of flat outputs at a time: each input load feeds CB
// multiply-adds, each weight broadcast two.
template <class V, int CB>
SMODP_INLINE void conv_block(const ConvArgs& a, int co0) {
  constexpr int L = lanes<V>();
  const ConvGeometry& g = *a.g;
  const long wstride = static_cast<long>(a.cin) * 9;
  const float* w0 = a.w + co0 * wstride;
  for (long q0 = 0; q0 < g.flat; q0 += 2 * L) {
    V acc[CB][2];
    for (int j = 0; j < CB; ++j) acc[j][0] = acc[j][1] = splat<V>(a.bias[co0 + j]);
    for (int ci = 0; ci < a.cin; ++ci) {
      const float* s = a.pad + ci * g.ci_stride + q0;
      const float* wc = w0 + ci * 9;
      for (int t = 0; t < 9; ++t) {
        const V x0 = load<V>(s + g.taps[t]);
        const V x1 = load<V>(s + g.taps[t] + L);
        for (int j = 0; j < CB; ++j) {
          const V wv = splat<V>(wc[j * wstride + t]);
          acc[j][0] = acc[j][0] + x0 * wv;
          acc[j][1] = acc[j][1] + x1 * wv;
        }
      }
    }
    for (int j = 0; j < CB; ++j) {
      float* f = a.flat + (co0 + j) * g.flat + q0;
      store<V>(f, acc[j][0]);
      store<V>(f + L, acc[j][1]);
    }
  }
}

template <class V>
SMODP_INLINE void conv_vec(const ConvArgs& a) {
  int co = 0;
  for (; co + 4 <= a.cout; co += 4) conv_block<V, 4>(a, co);
  switch (a.cout - co) {
    case 3:
      conv_block<V, 3>(a, co);
      break;
    case 2:
      conv_block<V, 2>(a, co);
      break;
    case 1:
      conv_block<V, 1>(a, co);
      break;
    default:
      break;
  }
}

void conv_generic(const ConvArgs& a) {
  conv_vec<F8>(a);
}
#if defined(__x86_64__)
SMODP_TARGET_AVX2 void conv_avx2(const ConvArgs& a) {
  conv_vec<F8>(a);
}
SMODP_TARGET_AVX512 void conv_avx512(const ConvArgs& a) {
  conv_vec<F16>(a);
}
#endif

// The reference: one output at a time, the order of exec_conv.h written out.
void conv_scalar(const ConvArgs& a, float* out) {
  const ConvGeometry& g = *a.g;
  const int os = g.out_side;
  for (int co = 0; co < a.cout; ++co)
    for (int oy = 0; oy < os; ++oy)
      for (int ox = 0; ox < os; ++ox) {
        const long q = static_cast<long>(oy) * g.row + ox;
        float acc = a.bias[co];
        for (int ci = 0; ci < a.cin; ++ci) {
          const float* s = a.pad + ci * g.ci_stride + q;
          const float* k = a.w + (static_cast<long>(co) * a.cin + ci) * 9;
          for (int t = 0; t < 9; ++t) acc = acc + k[t] * s[g.taps[t]];
        }
        out[(static_cast<long>(co) * os + oy) * os + ox] = acc;
      }
}

// Group statistics and the affine/ReLU pass, lane-parallel in the order of exec_conv.h.
template <class V>
SMODP_INLINE void group_norm_vec(float* x, int channels, long plane, int groups, const float* gamma,
                                 const float* beta, bool relu) {
  constexpr int L = lanes<V>();
  const int per = channels / groups;
  auto reduce = [](D4 lo, D4 hi) {
    return ((lo[0] + hi[0]) + (lo[2] + hi[2])) + ((lo[1] + hi[1]) + (lo[3] + hi[3]));
  };
  for (int gi = 0; gi < groups; ++gi) {
    float* base = x + static_cast<long>(gi) * per * plane;
    const long n = per * plane;
    const long body = n & ~7L;
    D4 lo = {0, 0, 0, 0}, hi = {0, 0, 0, 0};
    for (long i = 0; i < body; i += 8) {
      lo += __builtin_convertvector(load<F4>(base + i), D4);
      hi += __builtin_convertvector(load<F4>(base + i + 4), D4);
    }
    for (long i = body; i < n; ++i) (i & 4 ? hi : lo)[i & 3] += base[i];
    const double mean = reduce(lo, hi) / static_cast<double>(n);
    const D4 mv = {mean, mean, mean, mean};
    lo = D4{0, 0, 0, 0};
    hi = D4{0, 0, 0, 0};
    for (long i = 0; i < body; i += 8) {
      const D4 d0 = __builtin_convertvector(load<F4>(base + i), D4) - mv;
      const D4 d1 = __builtin_convertvector(load<F4>(base + i + 4), D4) - mv;
      lo += d0 * d0;
      hi += d1 * d1;
    }
    for (long i = body; i < n; ++i) {
      const double d = base[i] - mean;
      (i & 4 ? hi : lo)[i & 3] += d * d;
    }
    const double var = reduce(lo, hi) / static_cast<double>(n);
    const float m = static_cast<float>(mean);
    const float inv = static_cast<float>(1.0 / std::sqrt(var + 1e-5));
    for (int ch = 0; ch < per; ++ch) {
      const int c = gi * per + ch;
      float* p = base + ch * plane;
      const float s = inv * gamma[c], b = beta[c];
      const V mv8 = splat<V>(m), sv = splat<V>(s), bv = splat<V>(b), zero = splat<V>(0.0f);
      long i = 0;
      for (; i + L <= plane; i += L) {
        V v = (load<V>(p + i) - mv8) * sv + bv;
        if (relu) v = v < zero ? zero : v;
        store<V>(p + i, v);
      }
      for (; i < plane; ++i) {
        const float v = (p[i] - m) * s + b;
        p[i] = relu && v < 0.0f ? 0.0f : v;
      }
    }
  }
}

template <class V>
SMODP_INLINE void add_relu_vec(float* y, const float* t, long n) {
  constexpr int L = lanes<V>();
  const V zero = splat<V>(0.0f);
  long i = 0;
  for (; i + L <= n; i += L) {
    const V v = load<V>(y + i) + load<V>(t + i);
    store<V>(y + i, v < zero ? zero : v);
  }
  for (; i < n; ++i) {
    const float v = y[i] + t[i];
    y[i] = v < 0.0f ? 0.0f : v;
  }
}

void group_norm_generic(float* x, int channels, long plane, int groups, const float* gamma,
                        const float* beta, bool relu) {
  group_norm_vec<F8>(x, channels, plane, groups, gamma, beta, relu);
}
void add_relu_generic(float* y, const float* t, long n) {
  add_relu_vec<F8>(y, t, n);
}
#if defined(__x86_64__)
SMODP_TARGET_AVX2 void group_norm_avx2(float* x, int channels, long plane, int groups,
                                       const float* gamma, const float* beta, bool relu) {
  group_norm_vec<F8>(x, channels, plane, groups, gamma, beta, relu);
}
SMODP_TARGET_AVX2 void add_relu_avx2(float* y, const float* t, long n) {
  add_relu_vec<F8>(y, t, n);
}
#endif

bool x86_wide(KernelPath path) {
#if defined(__x86_64__)
  return path == KernelPath::kAvx2 || path == KernelPath::kAvx512Vnni;
#else
  (void)path;
  return false;
#endif
}

}  // namespace

void conv3x3(KernelPath path, const float* in, int cin, int side, const float* w, const float* bias,
             int cout, int stride, float* pad, float* flat, float* out) {
  const ConvGeometry g = conv_geometry(side, stride);
  prepare(in, cin, side, stride, g, pad);
  const ConvArgs a{pad, &g, cin, w, bias, cout, flat};
  switch (path) {
    case KernelPath::kScalar:
      conv_scalar(a, out);
      return;
#if defined(__x86_64__)
    case KernelPath::kAvx2:
      conv_avx2(a);
      break;
    case KernelPath::kAvx512Vnni:
      conv_avx512(a);
      break;
#endif
    default:
      conv_generic(a);
      break;
  }
  // Drop the flat rows' extra columns.
  const int os = g.out_side;
  for (int co = 0; co < cout; ++co)
    for (int oy = 0; oy < os; ++oy)
      std::memcpy(out + (static_cast<long>(co) * os + oy) * os,
                  flat + co * g.flat + static_cast<long>(oy) * g.row, sizeof(float) * os);
}

void group_norm(KernelPath path, float* x, int channels, long plane, int groups, const float* gamma,
                const float* beta, bool relu) {
#if defined(__x86_64__)
  if (x86_wide(path)) return group_norm_avx2(x, channels, plane, groups, gamma, beta, relu);
#endif
  (void)x86_wide(path);
  group_norm_generic(x, channels, plane, groups, gamma, beta, relu);
}

void add_relu(KernelPath path, float* y, const float* t, long n) {
#if defined(__x86_64__)
  if (x86_wide(path)) return add_relu_avx2(y, t, n);
#endif
  add_relu_generic(y, t, n);
}

}  // namespace smodp::runtime::exec
