// AVX-512 VNNI int8 linear. vpdpbusd multiplies unsigned by signed bytes. The weights take the
// unsigned side, offset by 128 (a byte XOR done once per loaded weight vector and shared by
// every token row), and the offset's contribution 128 * sum_i a[r][i] is computed once per
// call per token row and folded into the accumulator's initial value. All of it is exact int32
// arithmetic, so the result equals the scalar path's bit for bit, with no bound on w or a.
//
// Blocking: a tile is 4 weight rows x up to 6 token rows (24 zmm accumulators). The weight
// rows of a tile are streamed from memory once and reused from L1 by the tile's other row
// groups; the next tile's weight rows are prefetched while the current one runs. Each
// accumulator holds 16 partial sums, reduced 16 accumulators at a time by a transpose-add.
#if defined(__x86_64__)

#include <immintrin.h>

#include "kernels/kernels.h"

// GCC 12's AVX-512 lane-extract intrinsics pass an _mm256_undefined_si256() placeholder that
// its own -Wuninitialized flags once inlined into a target-attribute function: a false alarm.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#define SMODP_VNNI __attribute__((target("avx2,avx512f,avx512bw,avx512vnni")))

// The loops over registers carry `#pragma GCC unroll`: unless they are unrolled before GCC
// scalarises the arrays of vectors, the accumulators live on the stack.

