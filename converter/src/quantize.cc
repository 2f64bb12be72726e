#include <algorithm>
#include <cmath>

#include "smodp/converter/convert.h"

namespace smodp::converter {

float quantize_row(const float* w, int64_t in, uint32_t row_stride, int8_t* q_row, double* err_sq,
                   double* ref_sq, double* max_abs) {
  float amax = 0.0f;
  for (int64_t j = 0; j < in; ++j) amax = std::max(amax, std::fabs(w[j]));
  // A zero row keeps scale 1 so dequantisation stays a plain multiply with no special case.
  const float scale = amax > 0.0f ? amax / 127.0f : 1.0f;
  const double inv = 1.0 / static_cast<double>(scale);
  for (int64_t j = 0; j < in; ++j) {
    // std::nearbyint rounds half to even in the default rounding mode.
    double q = std::nearbyint(static_cast<double>(w[j]) * inv);
    q = std::min(127.0, std::max(-127.0, q));
    q_row[j] = static_cast<int8_t>(q);
    const double e = static_cast<double>(w[j]) - static_cast<double>(scale) * q;
    *err_sq += e * e;
    *ref_sq += static_cast<double>(w[j]) * w[j];
    *max_abs = std::max(*max_abs, std::fabs(e));
  }
  std::fill(q_row + in, q_row + row_stride, int8_t{0});
  return scale;
}

void quantize_row_i4(const float* w, int64_t in, int8_t* q, float* scales, double* err_sq,
                     double* ref_sq, double* max_abs) {
  for (int64_t g0 = 0; g0 < in; g0 += 32) {
    const int64_t g1 = std::min(in, g0 + 32);
    float amax = 0.0f;
    for (int64_t j = g0; j < g1; ++j) amax = std::max(amax, std::fabs(w[j]));
    const float scale = amax > 0.0f ? amax / 7.0f : 1.0f;
    scales[g0 / 32] = scale;
    const double inv = 1.0 / static_cast<double>(scale);
    for (int64_t j = g0; j < g1; ++j) {
      double v = std::nearbyint(static_cast<double>(w[j]) * inv);
      v = std::min(7.0, std::max(-7.0, v));
      q[j] = static_cast<int8_t>(v);
      const double e = static_cast<double>(w[j]) - static_cast<double>(scale) * v;
      *err_sq += e * e;
      *ref_sq += static_cast<double>(w[j]) * w[j];
      *max_abs = std::max(*max_abs, std::fabs(e));
    }
  }
}

QuantizedMatrix quantize_rows(const float* w, int64_t out, int64_t in) {
  QuantizedMatrix m;
  m.out = out;
  m.in = in;
  m.row_stride = static_cast<uint32_t>((in + 63) / 64 * 64);
  m.q.assign(static_cast<size_t>(out) * m.row_stride, 0);
  m.scales.resize(static_cast<size_t>(out));
  double err_sq = 0.0, ref_sq = 0.0, max_abs = 0.0;
  for (int64_t r = 0; r < out; ++r)
    m.scales[r] = quantize_row(w + r * in, in, m.row_stride, m.q.data() + r * m.row_stride, &err_sq,
                               &ref_sq, &max_abs);
  m.max_abs_error = static_cast<float>(max_abs);
  m.rel_l2_error = ref_sq > 0.0 ? static_cast<float>(std::sqrt(err_sq / ref_sq)) : 0.0f;
  return m;
}

}  // namespace smodp::converter
