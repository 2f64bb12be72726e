// aarch64 int4 linear over the nibble layout (kernels.h, models/int4_layout.h), with sdot.
//
// sdot multiplies signed by signed bytes, so the nibbles are only sign-extended (a shift left
// and an arithmetic shift right for the low ones, an arithmetic shift right for the high ones)
// and need no offset. The 16 bytes at 16c of a 64-byte weight vector are 4 channels x 4
// inputs, as in the int8 kernel, and sdot by element (vdotq_laneq_s32) multiplies them by one
// token's 4 activation bytes, one 32-bit lane of a 16-byte activation load: each int32 lane
// sums one channel's group of 32 inputs exactly. Then add_i4_group's multiply and add fold the
// group into 4-lane float sums, group by group: the scalar path's operations, lane for lane.
#if defined(__aarch64__)

#include <arm_neon.h>

#include "kernels/kernels.h"

#define SMODP_DOTPROD __attribute__((target("arch=armv8.2-a+dotprod")))

namespace smodp::runtime::kernels {

namespace {

// Token rows per tile: 8 int32 and 8 float accumulators per row pair, 8 weight registers and
// 4 activation registers, within the 32 vector registers.
constexpr int kRowTile = 2;

struct ArgsI4 {
  const int8_t* qa;
  const float* sa;
  int qa_stride;
  const uint8_t* w;
  const float* sw;
  int w_stride;
  int groups;
  const float* bias;
  float* y;
  int y_stride;
  bool accumulate;
};

// acc[r][c] += the 4 channels of quad c of the vector at wv (its low nibbles with lane L of
// a[r], its high nibbles with lane L + 1): the lanes are immediates, hence the template.
template <int RB, int L>
SMODP_DOTPROD inline void dot_vector(int32x4_t (&acc)[RB][4], const int8x16_t (&a)[RB],
                                     const uint8_t* wv) {
#pragma GCC unroll 4
  for (int c = 0; c < 4; ++c) {
    const int8x16_t x = vreinterpretq_s8_u8(vld1q_u8(wv + 16 * c));
    const int8x16_t lo = vshrq_n_s8(vshlq_n_s8(x, 4), 4);
    const int8x16_t hi = vshrq_n_s8(x, 4);
#pragma GCC unroll 4
    for (int r = 0; r < RB; ++r) {
      acc[r][c] = vdotq_laneq_s32(acc[r][c], lo, a[r], L);
      acc[r][c] = vdotq_laneq_s32(acc[r][c], hi, a[r], L + 1);
    }
  }
}

// store_i4_result's operations in its order for 4 channels from o0 of row r (n of them exist).
inline void store4(const ArgsI4& a, int r, int o0, int n, float32x4_t t) {
  float* yr = a.y + static_cast<long>(r) * a.y_stride + o0;
  if (n == 4) {
    float32x4_t v = vmulq_f32(t, vdupq_n_f32(a.sa[r]));
    if (a.bias) v = vaddq_f32(v, vld1q_f32(a.bias + o0));
    if (a.accumulate) v = vaddq_f32(vld1q_f32(yr), v);
    vst1q_f32(yr, v);
    return;
  }
  float ts[4];
  vst1q_f32(ts, t);
  for (int i = 0; i < n; ++i) store_i4_result(ts[i], a.sa[r], a.bias, o0 + i, yr + i, a.accumulate);
}

// Block b (outputs 16b .. 16b + n - 1, n <= 16) x token rows [r0, r0 + RB). Padding channels
// of a partial block are computed (zero weights and scales) and not stored.
template <int RB>
SMODP_DOTPROD void tile(const ArgsI4& a, int r0, int b, int n) {
  const uint8_t* wb = a.w + static_cast<long>(b) * 16 * a.w_stride;
  const float* sb = a.sw + static_cast<long>(b) * 16 * a.groups;
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  float32x4_t t[RB][4];
#pragma GCC unroll 4
  for (int r = 0; r < RB; ++r)
#pragma GCC unroll 4
    for (int c = 0; c < 4; ++c) t[r][c] = vdupq_n_f32(0.0f);
  for (int s = 0; s < a.groups; ++s) {
    int32x4_t acc[RB][4];
    int8x16_t a0[RB], a1[RB];  // inputs 32s .. 32s + 15 and 32s + 16 .. 32s + 31
#pragma GCC unroll 4
    for (int r = 0; r < RB; ++r) {
      const int8_t* ap = ar + static_cast<long>(r) * a.qa_stride + 32 * s;
      a0[r] = vld1q_s8(ap);
      a1[r] = vld1q_s8(ap + 16);
#pragma GCC unroll 4
      for (int c = 0; c < 4; ++c) acc[r][c] = vdupq_n_s32(0);
    }
    // Vector v holds inputs 8v .. 8v + 7: lanes 2v and 2v + 1 of the group's activations.
    const uint8_t* wg = wb + 256L * s;
    dot_vector<RB, 0>(acc, a0, wg);
    dot_vector<RB, 2>(acc, a0, wg + 64);
    dot_vector<RB, 0>(acc, a1, wg + 128);
    dot_vector<RB, 2>(acc, a1, wg + 192);
#pragma GCC unroll 4
    for (int c = 0; c < 4; ++c) {
      const float32x4_t sv = vld1q_f32(sb + 16L * s + 4 * c);
#pragma GCC unroll 4
      for (int r = 0; r < RB; ++r)
        t[r][c] = vaddq_f32(t[r][c], vmulq_f32(vcvtq_f32_s32(acc[r][c]), sv));
    }
  }
  for (int r = 0; r < RB; ++r)
    for (int c = 0; c < 4 && 4 * c < n; ++c)
      store4(a, r0 + r, 16 * b + 4 * c, n - 4 * c < 4 ? n - 4 * c : 4, t[r][c]);
}

using Tile = void (*)(const ArgsI4&, int, int, int);
constexpr Tile kTiles[kRowTile] = {tile<1>, tile<2>};

}  // namespace

void linear_i4_neondot(const int8_t* qa, const float* sa, int rows, int qa_stride, const uint8_t* w,
                       const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                       int y_stride, bool accumulate) {
  const ArgsI4 a{qa, sa, qa_stride, w, sw, w_stride, (in + 31) / 32, bias, y, y_stride, accumulate};
  // Blocks outside: each block's weights are read from memory once for all token rows.
  for (int b = 0; 16 * b < out; ++b) {
    const int n = out - 16 * b < 16 ? out - 16 * b : 16;
    for (int r0 = 0; r0 < rows; r0 += kRowTile) {
      const int rb = rows - r0 < kRowTile ? rows - r0 : kRowTile;
      kTiles[rb - 1](a, r0, b, n);
    }
  }
}

}  // namespace smodp::runtime::kernels

#endif  // __aarch64__
