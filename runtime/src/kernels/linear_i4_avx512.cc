// AVX-512 VNNI int4 linear over the nibble layout (kernels.h, models/int4_layout.h).
//
// One 64-byte weight vector holds inputs 8v .. 8v + 7 of a block's 16 channels. Its low nibbles
// are the int8 layout's group of inputs 8v .. 8v + 3, its high nibbles the next one, so one
// load, a shift and two vpternlogd give the two 64-byte operands the int8 kernel reads, shared
// by every token row of the tile. vpternlogd computes (x & 0x0f) ^ 8 = q + 8 in [1, 15]: the
// weights take vpdpbusd's unsigned side, the activations its signed side, broadcast from
// memory, and the group's 8 * sum(a) is the accumulator's initial value, negated
// (i4_offset_terms). One zmm accumulator per row sums a group of 32 inputs exactly in int32,
// then add_i4_group's multiply and add fold it into that row's 16 float sums, group by group in
// increasing order: the scalar path's operations, lane for lane.
//
// Blocking: a tile is one block (16 outputs) x up to 12 token rows, 12 int32 and 12 float
// accumulators. The weights of a block are read from memory by its first tile (prefetched into
// L2 ahead, as in the int8 kernel) and from cache by the others.
#if defined(__x86_64__)

#include <immintrin.h>

#include "kernels/kernels.h"
#include "kernels/vnni_ops.h"

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

namespace smodp::runtime::kernels {

namespace {

using vnni::dpbusd_bcast;

constexpr int kRowTile = 12;
// As the int8 kernel's kPrefetchBytes: 4 KiB ahead of the weight stream, into L2.
constexpr int kPrefetchBytes = 4096;
// (x & 0x0f) ^ 0x08 as a vpternlogd truth table over (x, 0x0f, 0x08): (0xf0 & 0xcc) ^ 0xaa.
constexpr int kMaskXor = 0x6a;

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

// Block b x token rows [r0, r0 + RB); neg[r * groups + s] is row r0 + r's offset term of group
// s; m masks the block's channels that exist.
template <int RB>
SMODP_VNNI void tile(const ArgsI4& a, int r0, int b, __mmask16 m, const int32_t* neg) {
  const __m512i low4 = _mm512_set1_epi8(0x0f), eight = _mm512_set1_epi8(8);
  const uint8_t* wb = a.w + static_cast<long>(b) * 16 * a.w_stride;
  const float* sb = a.sw + static_cast<long>(b) * 16 * a.groups;
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  __m512 t[RB];
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r) t[r] = _mm512_setzero_ps();
  for (int s = 0; s < a.groups; ++s) {
    __m512i acc[RB];
#pragma GCC unroll 16
    for (int r = 0; r < RB; ++r) acc[r] = _mm512_set1_epi32(neg[r * a.groups + s]);
#pragma GCC unroll 4
    for (int v = 0; v < 4; ++v) {
      const uint8_t* wv = wb + 256L * s + 64 * v;
      const __m512i x = _mm512_loadu_si512(wv);
      _mm_prefetch(reinterpret_cast<const char*>(wv + kPrefetchBytes), _MM_HINT_T1);
      const __m512i lo = _mm512_ternarylogic_epi32(x, low4, eight, kMaskXor);
      const __m512i hi = _mm512_ternarylogic_epi32(_mm512_srli_epi16(x, 4), low4, eight, kMaskXor);
#pragma GCC unroll 16
      for (int r = 0; r < RB; ++r) {
        const int8_t* ap = ar + static_cast<long>(r) * a.qa_stride + 32 * s + 8 * v;
        dpbusd_bcast(acc[r], lo, ap);
        dpbusd_bcast(acc[r], hi, ap + 4);
      }
    }
    const __m512 sv = _mm512_loadu_ps(sb + 16L * s);
#pragma GCC unroll 16
    for (int r = 0; r < RB; ++r)
      t[r] = _mm512_add_ps(t[r], _mm512_mul_ps(_mm512_cvtepi32_ps(acc[r]), sv));
  }
  // store_i4_result's operations in its order, 16 outputs at a time.
  const int o = b * 16;
  const __m512 bv = a.bias ? _mm512_maskz_loadu_ps(m, a.bias + o) : _mm512_setzero_ps();
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r) {
    __m512 v = _mm512_mul_ps(t[r], _mm512_set1_ps(a.sa[r0 + r]));
    if (a.bias) v = _mm512_add_ps(v, bv);
    float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride + o;
    if (a.accumulate) v = _mm512_add_ps(_mm512_maskz_loadu_ps(m, yr), v);
    _mm512_mask_storeu_ps(yr, m, v);
  }
}

using Tile = void (*)(const ArgsI4&, int, int, __mmask16, const int32_t*);
constexpr Tile kTiles[kRowTile] = {tile<1>, tile<2>, tile<3>, tile<4>,  tile<5>,  tile<6>,
                                   tile<7>, tile<8>, tile<9>, tile<10>, tile<11>, tile<12>};

}  // namespace

void linear_i4_avx512vnni(const int8_t* qa, const float* sa, int rows, int qa_stride,
                          const uint8_t* w, const float* sw, int w_stride, int in, int out,
                          const float* bias, float* y, int y_stride, bool accumulate) {
  const int groups = (in + 31) / 32;
  if (groups > kI4OffsetWords)
    return linear_i4_scalar(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                            accumulate);
  const ArgsI4 a{qa, sa, qa_stride, w, sw, w_stride, groups, bias, y, y_stride, accumulate};
  const int blocks = (out + 15) / 16;
  const int tail = out - (blocks - 1) * 16;
  const __mmask16 tail_mask = static_cast<__mmask16>(tail == 16 ? 0xffff : (1u << tail) - 1);
  int32_t neg[kI4OffsetWords];
  const int pass = kI4OffsetWords / groups;
  for (int p0 = 0; p0 < rows; p0 += pass) {
    const int np = rows - p0 < pass ? rows - p0 : pass;
    i4_offset_terms(qa + static_cast<long>(p0) * qa_stride, np, qa_stride, groups, neg);
    // Rows in nearly equal groups of at most kRowTile (20 -> 10 + 10), blocks outside.
    const int row_groups = (np + kRowTile - 1) / kRowTile;
    const int base = np / row_groups, extra = np % row_groups;
    for (int b = 0; b < blocks; ++b) {
      const __mmask16 m = b == blocks - 1 ? tail_mask : static_cast<__mmask16>(0xffff);
      int r = 0;
      for (int g = 0; g < row_groups; ++g) {
        const int rb = base + (g < extra ? 1 : 0);
        kTiles[rb - 1](a, p0 + r, b, m, neg + static_cast<long>(r) * groups);
        r += rb;
      }
    }
  }
}

}  // namespace smodp::runtime::kernels

#endif  // __x86_64__
