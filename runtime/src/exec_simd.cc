// Convolution, GroupNorm and residual join of the vision encoder (see exec_simd.h for the
// order every path follows). The SIMD code is written once with GCC/Clang vector types and
// compiled per target: lanes never interact, so each clone performs exactly the scalar
// sequence of IEEE operations per element (the runtime is built with -ffp-contract=off, so
// no multiply-add is fused).
#include "exec_simd.h"

#include <cmath>
#include <cstring>

#include "executor.h"
#include "thread_pool.h"

// Vector types pass by value only between functions of one clone, all internal to this file,
// so the ABI note about them does not apply.
#if defined(__clang__)
#pragma clang diagnostic ignored "-Wpsabi"
#elif defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

namespace smodp::runtime::exec {
namespace {

typedef float F4 __attribute__((vector_size(16)));
typedef float F8 __attribute__((vector_size(32)));
typedef float F16 __attribute__((vector_size(64)));
typedef double D4 __attribute__((vector_size(32)));

// Zero-padded copy of `in` in the layout of exec_simd.h; the slack after each channel's data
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

// The reference: one output at a time, the order of exec_simd.h written out.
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

// The clones. Each includes the same bodies under its own target, so the broadcasts and
// conversions are lowered for that instruction set rather than element by element.
namespace generic {
using V = F8;
#include "exec_simd_body.inc"
}  // namespace generic

#if defined(__x86_64__)
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2"))), apply_to = function)
#else
#pragma GCC push_options
#pragma GCC target("avx2")
#endif
namespace avx2 {
using V = F8;
#include "exec_simd_body.inc"
}  // namespace avx2
#if defined(__clang__)
#pragma clang attribute pop
#pragma clang attribute push(__attribute__((target("avx512f"))), apply_to = function)
#else
#pragma GCC pop_options
#pragma GCC push_options
#pragma GCC target("avx512f")
#endif
namespace avx512 {
using V = F16;
#include "exec_simd_body.inc"
}  // namespace avx512
#if defined(__clang__)
#pragma clang attribute pop
#else
#pragma GCC pop_options
#endif
#endif

}  // namespace

namespace {

// Below this many multiply-accumulates a convolution runs on the calling thread. Each part
// reads the padded input the caller just wrote and writes maps the caller reads next, so a
// split costs two cache transfers of the maps besides the hand-off: at 2.4M MACs (the edge
// model's stage convolutions) two threads made the chunk slower than one.
constexpr long kParallelConvMacs = 1L << 22;

struct ConvJob {
  KernelPath path;
  ConvArgs a;
  float* out;
};

// Output channels [c0, c1) of the convolution: the same per-element sequence whichever
// range a channel falls in.
void conv_part(void* ctx, int part, int parts) {
  const ConvJob& j = *static_cast<const ConvJob*>(ctx);
  const ConvGeometry& g = *j.a.g;
  int c0, c1;
  split_range(j.a.cout, part, parts, 4, &c0, &c1);
  if (c0 >= c1) return;
  ConvArgs a = j.a;
  a.w += static_cast<long>(c0) * a.cin * 9;
  a.bias += c0;
  a.cout = c1 - c0;
  a.flat += static_cast<long>(c0) * g.flat;
  const int os = g.out_side;
  float* out = j.out + static_cast<long>(c0) * os * os;
  switch (j.path) {
    case KernelPath::kScalar:
      conv_scalar(a, out);
      return;
#if defined(__x86_64__)
    case KernelPath::kAvx2:
    case KernelPath::kAvxVnni:
      avx2::conv(a);
      break;
    case KernelPath::kAvx512Vnni:
      avx512::conv(a);
      break;
#endif
    default:
      generic::conv(a);
      break;
  }
  // Drop the flat rows' extra columns.
  for (int co = 0; co < a.cout; ++co)
    for (int oy = 0; oy < os; ++oy)
      std::memcpy(out + (static_cast<long>(co) * os + oy) * os,
                  a.flat + co * g.flat + static_cast<long>(oy) * g.row, sizeof(float) * os);
}

}  // namespace

void conv3x3(KernelPath path, const float* in, int cin, int side, const float* w, const float* bias,
             int cout, int stride, float* pad, float* flat, float* out, ThreadPool* pool) {
  const ConvGeometry g = conv_geometry(side, stride);
  prepare(in, cin, side, stride, g, pad);
  ConvJob j{path, ConvArgs{pad, &g, cin, w, bias, cout, flat}, out};
  const long macs = static_cast<long>(g.out_side) * g.out_side * cout * cin * 9;
  if (pool && cout >= 8 && macs >= kParallelConvMacs)
    pool->run(conv_part, &j);
  else
    conv_part(&j, 0, 1);
}

void group_norm(KernelPath path, float* x, int channels, long plane, int groups, const float* gamma,
                const float* beta, bool relu) {
  switch (path) {
#if defined(__x86_64__)
    case KernelPath::kAvx2:
    case KernelPath::kAvxVnni:
      return avx2::group_norm(x, channels, plane, groups, gamma, beta, relu);
    case KernelPath::kAvx512Vnni:
      return avx512::group_norm(x, channels, plane, groups, gamma, beta, relu);
#endif
    default:
      return generic::group_norm(x, channels, plane, groups, gamma, beta, relu);
  }
}

void add_relu(KernelPath path, float* y, const float* t, long n) {
  switch (path) {
#if defined(__x86_64__)
    case KernelPath::kAvx2:
    case KernelPath::kAvxVnni:
      return avx2::add_relu(y, t, n);
    case KernelPath::kAvx512Vnni:
      return avx512::add_relu(y, t, n);
#endif
    default:
      return generic::add_relu(y, t, n);
  }
}

void attend(const float* q, const float* K, const float* V, int ncols, int dim, int heads,
            float* scores, float* out) {
#if defined(__x86_64__)
  if (__builtin_cpu_supports("avx512f"))
    return avx512::attend(q, K, V, ncols, dim, heads, scores, out);
  if (__builtin_cpu_supports("avx2")) return avx2::attend(q, K, V, ncols, dim, heads, scores, out);
#endif
  generic::attend(q, K, V, ncols, dim, heads, scores, out);
}

void layer_norm(const float* x, int rows, int dim, const float* gamma, const float* beta,
                float* y) {
#if defined(__x86_64__)
  // Every clone gives the same bits, so the CPU rather than the kernel path picks one.
  if (__builtin_cpu_supports("avx512f")) return avx512::layer_norm(x, rows, dim, gamma, beta, y);
  if (__builtin_cpu_supports("avx2")) return avx2::layer_norm(x, rows, dim, gamma, beta, y);
#endif
  generic::layer_norm(x, rows, dim, gamma, beta, y);
}

void gelu(float* x, long n) {
#if defined(__x86_64__)
  // Every clone gives the same bits, so the CPU rather than the kernel path picks one.
  if (__builtin_cpu_supports("avx512f")) return avx512::gelu(x, n);
  if (__builtin_cpu_supports("avx2")) return avx2::gelu(x, n);
#endif
  generic::gelu(x, n);
}

}  // namespace smodp::runtime::exec
