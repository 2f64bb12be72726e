// Per-row int8 quantisation of activations. The scalar loop is the definition; the vector
// clones below perform the same IEEE operations per element (|x|, the running maximum that
// skips NaN, one multiply, two clamps, the round-to-even trick), and the maximum is exact in
// any order, so every clone gives the scalar bits. The CPU, not the kernel path, picks the
// clone.
#include <cmath>
#include <cstring>

#include "kernels/kernels.h"

namespace smodp::runtime::kernels {

namespace {

constexpr float kMagic = 12582912.0f;  // 1.5 * 2^23

// Round half to even without a libm call: adding 1.5 * 2^23 pushes the fraction out of the
// mantissa under the default rounding mode, exactly like nearbyint() for |v| < 2^22.
inline float round_even(float v) {
  return (v + kMagic) - kMagic;
}

// The row's int8 values once its scale is known; `from` is where the vector clone stopped.
inline void quantize_tail(const float* xr, int from, int cols, float inv, int8_t* qr) {
  for (int i = from; i < cols; ++i) {
    float v = xr[i] * inv;
    // Written so NaN lands on a bound instead of reaching the float->int conversion.
    if (!(v <= 127.0f)) v = 127.0f;
    if (!(v >= -127.0f)) v = -127.0f;
    qr[i] = static_cast<int8_t>(static_cast<int>(round_even(v)));
  }
}

inline float max_abs_tail(const float* xr, int from, int cols, float m) {
  for (int i = from; i < cols; ++i) {
    const float a = std::fabs(xr[i]);
    if (a > m) m = a;
  }
  return m;
}

typedef float F16 __attribute__((vector_size(64)));
typedef int I16 __attribute__((vector_size(64)));
typedef signed char B16 __attribute__((vector_size(16)));

// One clone's body: 16 floats at a time through GCC vector types.
#define SMODP_QUANTIZE_BODY                                                          \
  static float max_abs(const float* xr, int cols) {                                  \
    F16 m = {};                                                                      \
    int i = 0;                                                                       \
    for (; i + 16 <= cols; i += 16) {                                                \
      F16 v;                                                                         \
      std::memcpy(&v, xr + i, sizeof v);                                             \
      const F16 a = v < 0 ? -v : v; /* |v|; NaN stays NaN and loses every compare */ \
      m = a > m ? a : m;                                                             \
    }                                                                                \
    float r = 0.0f;                                                                  \
    for (int l = 0; l < 16; ++l)                                                     \
      if (m[l] > r) r = m[l];                                                        \
    return max_abs_tail(xr, i, cols, r);                                             \
  }                                                                                  \
  static int quantize(const float* xr, int cols, float inv, int8_t* qr) {            \
    const F16 hi = F16{} + 127.0f, lo = F16{} - 127.0f, mg = F16{} + kMagic;         \
    int i = 0;                                                                       \
    for (; i + 16 <= cols; i += 16) {                                                \
      F16 v;                                                                         \
      std::memcpy(&v, xr + i, sizeof v);                                             \
      v = v * inv;                                                                   \
      v = v <= hi ? v : hi;                                                          \
      v = v >= lo ? v : lo;                                                          \
      const I16 q = __builtin_convertvector((v + mg) - mg, I16);                     \
      const B16 b = __builtin_convertvector(q, B16);                                 \
      std::memcpy(qr + i, &b, sizeof b);                                             \
    }                                                                                \
    return i;                                                                        \
  }

// The definition: every element through the tails.
struct Scalar {
  static float max_abs(const float* xr, int cols) { return max_abs_tail(xr, 0, cols, 0.0f); }
  static int quantize(const float*, int, float, int8_t*) { return 0; }
};

struct Generic {
  SMODP_QUANTIZE_BODY
};

#if defined(__x86_64__)
#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw")
struct Avx512 {
  SMODP_QUANTIZE_BODY
};
#pragma GCC pop_options
#endif

template <class Clone>
void quantize_rows(const float* x, int rows, int cols, int x_stride, int8_t* q, int q_stride,
                   float* scales) {
  for (int r = 0; r < rows; ++r) {
    const float* xr = x + static_cast<long>(r) * x_stride;
    int8_t* qr = q + static_cast<long>(r) * q_stride;
    const float m = Clone::max_abs(xr, cols);
    if (m == 0.0f) {
      std::memset(qr, 0, static_cast<size_t>(q_stride));
      scales[r] = 0.0f;
      continue;
    }
    const float inv = 127.0f / m;
    quantize_tail(xr, Clone::quantize(xr, cols, inv, qr), cols, inv, qr);
    if (q_stride > cols) std::memset(qr + cols, 0, static_cast<size_t>(q_stride - cols));
    scales[r] = m / 127.0f;
  }
}

}  // namespace

void quantize_rows_i8_scalar(const float* x, int rows, int cols, int x_stride, int8_t* q,
                             int q_stride, float* scales) {
  quantize_rows<Scalar>(x, rows, cols, x_stride, q, q_stride, scales);
}

void quantize_rows_i8(const float* x, int rows, int cols, int x_stride, int8_t* q, int q_stride,
                      float* scales) {
#if defined(__x86_64__)
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw"))
    return quantize_rows<Avx512>(x, rows, cols, x_stride, q, q_stride, scales);
#endif
  quantize_rows<Generic>(x, rows, cols, x_stride, q, q_stride, scales);
}

}  // namespace smodp::runtime::kernels
