// The scalar reference of the linear kernels. Every SIMD path is tested against these.
#include "kernels/kernels.h"

namespace smodp::runtime::kernels {

void linear_i8_scalar(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                      const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                      int y_stride, bool accumulate) {
  for (int o = 0; o < out; ++o) {
    // Channel o's 4-byte groups: 64 bytes apart within its block of 16 channels.
    const int8_t* wo = w + static_cast<long>(o / 16) * 16 * w_stride + (o % 16) * 4;
    for (int r = 0; r < rows; ++r) {
      const int8_t* ar = qa + static_cast<long>(r) * qa_stride;
      int32_t acc = 0;
      for (int i = 0; i < in; ++i) acc += static_cast<int32_t>(ar[i]) * wo[(i / 4) * 64 + i % 4];
      store_i8_result(acc, sa[r], sw[o], bias, o, y + static_cast<long>(r) * y_stride + o,
                      accumulate);
    }
  }
}

void linear_i4_scalar(const int8_t* qa, const float* sa, int rows, int qa_stride, const uint8_t* w,
                      const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                      int y_stride, bool accumulate) {
  const int groups = (in + 31) / 32;
  for (int o = 0; o < out; ++o) {
    // Channel o's bytes: 4 per 64-byte vector of its block; its scales 16 floats apart.
    const uint8_t* wo = w + static_cast<long>(o / 16) * 16 * w_stride + (o % 16) * 4;
    const float* so = sw + static_cast<long>(o / 16) * 16 * groups + o % 16;
    for (int r = 0; r < rows; ++r) {
      const int8_t* ar = qa + static_cast<long>(r) * qa_stride;
      float t = 0.0f;
      for (int s = 0; s < groups; ++s) {
        int32_t acc = 0;
        for (int i = 32 * s; i < 32 * s + 32; ++i) {
          const uint8_t b = wo[(i / 8) * 64 + i % 4];
          const int nib = (i / 4) % 2 ? b >> 4 : b & 0x0f;
          acc += static_cast<int32_t>(ar[i]) * ((nib ^ 8) - 8);
        }
        t = add_i4_group(t, acc, so[16 * s]);
      }
      store_i4_result(t, sa[r], bias, o, y + static_cast<long>(r) * y_stride + o, accumulate);
    }
  }
}

void linear_f32_scalar(const float* x, int rows, int x_stride, const float* w, int in, int out,
                       const float* bias, float* y, int y_stride, bool accumulate) {
  for (int o = 0; o < out; ++o) {
    const float* wo = w + static_cast<long>(o) * in;
    for (int r = 0; r < rows; ++r) {
      const float* xr = x + static_cast<long>(r) * x_stride;
      float p[8] = {0, 0, 0, 0, 0, 0, 0, 0};
      int i = 0;
      for (; i + 8 <= in; i += 8)
        for (int j = 0; j < 8; ++j) p[j] = p[j] + xr[i + j] * wo[i + j];
      for (int j = 0; i + j < in; ++j) p[j] = p[j] + xr[i + j] * wo[i + j];
      store_f32_result(reduce_f32_partials(p), bias, o, y + static_cast<long>(r) * y_stride + o,
                       accumulate);
    }
  }
}

}  // namespace smodp::runtime::kernels
