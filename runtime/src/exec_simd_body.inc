// Lane-parallel bodies of exec_simd.cc, included once per SIMD clone inside a namespace that
// defines V (a GCC/Clang vector of floats) and under that clone's target pragma, so every
// helper, the broadcasts included, is compiled for the clone's instruction set. Nothing here
// lets lanes interact: each lane performs the scalar reference's sequence of operations.

constexpr int L = static_cast<int>(sizeof(V) / sizeof(float));

inline V load(const float* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}

inline void store(float* p, V v) {
  std::memcpy(p, &v, sizeof(V));
}

// s - 0 is s exactly (signed zeros too), so this is a plain broadcast.
inline V splat(float s) {
  return s - V{};
}

inline D4 splat_d(double s) {
  return s - D4{};
}

inline D4 widen(const float* p) {
  F4 v;
  std::memcpy(&v, p, sizeof(F4));
  return __builtin_convertvector(v, D4);
}

// CB output channels x two vectors of flat outputs at a time: each input load feeds CB
// multiply-adds, each weight broadcast two.
template <int CB>
inline void conv_block(const ConvArgs& a, int co0) {
  const ConvGeometry& g = *a.g;
  const long wstride = static_cast<long>(a.cin) * 9;
  const float* w0 = a.w + co0 * wstride;
  for (long q0 = 0; q0 < g.flat; q0 += 2 * L) {
    V acc[CB][2];
    for (int j = 0; j < CB; ++j) acc[j][0] = acc[j][1] = splat(a.bias[co0 + j]);
    for (int ci = 0; ci < a.cin; ++ci) {
      const float* s = a.pad + ci * g.ci_stride + q0;
      const float* wc = w0 + ci * 9;
      for (int t = 0; t < 9; ++t) {
        const V x0 = load(s + g.taps[t]);
        const V x1 = load(s + g.taps[t] + L);
        for (int j = 0; j < CB; ++j) {
          const V wv = splat(wc[j * wstride + t]);
          acc[j][0] = acc[j][0] + x0 * wv;
          acc[j][1] = acc[j][1] + x1 * wv;
        }
      }
    }
    for (int j = 0; j < CB; ++j) {
      float* f = a.flat + (co0 + j) * g.flat + q0;
      store(f, acc[j][0]);
      store(f + L, acc[j][1]);
    }
  }
}

void conv(const ConvArgs& a) {
  int co = 0;
  for (; co + 4 <= a.cout; co += 4) conv_block<4>(a, co);
  switch (a.cout - co) {
    case 3:
      conv_block<3>(a, co);
      break;
    case 2:
      conv_block<2>(a, co);
      break;
    case 1:
      conv_block<1>(a, co);
      break;
    default:
      break;
  }
}

inline double reduce8(D4 lo, D4 hi) {
  return ((lo[0] + hi[0]) + (lo[2] + hi[2])) + ((lo[1] + hi[1]) + (lo[3] + hi[3]));
}

// Mean and variance of n floats in double: 8 partial sums (element i into sum i mod 8), the
// fixed tree of reduce8, then the same over (x - mean)^2.
inline void mean_var(const float* base, long n, double* mean_out, double* var_out) {
  const long body = n & ~7L;
  D4 lo = {0, 0, 0, 0}, hi = {0, 0, 0, 0};
  for (long i = 0; i < body; i += 8) {
    lo += widen(base + i);
    hi += widen(base + i + 4);
  }
  for (long i = body; i < n; ++i) (i & 4 ? hi : lo)[i & 3] += base[i];
  const double mean = reduce8(lo, hi) / static_cast<double>(n);
  const D4 mv = {mean, mean, mean, mean};
  lo = D4{0, 0, 0, 0};
  hi = D4{0, 0, 0, 0};
  for (long i = 0; i < body; i += 8) {
    const D4 d0 = widen(base + i) - mv;
    const D4 d1 = widen(base + i + 4) - mv;
    lo += d0 * d0;
    hi += d1 * d1;
  }
  for (long i = body; i < n; ++i) {
    const double d = base[i] - mean;
    (i & 4 ? hi : lo)[i & 3] += d * d;
  }
  *mean_out = mean;
  *var_out = reduce8(lo, hi) / static_cast<double>(n);
}

