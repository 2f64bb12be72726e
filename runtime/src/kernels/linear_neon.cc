// aarch64 linear kernels. int8, over the packed weight layout (kernels.h): 16 bytes of a
// 64-byte weight group are 4 consecutive inputs of 4 output channels, and sdot by element
// (vdotq_laneq_s32) multiplies them by one token's 4 activation bytes (one 32-bit lane of a
// 16-byte activation load), so each int32 lane accumulates one output: signed bytes, four
// products per lane, exact, no reduction at the end. float32: the contract's 8 partial sums are
// two 4-lane registers (lanes 0-3 and 4-7), multiply and add kept separate (-ffp-contract=off).
#if defined(__aarch64__)

#include <arm_neon.h>

#include "kernels/kernels.h"

#define SMODP_DOTPROD __attribute__((target("arch=armv8.2-a+dotprod")))

namespace smodp::runtime::kernels {

namespace {

constexpr int kRowBlock = 4;  // float32 tiles
constexpr int kOutBlock = 4;
constexpr int kRowTile = 5;  // int8 tiles: one block of 16 channels x up to 5 token rows
// The loops over registers carry `#pragma GCC unroll` so the accumulator arrays stay in
// registers.

struct ArgsI8 {
  const int8_t* qa;
  const float* sa;
  int qa_stride;
  const int8_t* w;
  const float* sw;
  int w_stride;
  int k;  // in rounded up to 64
  const float* bias;
  float* y;
  int y_stride;
  bool accumulate;
};

// The float epilogue of 4 consecutive outputs of one token row: store_i8_result's operations
// in its order, four lanes at a time.
inline void store4(const ArgsI8& a, int r, int o0, int32x4_t acc) {
  const float32x4_t scale = vmulq_f32(vdupq_n_f32(a.sa[r]), vld1q_f32(a.sw + o0));
  float32x4_t v = vmulq_f32(vcvtq_f32_s32(acc), scale);
  if (a.bias) v = vaddq_f32(v, vld1q_f32(a.bias + o0));
  float* yr = a.y + static_cast<long>(r) * a.y_stride + o0;
  if (a.accumulate) v = vaddq_f32(vld1q_f32(yr), v);
  vst1q_f32(yr, v);
}

// acc[r][c] += the 4 channels of weight vector c of group L (at wg + 64 L) times lane L of
// av[r]: the lane is an immediate of the instruction, hence the template.
template <int RB, int L>
SMODP_DOTPROD inline void dot_lane(int32x4_t (&acc)[RB][4], const int8x16_t (&av)[RB],
                                   const int8_t* wg) {
  int8x16_t wv[4];
#pragma GCC unroll 16
  for (int c = 0; c < 4; ++c) wv[c] = vld1q_s8(wg + 64 * L + 16 * c);
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r)
#pragma GCC unroll 16
    for (int c = 0; c < 4; ++c) acc[r][c] = vdotq_laneq_s32(acc[r][c], wv[c], av[r], L);
}

// Channel block b (outputs 16b .. 16b + n - 1, n <= 16) x token rows [r0, r0 + RB): 4 * RB
// accumulators, RB activation registers and 4 weight registers (29 of 32 at RB = 5). Padding
// channels of a partial block are computed (their weights are zero) and not stored.
template <int RB>
SMODP_DOTPROD void tile_i8(const ArgsI8& a, int r0, int b, int n) {
  int32x4_t acc[RB][4];
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r)
#pragma GCC unroll 16
    for (int c = 0; c < 4; ++c) acc[r][c] = vdupq_n_s32(0);
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  const int8_t* wb = a.w + static_cast<long>(b) * 16 * a.w_stride;
  // 16 inputs per step: one activation load per row covers 4 groups of 4 inputs, lane l of it
  // pairs with the 64 weight bytes of group 4q + l.
  for (int q = 0; q < a.k / 16; ++q) {
    int8x16_t av[RB];
#pragma GCC unroll 16
    for (int r = 0; r < RB; ++r) av[r] = vld1q_s8(ar + static_cast<long>(r) * a.qa_stride + 16 * q);
    const int8_t* wg = wb + 256L * q;
    dot_lane<RB, 0>(acc, av, wg);
    dot_lane<RB, 1>(acc, av, wg);
    dot_lane<RB, 2>(acc, av, wg);
    dot_lane<RB, 3>(acc, av, wg);
  }
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r) {
    float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride;
#pragma GCC unroll 16
    for (int c = 0; c < 4; ++c) {
      const int o = b * 16 + 4 * c;
      const int valid = n - 4 * c < 4 ? n - 4 * c : 4;
      if (valid == 4) {
        store4(a, r0 + r, o, acc[r][c]);
      } else if (valid > 0) {
        int32_t sums[4];
        vst1q_s32(sums, acc[r][c]);
        for (int i = 0; i < valid; ++i)
          store_i8_result(sums[i], a.sa[r0 + r], a.sw[o + i], a.bias, o + i, yr + o + i,
                          a.accumulate);
      }
    }
  }
}

