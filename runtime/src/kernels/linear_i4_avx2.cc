// AVX2 int4 linear over the nibble layout (kernels.h, models/int4_layout.h).
//
// A 64-byte weight vector holds inputs 8v .. 8v + 7 of 16 channels; its 32-byte halves are
// channels 0-7 and 8-15 of the block, so a ymm accumulator holds 8 outputs of one token row, as
// in the int8 kernel. The nibbles XOR 8 are u = q + 8 in [1, 15]: unsigned, as vpmaddubsw needs
// its first operand, so the signed activations go in unchanged (no sign trick per row) and the
// group's 8 * sum(a) is taken back out (i4_offset_terms). Every int16 pair sum is at most
// 2 * 15 * 127, and the 8 of a group of 32 inputs add to at most 30480 < 32767: a group is
// summed in int16 and widened once (vpmaddwd by ones), exact, so the int32 group sums equal the
// scalar path's and the float steps are add_i4_group / store_i4_result's, lane for lane.
#if defined(__x86_64__)

#include <immintrin.h>

#include "kernels/kernels.h"

#define SMODP_AVX2 __attribute__((target("avx2")))

namespace smodp::runtime::kernels {

namespace {

constexpr int kRowTile = 4;  // token rows per tile: 4 pair-sum and 4 float registers

// 4 activation bytes read as one int32 (the broadcast operand); may alias the int8 rows.
typedef int32_t __attribute__((may_alias, aligned(1))) word_alias;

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

// The float epilogue of 8 channels of one row: store_i4_result's operations in its order.
SMODP_AVX2 void store_half(const ArgsI4& a, int r, int o, int n, __m256 t) {
  float* yr = a.y + static_cast<long>(r) * a.y_stride + o;
  if (n == 8) {
    __m256 v = _mm256_mul_ps(t, _mm256_set1_ps(a.sa[r]));
    if (a.bias) v = _mm256_add_ps(v, _mm256_loadu_ps(a.bias + o));
    if (a.accumulate) v = _mm256_add_ps(_mm256_loadu_ps(yr), v);
    _mm256_storeu_ps(yr, v);
    return;
  }
  float ts[8];
  _mm256_storeu_ps(ts, t);
  for (int c = 0; c < n; ++c) store_i4_result(ts[c], a.sa[r], a.bias, o + c, yr + c, a.accumulate);
}

// Channels 8h .. 8h + n - 1 (n <= 8; half h % 2 of block h / 2) x token rows [r0, r0 + RB);
// neg[r * groups + s] is row r0 + r's offset term of group s.
template <int RB>
SMODP_AVX2 void tile(const ArgsI4& a, int r0, int h, int n, const int32_t* neg) {
  const __m256i low4 = _mm256_set1_epi8(0x0f);
  const __m256i flip = _mm256_set1_epi8(static_cast<char>(0x88));
  const __m256i ones = _mm256_set1_epi16(1);
  const uint8_t* wh = a.w + static_cast<long>(h / 2) * 16 * a.w_stride + 32 * (h % 2);
  const float* sh = a.sw + static_cast<long>(h / 2) * 16 * a.groups + 8 * (h % 2);
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  __m256 t[RB];
  for (int r = 0; r < RB; ++r) t[r] = _mm256_setzero_ps();
  for (int s = 0; s < a.groups; ++s) {
    __m256i p16[RB];
    for (int r = 0; r < RB; ++r) p16[r] = _mm256_setzero_si256();
    // Vector v of the group: low nibbles are inputs 8v..8v+3, high nibbles 8v+4..8v+7.
    for (int v = 0; v < 4; ++v) {
      const __m256i x = _mm256_xor_si256(
          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(wh + 256L * s + 64 * v)), flip);
      const __m256i lo = _mm256_and_si256(x, low4);
      const __m256i hi = _mm256_and_si256(_mm256_srli_epi16(x, 4), low4);
      for (int r = 0; r < RB; ++r) {
        const int8_t* ap = ar + static_cast<long>(r) * a.qa_stride + 32 * s + 8 * v;
        const __m256i alo = _mm256_set1_epi32(*reinterpret_cast<const word_alias*>(ap));
        const __m256i ahi = _mm256_set1_epi32(*reinterpret_cast<const word_alias*>(ap + 4));
        p16[r] = _mm256_add_epi16(p16[r], _mm256_maddubs_epi16(lo, alo));
        p16[r] = _mm256_add_epi16(p16[r], _mm256_maddubs_epi16(hi, ahi));
      }
    }
    const __m256 sv = _mm256_loadu_ps(sh + 16L * s);
    for (int r = 0; r < RB; ++r) {
      const __m256i acc = _mm256_add_epi32(_mm256_madd_epi16(p16[r], ones),
                                           _mm256_set1_epi32(neg[r * a.groups + s]));
      t[r] = _mm256_add_ps(t[r], _mm256_mul_ps(_mm256_cvtepi32_ps(acc), sv));
    }
  }
  for (int r = 0; r < RB; ++r) store_half(a, r0 + r, 8 * h, n, t[r]);
}

using Tile = void (*)(const ArgsI4&, int, int, int, const int32_t*);
constexpr Tile kTiles[kRowTile] = {tile<1>, tile<2>, tile<3>, tile<4>};

}  // namespace

void linear_i4_avx2(const int8_t* qa, const float* sa, int rows, int qa_stride, const uint8_t* w,
                    const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                    int y_stride, bool accumulate) {
  const int groups = (in + 31) / 32;
  if (groups > kI4OffsetWords)
    return linear_i4_scalar(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                            accumulate);
  const ArgsI4 a{qa, sa, qa_stride, w, sw, w_stride, groups, bias, y, y_stride, accumulate};
  int32_t neg[kI4OffsetWords];
  const int pass = kI4OffsetWords / groups;
  for (int p0 = 0; p0 < rows; p0 += pass) {
    const int np = rows - p0 < pass ? rows - p0 : pass;
    i4_offset_terms(qa + static_cast<long>(p0) * qa_stride, np, qa_stride, groups, neg);
    // Halves outside: each half's weights are read from memory once for all token rows.
    for (int h = 0; 8 * h < out; ++h) {
      const int n = out - 8 * h < 8 ? out - 8 * h : 8;
      for (int r = 0; r < np; r += kRowTile) {
        const int rb = np - r < kRowTile ? np - r : kRowTile;
        kTiles[rb - 1](a, p0 + r, h, n, neg + static_cast<long>(r) * groups);
      }
    }
  }
}

}  // namespace smodp::runtime::kernels

#endif  // __x86_64__