void layer_norm(const float* x, int rows, int dim, const float* gamma, const float* beta,
                float* y) {
  for (int r = 0; r < rows; ++r) {
    const float* xr = x + static_cast<long>(r) * dim;
    float* yr = y + static_cast<long>(r) * dim;
    double mean, var;
    mean_var(xr, dim, &mean, &var);
    const float m = static_cast<float>(mean);
    const float inv = static_cast<float>(1.0 / std::sqrt(var + 1e-5));
    const V mvec = splat(m), iv = splat(inv);
    int i = 0;
    for (; i + L <= dim; i += L)
      store(yr + i, (load(xr + i) - mvec) * iv * load(gamma + i) + load(beta + i));
    for (; i < dim; ++i) yr[i] = (xr[i] - m) * inv * gamma[i] + beta[i];
  }
}

void group_norm(float* x, int channels, long plane, int groups, const float* gamma,
                const float* beta, bool relu) {
  const int per = channels / groups;
  for (int gi = 0; gi < groups; ++gi) {
    float* base = x + static_cast<long>(gi) * per * plane;
    double mean, var;
    mean_var(base, static_cast<long>(per) * plane, &mean, &var);
    const float m = static_cast<float>(mean);
    const float inv = static_cast<float>(1.0 / std::sqrt(var + 1e-5));
    for (int ch = 0; ch < per; ++ch) {
      const int c = gi * per + ch;
      float* p = base + ch * plane;
      const float s = inv * gamma[c], b = beta[c];
      const V mvec = splat(m), sv = splat(s), bv = splat(b), zero = splat(0.0f);
      long i = 0;
      for (; i + L <= plane; i += L) {
        V v = (load(p + i) - mvec) * sv + bv;
        if (relu) v = v < zero ? zero : v;
        store(p + i, v);
      }
      for (; i < plane; ++i) {
        const float v = (p[i] - m) * s + b;
        p[i] = relu && v < 0.0f ? 0.0f : v;
      }
    }
  }
}

void add_relu(float* y, const float* t, long n) {
  const V zero = splat(0.0f);
  long i = 0;
  for (; i + L <= n; i += L) {
    const V v = load(y + i) + load(t + i);
    store(y + i, v < zero ? zero : v);
  }
  for (; i < n; ++i) {
    const float v = y[i] + t[i];
    y[i] = v < 0.0f ? 0.0f : v;
  }
}

// GELU in float lanes (exec_simd.h): 1 + erf(z) = 2 - erfc(|z|) for z >= 0 and erfc(|z|)
// below, erfc(a) = t exp(-a^2 + P(t)), t = 1 / (1 + a / 2), zero past a = 9. Float rather than
// double lanes: twice the lanes per register and a shorter exp, for an error of a few float ulps
// (the model's outputs move by far less than the executor's 1e-5 agreement with its
// reference). Two groups of lanes go through every step together: each step is a long
// dependent chain, and the second group fills its latency.
typedef int VI __attribute__((vector_size(sizeof(V))));

// e^y for y in [-83, 1]: y = k ln 2 + r with ln 2 split so k * hi is exact (k has at most 8
// bits, hi 9), then Taylor to degree 7 on |r| <= ln(2) / 2 (remainder below 1e-8 relative).
// 2^k stays normal over that range, so the exponent is added to the bits directly.
inline V exp_lanes(V y) {
  const V magic = splat(0x1.8p23f);
  const V m = y * splat(1.44269504f) + magic;  // round(y / ln 2) in the low mantissa bits
  const V k = m - magic;
  const V r = (y - k * splat(0.693359375f)) - k * splat(-2.12194440e-4f);
  V p = splat(1.0f / 5040.0f);
  const float inv_fact[] = {1.0f / 720.0f, 1.0f / 120.0f, 1.0f / 24.0f, 1.0f / 6.0f, 0.5f, 1.0f,
                            1.0f};
  for (float f : inv_fact) p = p * r + splat(f);
  VI bits, mb, magic_bits;
  std::memcpy(&bits, &p, sizeof(V));
  std::memcpy(&mb, &m, sizeof(V));
  std::memcpy(&magic_bits, &magic, sizeof(V));
  bits += (mb - magic_bits) << 23;
  V out;
  std::memcpy(&out, &bits, sizeof(V));
  return out;
}