using TileI8 = void (*)(const ArgsI8&, int, int, int);

constexpr TileI8 kTilesI8[kRowTile] = {tile_i8<1>, tile_i8<2>, tile_i8<3>, tile_i8<4>, tile_i8<5>};

struct ArgsF32 {
  const float* x;
  int x_stride;
  const float* w;
  int in;
  const float* bias;
  float* y;
  int y_stride;
  bool accumulate;
};

template <int RB, int OB>
void block_f32(const ArgsF32& a, int r0, int o0) {
  float32x4_t lo[RB][OB], hi[RB][OB];
  for (int r = 0; r < RB; ++r)
    for (int j = 0; j < OB; ++j) lo[r][j] = hi[r][j] = vdupq_n_f32(0.0f);
  const float* xr = a.x + static_cast<long>(r0) * a.x_stride;
  const float* wr = a.w + static_cast<long>(o0) * a.in;
  const int body = a.in & ~7;
  for (int i = 0; i < body; i += 8) {
    float32x4_t wl[OB], wh[OB];
    for (int j = 0; j < OB; ++j) {
      wl[j] = vld1q_f32(wr + static_cast<long>(j) * a.in + i);
      wh[j] = vld1q_f32(wr + static_cast<long>(j) * a.in + i + 4);
    }
    for (int r = 0; r < RB; ++r) {
      const float32x4_t xl = vld1q_f32(xr + static_cast<long>(r) * a.x_stride + i);
      const float32x4_t xh = vld1q_f32(xr + static_cast<long>(r) * a.x_stride + i + 4);
      for (int j = 0; j < OB; ++j) {
        lo[r][j] = vaddq_f32(lo[r][j], vmulq_f32(xl, wl[j]));
        hi[r][j] = vaddq_f32(hi[r][j], vmulq_f32(xh, wh[j]));
      }
    }
  }
  for (int r = 0; r < RB; ++r) {
    const float* xrow = xr + static_cast<long>(r) * a.x_stride;
    float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride;
    for (int j = 0; j < OB; ++j) {
      const float* wrow = wr + static_cast<long>(j) * a.in;
      float p[8];
      vst1q_f32(p, lo[r][j]);
      vst1q_f32(p + 4, hi[r][j]);
      for (int t = 0; body + t < a.in; ++t) p[t] = p[t] + xrow[body + t] * wrow[body + t];
      store_f32_result(reduce_f32_partials(p), a.bias, o0 + j, yr + o0 + j, a.accumulate);
    }
  }
}

using BlockF32 = void (*)(const ArgsF32&, int, int);

template <typename Fn, typename Args>
void for_each_block(const Fn (&table)[kRowBlock][kOutBlock], const Args& a, int rows, int out) {
  // Output blocks outside: each weight row is read from memory once for all rows.
  for (int o0 = 0; o0 < out; o0 += kOutBlock) {
    const int ob = out - o0 < kOutBlock ? out - o0 : kOutBlock;
    for (int r0 = 0; r0 < rows; r0 += kRowBlock) {
      const int rb = rows - r0 < kRowBlock ? rows - r0 : kRowBlock;
      table[rb - 1][ob - 1](a, r0, o0);
    }
  }
}

}  // namespace

void linear_i8_neondot(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                       const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                       int y_stride, bool accumulate) {
  const ArgsI8 a{qa,   sa, qa_stride, w,         sw, w_stride, (in + 63) & ~63,
                 bias, y,  y_stride,  accumulate};
  // Token rows in nearly equal groups of at most kRowTile (10 -> 5 + 5), blocks outside: each
  // block's weights are read from memory once and reused from cache by the other groups.
  const int groups = (rows + kRowTile - 1) / kRowTile;
  const int base = rows / groups, extra = rows % groups;
  for (int b = 0; b * 16 < out; ++b) {
    const int n = out - b * 16 < 16 ? out - b * 16 : 16;
    int r0 = 0;
    for (int g = 0; g < groups; ++g) {
      const int rb = base + (g < extra ? 1 : 0);
      kTilesI8[rb - 1](a, r0, b, n);
      r0 += rb;
    }
  }
}

void linear_f32_neon(const float* x, int rows, int x_stride, const float* w, int in, int out,
                     const float* bias, float* y, int y_stride, bool accumulate) {
  static constexpr BlockF32 kBlocks[kRowBlock][kOutBlock] = {
      {block_f32<1, 1>, block_f32<1, 2>, block_f32<1, 3>, block_f32<1, 4>},
      {block_f32<2, 1>, block_f32<2, 2>, block_f32<2, 3>, block_f32<2, 4>},
      {block_f32<3, 1>, block_f32<3, 2>, block_f32<3, 3>, block_f32<3, 4>},
      {block_f32<4, 1>, block_f32<4, 2>, block_f32<4, 3>, block_f32<4, 4>}};
  const ArgsF32 a{x, x_stride, w, in, bias, y, y_stride, accumulate};
  for_each_block(kBlocks, a, rows, out);
}

}  // namespace smodp::runtime::kernels

#endif  // __aarch64__