namespace smodp::runtime::kernels {

namespace {

constexpr int kOutTile = 4;    // weight rows per tile
constexpr int kRowTile = 6;    // token rows per tile at most
constexpr int kRowGroup = 96;  // token rows whose offset terms live on the stack at once

// acc += dot4(u, s) per lane. GCC 12 copies the accumulator around the vpdpbusd intrinsic
// (one extra register move per product instruction); the asm form keeps it in place.
SMODP_VNNI inline void dpbusd(__m512i& acc, __m512i u, __m512i s) {
#if defined(__GNUC__) && !defined(__clang__)
  __asm__("vpdpbusd %2, %1, %0" : "+v"(acc) : "v"(u), "v"(s));
#else
  acc = _mm512_dpbusd_epi32(acc, u, s);
#endif
}

// Lane i of the result is the sum of the 16 lanes of v[i].
SMODP_VNNI inline __m512i reduce16(const __m512i* v) {
  __m512i t[8], u[4];
#pragma GCC unroll 16
  for (int i = 0; i < 8; ++i)
    t[i] = _mm512_add_epi32(_mm512_unpacklo_epi32(v[2 * i], v[2 * i + 1]),
                            _mm512_unpackhi_epi32(v[2 * i], v[2 * i + 1]));
#pragma GCC unroll 16
  for (int i = 0; i < 4; ++i)
    u[i] = _mm512_add_epi32(_mm512_unpacklo_epi64(t[2 * i], t[2 * i + 1]),
                            _mm512_unpackhi_epi64(t[2 * i], t[2 * i + 1]));
  // u[i] holds, per 128-bit block, the block sums of v[4i..4i+3]; add the four blocks.
  const __m512i s01 = _mm512_add_epi32(_mm512_shuffle_i32x4(u[0], u[1], 0x88),
                                       _mm512_shuffle_i32x4(u[0], u[1], 0xdd));
  const __m512i s23 = _mm512_add_epi32(_mm512_shuffle_i32x4(u[2], u[3], 0x88),
                                       _mm512_shuffle_i32x4(u[2], u[3], 0xdd));
  return _mm512_add_epi32(_mm512_shuffle_i32x4(s01, s23, 0x88),
                          _mm512_shuffle_i32x4(s01, s23, 0xdd));
}

// Lane i of the result is the sum of the 16 lanes of v[i], for 4 vectors.
SMODP_VNNI inline __m128i reduce4(const __m512i* v) {
  const __m512i t0 =
      _mm512_add_epi32(_mm512_unpacklo_epi32(v[0], v[1]), _mm512_unpackhi_epi32(v[0], v[1]));
  const __m512i t1 =
      _mm512_add_epi32(_mm512_unpacklo_epi32(v[2], v[3]), _mm512_unpackhi_epi32(v[2], v[3]));
  const __m512i u = _mm512_add_epi32(_mm512_unpacklo_epi64(t0, t1), _mm512_unpackhi_epi64(t0, t1));
  const __m256i h = _mm256_add_epi32(_mm512_castsi512_si256(u), _mm512_extracti64x4_epi64(u, 1));
  return _mm_add_epi32(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
}

SMODP_VNNI inline int32_t reduce1(__m512i v) {
  return _mm512_reduce_add_epi32(v);
}

struct Args {
  const int8_t* qa;
  const float* sa;
  int qa_stride;
  const int8_t* w;
  const float* sw;
  int w_stride;
  int k;  // bytes per row actually read: in rounded up to 64
  const float* bias;
  float* y;
  int y_stride;
  bool accumulate;
};

// -128 * sum_i a[r][i] for rows [r0, r0 + n), into neg[0, n).
SMODP_VNNI void offset_terms(const Args& a, int r0, int n, int32_t* neg) {
  const __m512i ones = _mm512_set1_epi8(1);
  for (int r = 0; r < n; ++r) {
    const int8_t* ar = a.qa + static_cast<long>(r0 + r) * a.qa_stride;
    __m512i acc = _mm512_setzero_si512();
    for (int k = 0; k < a.k; k += 64) dpbusd(acc, ones, _mm512_loadu_si512(ar + k));
    neg[r] = -128 * reduce1(acc);
  }
}

// The float epilogue of 4 consecutive outputs of one token row: the same IEEE operations in the
// same order as store_i8_result, four lanes at a time.
SMODP_VNNI inline void store4(const Args& a, int r, int o0, __m128i acc) {
  const __m128 scale = _mm_mul_ps(_mm_set1_ps(a.sa[r]), _mm_loadu_ps(a.sw + o0));
  __m128 v = _mm_mul_ps(_mm_cvtepi32_ps(acc), scale);
  if (a.bias) v = _mm_add_ps(v, _mm_loadu_ps(a.bias + o0));
  float* yr = a.y + static_cast<long>(r) * a.y_stride + o0;
  if (a.accumulate) v = _mm_add_ps(_mm_loadu_ps(yr), v);
  _mm_storeu_ps(yr, v);
}

// One tile: weight rows [o0, o0 + OB) x token rows [r0, r0 + RB). neg[i] is the offset term of
// row r0 + i; pf, if not null, is the first of the next tile's weight rows, to prefetch.
template <int RB, int OB>
SMODP_VNNI void tile(const Args& a, int r0, int o0, const int32_t* neg, const int8_t* pf) {
  const __m512i flip = _mm512_set1_epi8(static_cast<char>(0x80));
  __m512i acc[RB][OB];
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r) {
    // The offset term rides in lane 0, so the reduction yields the exact dot product.
    const __m512i init = _mm512_castsi128_si512(_mm_cvtsi32_si128(neg[r]));
#pragma GCC unroll 16
    for (int j = 0; j < OB; ++j) acc[r][j] = init;
  }
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  const int8_t* wr = a.w + static_cast<long>(o0) * a.w_stride;
  for (int k = 0; k < a.k; k += 64) {
    __m512i wv[OB];
#pragma GCC unroll 16
    for (int j = 0; j < OB; ++j)
      wv[j] =
          _mm512_xor_si512(_mm512_loadu_si512(wr + static_cast<long>(j) * a.w_stride + k), flip);
    if (pf) {
#pragma GCC unroll 16
      for (int j = 0; j < OB; ++j)
        _mm_prefetch(reinterpret_cast<const char*>(pf + static_cast<long>(j) * a.w_stride + k),
                     _MM_HINT_T0);
    }
#pragma GCC unroll 16
    for (int r = 0; r < RB; ++r) {
      const __m512i av = _mm512_loadu_si512(ar + static_cast<long>(r) * a.qa_stride + k);
#pragma GCC unroll 16
      for (int j = 0; j < OB; ++j) dpbusd(acc[r][j], wv[j], av);
    }
  }
  if constexpr (OB == kOutTile) {
    int r = 0;
#pragma GCC unroll 16
    for (; r + 4 <= RB; r += 4) {
      alignas(64) int32_t s[16];
      _mm512_store_si512(s, reduce16(&acc[r][0]));
#pragma GCC unroll 16
      for (int i = 0; i < 4; ++i)
        store4(a, r0 + r + i, o0, _mm_load_si128(reinterpret_cast<const __m128i*>(s + 4 * i)));
    }
#pragma GCC unroll 16
    for (; r < RB; ++r) store4(a, r0 + r, o0, reduce4(acc[r]));
  } else {
#pragma GCC unroll 16
    for (int r = 0; r < RB; ++r) {
      float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride;
#pragma GCC unroll 16
      for (int j = 0; j < OB; ++j)
        store_i8_result(reduce1(acc[r][j]), a.sa[r0 + r], a.sw[o0 + j], a.bias, o0 + j, yr + o0 + j,
                        a.accumulate);
    }
  }
}

using TileFn = void (*)(const Args&, int, int, const int32_t*, const int8_t*);

template <int OB>
constexpr TileFn kTiles[kRowTile] = {tile<1, OB>, tile<2, OB>, tile<3, OB>,
                                     tile<4, OB>, tile<5, OB>, tile<6, OB>};

// Splits n token rows into ceil(n / kRowTile) groups of nearly equal size (10 -> 5 + 5,
// 34 -> 6 6 6 6 5 5), so no tile runs with a few rows and mostly idle weight loads.
struct RowSplit {
  int groups, base, extra;  // the first `extra` groups have base + 1 rows
  explicit RowSplit(int n)
      : groups((n + kRowTile - 1) / kRowTile), base(n / groups), extra(n % groups) {}
  int size(int g) const { return base + (g < extra ? 1 : 0); }
};

}  // namespace

void linear_i8_avx512vnni(const int8_t* qa, const float* sa, int rows, int qa_stride,
                          const int8_t* w, const float* sw, int w_stride, int in, int out,
                          const float* bias, float* y, int y_stride, bool accumulate) {
  static constexpr const TileFn* kByOut[kOutTile] = {kTiles<1>, kTiles<2>, kTiles<3>, kTiles<4>};
  const Args a{qa, sa, qa_stride, w, sw, w_stride, (in + 63) & ~63, bias, y, y_stride, accumulate};
  int32_t neg[kRowGroup];
  // Rows beyond the stack's group size (never in the deployed models) take another pass over
  // the weights.
  for (int g0 = 0; g0 < rows; g0 += kRowGroup) {
    const int n = rows - g0 < kRowGroup ? rows - g0 : kRowGroup;
    offset_terms(a, g0, n, neg);
    const RowSplit split(n);
    for (int o0 = 0; o0 < out; o0 += kOutTile) {
      const int ob = out - o0 < kOutTile ? out - o0 : kOutTile;
      const int next = o0 + kOutTile;
      // Only the first row group prefetches: the others find the rows in L1 already.
      const int8_t* pf = next + kOutTile <= out ? w + static_cast<long>(next) * w_stride : nullptr;
      int r0 = 0;
      for (int gi = 0; gi < split.groups; ++gi) {
        const int rb = split.size(gi);
        kByOut[ob - 1][rb - 1](a, g0 + r0, o0, neg + r0, gi == 0 ? pf : nullptr);
        r0 += rb;
      }
    }
  }
}

}  // namespace smodp::runtime::kernels

#endif  // __x86_64__
