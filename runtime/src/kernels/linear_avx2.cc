// AVX2 linear kernels.
//
// int8, over the packed weight layout (kernels.h): the 32 bytes of one half of a 64-byte
// weight group are 4 consecutive inputs of 8 output channels, so a ymm accumulator holds 8
// outputs of one token row, and the token's 4 activation bytes are broadcast to every lane. The
// sign trick: vpmaddubsw needs one unsigned operand, so it gets |a| and w takes a's sign
// (vpsignb); each 16-bit pair sum is at most 2 * 128 * 127 < 32767, so nothing saturates and
// the int32 sums (vpmaddwd by ones) are exact: bit-identical to the scalar path. This needs
// w >= -127, which symmetric quantisation guarantees (vpsignb cannot negate -128).
//
// float32: the 8 partial sums of the contract are the 8 lanes of one register; the tail and
// the final reduction run through the same scalar helpers as the reference.
#if defined(__x86_64__)

#include <immintrin.h>

#include "kernels/kernels.h"

#define SMODP_AVX2 __attribute__((target("avx2")))

namespace smodp::runtime::kernels {

namespace {

constexpr int kRowBlock = 2;  // float32 blocks: token rows x weight rows
constexpr int kOutBlock = 4;
constexpr int kRowTileI8 = 4;  // int8 tiles: up to 4 token rows x one block of 16 channels
// The weight stream is prefetched this far ahead, as in linear_avx512.cc.
constexpr int kPrefetchBytes = 4096;

// 4 activation bytes read as one int32 (the broadcast operand); may alias the int8 rows.
typedef int32_t __attribute__((may_alias, aligned(1))) word_alias;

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

// Channel block b (outputs 16b .. 16b + n - 1, n <= 16) x token rows [r0, r0 + RB). OB is the
// number of 8-channel halves computed: 1 when the block's outputs all lie in its first half.
// Every loop over registers is unrolled (`#pragma GCC unroll`) and the epilogue is in the same
// function: otherwise GCC keeps the accumulators on the stack through the dot-product loop.
template <int RB, int OB>
SMODP_AVX2 void tile_i8(const ArgsI8& a, int r0, int b, int n) {
  const __m256i ones = _mm256_set1_epi16(1);
  __m256i acc[RB][OB];
#pragma GCC unroll 8
  for (int r = 0; r < RB; ++r)
#pragma GCC unroll 2
    for (int j = 0; j < OB; ++j) acc[r][j] = _mm256_setzero_si256();
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  const int8_t* wb = a.w + static_cast<long>(b) * 16 * a.w_stride;
  const int groups = a.k / 4;
  for (int g = 0; g < groups; ++g) {
    const int8_t* wg = wb + 64L * g;
    __m256i wv[OB];
#pragma GCC unroll 2
    for (int j = 0; j < OB; ++j)
      wv[j] = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(wg + 32 * j));
    // One line per group: the block's weights are one stream, fetched ahead into L2.
    _mm_prefetch(reinterpret_cast<const char*>(wg + kPrefetchBytes), _MM_HINT_T1);
#pragma GCC unroll 8
    for (int r = 0; r < RB; ++r) {
      const __m256i av = _mm256_set1_epi32(
          *reinterpret_cast<const word_alias*>(ar + static_cast<long>(r) * a.qa_stride + 4 * g));
      const __m256i abs_a = _mm256_sign_epi8(av, av);
#pragma GCC unroll 2
      for (int j = 0; j < OB; ++j) {
        const __m256i p16 = _mm256_maddubs_epi16(abs_a, _mm256_sign_epi8(wv[j], av));
        acc[r][j] = _mm256_add_epi32(acc[r][j], _mm256_madd_epi16(p16, ones));
      }
    }
  }
  // The epilogue: store_i8_result's operations in its order, 8 outputs at a time for whole
  // halves, one at a time (the same function) for a partial one.
#pragma GCC unroll 2
  for (int j = 0; j < OB; ++j) {
    const int o = b * 16 + 8 * j;
    const int valid = n - 8 * j < 8 ? n - 8 * j : 8;
#pragma GCC unroll 8
    for (int r = 0; r < RB; ++r) {
      float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride + o;
      if (valid == 8) {
        const __m256 scale = _mm256_mul_ps(_mm256_set1_ps(a.sa[r0 + r]), _mm256_loadu_ps(a.sw + o));
        __m256 v = _mm256_mul_ps(_mm256_cvtepi32_ps(acc[r][j]), scale);
        if (a.bias) v = _mm256_add_ps(v, _mm256_loadu_ps(a.bias + o));
        if (a.accumulate) v = _mm256_add_ps(_mm256_loadu_ps(yr), v);
        _mm256_storeu_ps(yr, v);
      } else {
        int32_t sums[8];
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(sums), acc[r][j]);
        for (int c = 0; c < valid; ++c)
          store_i8_result(sums[c], a.sa[r0 + r], a.sw[o + c], a.bias, o + c, yr + c, a.accumulate);
      }
    }
  }
}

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
SMODP_AVX2 void block_f32(const ArgsF32& a, int r0, int o0) {
  __m256 acc[RB][OB];
  for (int r = 0; r < RB; ++r)
    for (int j = 0; j < OB; ++j) acc[r][j] = _mm256_setzero_ps();
  const float* xr = a.x + static_cast<long>(r0) * a.x_stride;
  const float* wr = a.w + static_cast<long>(o0) * a.in;
  const int body = a.in & ~7;
  for (int i = 0; i < body; i += 8) {
    __m256 wv[OB];
    for (int j = 0; j < OB; ++j) wv[j] = _mm256_loadu_ps(wr + static_cast<long>(j) * a.in + i);
    for (int r = 0; r < RB; ++r) {
      const __m256 xv = _mm256_loadu_ps(xr + static_cast<long>(r) * a.x_stride + i);
      // Separate multiply and add: the contract rounds the product first.
      for (int j = 0; j < OB; ++j) acc[r][j] = _mm256_add_ps(acc[r][j], _mm256_mul_ps(xv, wv[j]));
    }
  }
  for (int r = 0; r < RB; ++r) {
    const float* xrow = xr + static_cast<long>(r) * a.x_stride;
    float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride;
    for (int j = 0; j < OB; ++j) {
      const float* wrow = wr + static_cast<long>(j) * a.in;
      float p[8];
      _mm256_storeu_ps(p, acc[r][j]);
      for (int t = 0; body + t < a.in; ++t) p[t] = p[t] + xrow[body + t] * wrow[body + t];
      store_f32_result(reduce_f32_partials(p), a.bias, o0 + j, yr + o0 + j, a.accumulate);
    }
  }
}

