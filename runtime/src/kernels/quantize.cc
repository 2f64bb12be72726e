#include <cmath>
#include <cstring>

#include "kernels/kernels.h"

namespace smodp::runtime::kernels {

namespace {

// Round half to even without a libm call: adding 1.5 * 2^23 pushes the fraction out of the
// mantissa under the default rounding mode, exactly like nearbyint() for |v| < 2^22.
inline float round_even(float v) {
  const float magic = 12582912.0f;
  return (v + magic) - magic;
}

}  // namespace

void quantize_rows_i8(const float* x, int rows, int cols, int x_stride, int8_t* q, int q_stride,
                      float* scales) {
  for (int r = 0; r < rows; ++r) {
    const float* xr = x + static_cast<long>(r) * x_stride;
    int8_t* qr = q + static_cast<long>(r) * q_stride;
    float max_abs = 0.0f;
    for (int i = 0; i < cols; ++i) {
      float a = std::fabs(xr[i]);
      if (a > max_abs) max_abs = a;
    }
    if (max_abs == 0.0f) {
      std::memset(qr, 0, static_cast<size_t>(q_stride));
      scales[r] = 0.0f;
      continue;
    }
    const float inv = 127.0f / max_abs;
    for (int i = 0; i < cols; ++i) {
      float v = xr[i] * inv;
      // Written so NaN lands on a bound instead of reaching the float->int conversion.
      if (!(v <= 127.0f)) v = 127.0f;
      if (!(v >= -127.0f)) v = -127.0f;
      qr[i] = static_cast<int8_t>(static_cast<int>(round_even(v)));
    }
    if (q_stride > cols) std::memset(qr + cols, 0, static_cast<size_t>(q_stride - cols));
    scales[r] = max_abs / 127.0f;
  }
}

}  // namespace smodp::runtime::kernels