inline V gelu_lanes(V x) {
  static const float kErfcPoly[] = {-0.1537000872750298f, 1.043652505016995f,
                                    -2.979385588650514f,  4.534325792665271f,
                                    -3.845540095101487f,  1.861074753303009f,
                                    -0.7976842448982935f, 0.2507518439545295f,
                                    0.3499409078880062f,  1.0021574802675877f,
                                    -1.2655932661188916f};
  const V z = x * splat(0.70710678f);
  const V a = z < splat(0.0f) ? -z : z;
  // Past a = 9 the result is erfc = 0; clamping first keeps the exponent in exp's range.
  const V ac = a > splat(9.0f) ? splat(9.0f) : a;
  const V t = splat(1.0f) / (splat(1.0f) + splat(0.5f) * ac);
  V p = splat(kErfcPoly[0]);
  for (int i = 1; i < 11; ++i) p = p * t + splat(kErfcPoly[i]);
  V erfc = t * exp_lanes(p - ac * ac);
  erfc = a > splat(9.0f) ? splat(0.0f) : erfc;
  const V one_plus_erf = z < splat(0.0f) ? erfc : splat(2.0f) - erfc;
  return splat(0.5f) * x * one_plus_erf;
}

void gelu(float* x, long n) {
  long i = 0;
  for (; i + 2 * L <= n; i += 2 * L) {
    const V g0 = gelu_lanes(load(x + i));
    const V g1 = gelu_lanes(load(x + i + L));
    store(x + i, g0);
    store(x + i + L, g1);
  }
  for (; i < n; i += L) {  // the rest through the same lanes, zero-padded
    float tail[L] = {};
    const long m = n - i < L ? n - i : L;
    for (long j = 0; j < m; ++j) tail[j] = x[i + j];
    store(tail, gelu_lanes(load(tail)));
    for (long j = 0; j < m; ++j) x[i + j] = tail[j];
  }
}

// One query row against key/value rows [0, ncols) per head (exec_simd.h). The dot products
// keep 8 partial sums (one 8-lane vector, whatever the clone's width) so every clone shares
// one order; the weighted sum of values is lane-parallel along the head's columns.
void attend(const float* q, const float* K, const float* Vm, int ncols, int dim, int heads,
            float* scores, float* out) {
  const int dh = dim / heads;
  const int body = dh & ~7;
  const float scale = 1.0f / std::sqrt(static_cast<float>(dh));
  for (int j = 0; j < heads; ++j) {
    const float* qj = q + j * dh;
    for (int t = 0; t < ncols; ++t) {
      const float* kt = K + static_cast<long>(t) * dim + j * dh;
      F8 acc = {0, 0, 0, 0, 0, 0, 0, 0};
      for (int d = 0; d < body; d += 8) {
        F8 a, b;
        std::memcpy(&a, qj + d, sizeof(F8));
        std::memcpy(&b, kt + d, sizeof(F8));
        acc = acc + a * b;
      }
      float p[8];
      std::memcpy(p, &acc, sizeof(F8));
      for (int d = body; d < dh; ++d) p[d - body] = p[d - body] + qj[d] * kt[d];
      scores[t] = (((p[0] + p[4]) + (p[2] + p[6])) + ((p[1] + p[5]) + (p[3] + p[7]))) * scale;
    }
    softmax_inplace(scores, ncols);
    float* oj = out + j * dh;
    int d = 0;
    for (; d + L <= dh; d += L) {
      V o = splat(0.0f);
      for (int t = 0; t < ncols; ++t)
        o = o + splat(scores[t]) * load(Vm + static_cast<long>(t) * dim + j * dh + d);
      store(oj + d, o);
    }
    for (; d < dh; ++d) {
      float o = 0.0f;
      for (int t = 0; t < ncols; ++t)
        o = o + scores[t] * Vm[static_cast<long>(t) * dim + j * dh + d];
      oj[d] = o;
    }
  }
}