using BlockF32 = void (*)(const ArgsF32&, int, int);

}  // namespace

void linear_i8_avx2(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                    const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                    int y_stride, bool accumulate) {
  using TileI8 = void (*)(const ArgsI8&, int, int, int);
  static constexpr TileI8 kTiles[kRowTileI8][2] = {{tile_i8<1, 1>, tile_i8<1, 2>},
                                                   {tile_i8<2, 1>, tile_i8<2, 2>},
                                                   {tile_i8<3, 1>, tile_i8<3, 2>},
                                                   {tile_i8<4, 1>, tile_i8<4, 2>}};
  const ArgsI8 a{qa,   sa, qa_stride, w,         sw, w_stride, (in + 63) & ~63,
                 bias, y,  y_stride,  accumulate};
  // Rows split into nearly equal tiles (10 -> 4 3 3, not 4 4 2): per group, a tile's cost is
  // its rows' broadcasts and products plus the weight loads, so no tile should be nearly empty.
  const int tiles = (rows + kRowTileI8 - 1) / kRowTileI8;
  const int base = rows / tiles, extra = rows % tiles;
  // Blocks outside: each block's weights are read from memory once for all token rows.
  for (int b = 0; b * 16 < out; ++b) {
    const int n = out - b * 16 < 16 ? out - b * 16 : 16;
    const int halves = n > 8 ? 2 : 1;
    int r0 = 0;
    for (int t = 0; t < tiles; ++t) {
      const int rb = base + (t < extra ? 1 : 0);
      kTiles[rb - 1][halves - 1](a, r0, b, n);
      r0 += rb;
    }
  }
}

void linear_f32_avx2(const float* x, int rows, int x_stride, const float* w, int in, int out,
                     const float* bias, float* y, int y_stride, bool accumulate) {
  static constexpr BlockF32 kBlocks[kRowBlock][kOutBlock] = {
      {block_f32<1, 1>, block_f32<1, 2>, block_f32<1, 3>, block_f32<1, 4>},
      {block_f32<2, 1>, block_f32<2, 2>, block_f32<2, 3>, block_f32<2, 4>}};
  const ArgsF32 a{x, x_stride, w, in, bias, y, y_stride, accumulate};
  for (int o0 = 0; o0 < out; o0 += kOutBlock) {
    const int ob = out - o0 < kOutBlock ? out - o0 : kOutBlock;
    for (int r0 = 0; r0 < rows; r0 += kRowBlock) {
      const int rb = rows - r0 < kRowBlock ? rows - r0 : kRowBlock;
      kBlocks[rb - 1][ob - 1](a, r0, o0);
    }
  }
}

}  // namespace smodp::runtime::kernels

#endif  // __x86_64__
