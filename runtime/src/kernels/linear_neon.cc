// aarch64 linear kernels. int8: sdot (vdotq_s32) multiplies signed bytes directly, four
// products per int32 lane, exact. float32: the contract's 8 partial sums are two 4-lane
// registers (lanes 0-3 and 4-7), multiply and add kept separate (-ffp-contract=off).
#if defined(__aarch64__)

#include <arm_neon.h>

#include "kernels/kernels.h"

#define SMODP_DOTPROD __attribute__((target("arch=armv8.2-a+dotprod")))

namespace smodp::runtime::kernels {

namespace {

constexpr int kRowBlock = 4;  // float32 tiles
constexpr int kOutBlock = 4;
constexpr int kOutTile = 4;  // int8 tiles: 4 weight rows x up to 5 token rows, 20 accumulators
constexpr int kRowTile = 5;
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

// Weight rows [o0, o0 + OB) x token rows [r0, r0 + RB); pf, if not null, is the next tile's
// first weight row, prefetched a cache line per row per 64 bytes of k.
template <int RB, int OB>
SMODP_DOTPROD void tile_i8(const ArgsI8& a, int r0, int o0, const int8_t* pf) {
  int32x4_t acc[RB][OB];
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r)
#pragma GCC unroll 16
    for (int j = 0; j < OB; ++j) acc[r][j] = vdupq_n_s32(0);
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  const int8_t* wr = a.w + static_cast<long>(o0) * a.w_stride;
  for (int k = 0; k < a.k; k += 64) {
    if (pf) {
#pragma GCC unroll 16
      for (int j = 0; j < OB; ++j) __builtin_prefetch(pf + static_cast<long>(j) * a.w_stride + k);
    }
#pragma GCC unroll 16
    for (int kk = k; kk < k + 64; kk += 16) {
      int8x16_t wv[OB];
#pragma GCC unroll 16
      for (int j = 0; j < OB; ++j) wv[j] = vld1q_s8(wr + static_cast<long>(j) * a.w_stride + kk);
#pragma GCC unroll 16
      for (int r = 0; r < RB; ++r) {
        const int8x16_t av = vld1q_s8(ar + static_cast<long>(r) * a.qa_stride + kk);
#pragma GCC unroll 16
        for (int j = 0; j < OB; ++j) acc[r][j] = vdotq_s32(acc[r][j], av, wv[j]);
      }
    }
  }
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r) {
    if constexpr (OB == kOutTile) {
      // Pairwise adds turn the four accumulators into the row's four sums.
      const int32x4_t s =
          vpaddq_s32(vpaddq_s32(acc[r][0], acc[r][1]), vpaddq_s32(acc[r][2], acc[r][3]));
      store4(a, r0 + r, o0, s);
    } else {
      float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride;
#pragma GCC unroll 16
      for (int j = 0; j < OB; ++j)
        store_i8_result(vaddvq_s32(acc[r][j]), a.sa[r0 + r], a.sw[o0 + j], a.bias, o0 + j,
                        yr + o0 + j, a.accumulate);
    }
  }
}

using TileI8 = void (*)(const ArgsI8&, int, int, const int8_t*);

template <int OB>
constexpr TileI8 kTilesI8[kRowTile] = {tile_i8<1, OB>, tile_i8<2, OB>, tile_i8<3, OB>,
                                       tile_i8<4, OB>, tile_i8<5, OB>};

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
  static constexpr const TileI8* kByOut[kOutTile] = {kTilesI8<1>, kTilesI8<2>, kTilesI8<3>,
                                                     kTilesI8<4>};
  const ArgsI8 a{qa,   sa, qa_stride, w,         sw, w_stride, (in + 63) & ~63,
                 bias, y,  y_stride,  accumulate};
  // Token rows in nearly equal groups of at most kRowTile (10 -> 5 + 5), weight tiles outside:
  // each weight row is read from memory once and reused from L1 by the other groups.
  const int groups = (rows + kRowTile - 1) / kRowTile;
  const int base = rows / groups, extra = rows % groups;
  for (int o0 = 0; o0 < out; o0 += kOutTile) {
    const int ob = out - o0 < kOutTile ? out - o0 : kOutTile;
    const int next = o0 + kOutTile;
    const int8_t* pf = next + kOutTile <= out ? w + static_cast<long>(next) * w_stride : nullptr;
    int r0 = 0;
    for (int g = 0; g < groups; ++g) {
      const int rb = base + (g < extra ? 1 : 0);
      kByOut[ob - 1][rb - 1](a, r0, o0, g == 0 ? pf : nullptr);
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
