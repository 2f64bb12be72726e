// AVX-VNNI int8 linear: the AVX-512 VNNI kernel's scheme (linear_avx512.cc) on 256-bit
// registers, for CPUs that have vpdpbusd in its VEX form but no AVX-512 (many x86 robot
// boards). One half of a 64-byte weight group is 4 consecutive inputs of 8 output channels, so
// a ymm accumulator holds 8 outputs of one token row and a block of 16 channels takes two.
//
// As there, the weights are the unsigned operand, offset by 128 with one XOR per loaded vector
// (shared by every row of the tile); the activations are the signed operand, broadcast from
// memory; 128 * sum_i a[r][i] is subtracted through the accumulators' initial value. Exact
// int32 arithmetic throughout, and the epilogue is store_i8_result's: bit-identical to scalar.
//
// Registers: 16 ymm. A tile of 6 rows x 2 halves uses 12 accumulators, 2 weight vectors and
// the XOR constant.
#if defined(__x86_64__)

#include <immintrin.h>

#include "kernels/kernels.h"

#define SMODP_AVXVNNI __attribute__((target("avx2,avxvnni")))

namespace smodp::runtime::kernels {

namespace {

constexpr int kRowTile = 6;
constexpr int kRowGroup = 96;         // rows whose offset terms live on the stack at once
constexpr int kPrefetchBytes = 4096;  // as in linear_avx512.cc: one line ahead per line read

typedef int32_t __attribute__((may_alias, aligned(1))) word_alias;

// acc += dot4(u, the 4 signed bytes at s in every lane). The asm keeps GCC 12 from copying
// the accumulator around the intrinsic.
SMODP_AVXVNNI inline void dpbusd_bcast(__m256i& acc, __m256i u, const int8_t* s) {
  const __m256i sv = _mm256_set1_epi32(*reinterpret_cast<const word_alias*>(s));
#if defined(__GNUC__) && !defined(__clang__)
  __asm__("%{vex%} vpdpbusd %2, %1, %0" : "+x"(acc) : "x"(u), "x"(sv));
#else
  acc = _mm256_dpbusd_avx_epi32(acc, u, sv);
#endif
}

struct Args {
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

// -128 * sum_i a[r][i] for rows [r0, r0 + n), into neg[0, n).
SMODP_AVXVNNI void offset_terms(const Args& a, int r0, int n, int32_t* neg) {
  const __m256i ones = _mm256_set1_epi8(1);
  for (int r = 0; r < n; ++r) {
    const int8_t* ar = a.qa + static_cast<long>(r0 + r) * a.qa_stride;
    __m256i acc = _mm256_setzero_si256();
    for (int k = 0; k < a.k; k += 32)
      acc = _mm256_dpbusd_avx_epi32(acc, ones,
                                    _mm256_loadu_si256(reinterpret_cast<const __m256i*>(ar + k)));
    int32_t lanes[8];
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(lanes), acc);
    int32_t s = 0;
    for (int l = 0; l < 8; ++l) s += lanes[l];
    neg[r] = -128 * s;
  }
}

// store_i8_result for 8 outputs of token rows [r0, r0 + RB), or one at a time for a partial
// half (valid < 8).
// Inlined so the accumulators' address never escapes: otherwise GCC keeps them on the stack
// through the whole dot-product loop.
template <int RB>
SMODP_AVXVNNI __attribute__((always_inline)) inline void store_half(const Args& a, int r0, int o,
                                                                    int valid, const __m256i* acc) {
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r) {
    float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride + o;
    if (valid == 8) {
      const __m256 scale = _mm256_mul_ps(_mm256_set1_ps(a.sa[r0 + r]), _mm256_loadu_ps(a.sw + o));
      __m256 v = _mm256_mul_ps(_mm256_cvtepi32_ps(acc[r]), scale);
      if (a.bias) v = _mm256_add_ps(v, _mm256_loadu_ps(a.bias + o));
      if (a.accumulate) v = _mm256_add_ps(_mm256_loadu_ps(yr), v);
      _mm256_storeu_ps(yr, v);
    } else {
      int32_t sums[8];
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(sums), acc[r]);
      for (int c = 0; c < valid; ++c)
        store_i8_result(sums[c], a.sa[r0 + r], a.sw[o + c], a.bias, o + c, yr + c, a.accumulate);
    }
  }
}

// Channel block b (outputs 16b .. 16b + n - 1) x token rows [r0, r0 + RB); OB halves of 8
// channels (1 when the block's outputs all lie in its first half).
template <int RB, int OB>
SMODP_AVXVNNI void tile(const Args& a, int r0, int b, int n, const int32_t* neg) {
  const __m256i flip = _mm256_set1_epi8(static_cast<char>(0x80));
  __m256i acc[OB][RB];
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r) {
    const __m256i init = _mm256_set1_epi32(neg[r]);
#pragma GCC unroll 2
    for (int j = 0; j < OB; ++j) acc[j][r] = init;
  }
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  const int8_t* wb = a.w + static_cast<long>(b) * 16 * a.w_stride;
  const int groups = a.k / 4;
  for (int g = 0; g < groups; ++g) {
    const int8_t* wg = wb + 64L * g;
    __m256i wv[OB];
#pragma GCC unroll 2
    for (int j = 0; j < OB; ++j)
      wv[j] =
          _mm256_xor_si256(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(wg + 32 * j)), flip);
    // One prefetch per 64-byte line: every group is one line of the block's stream.
    _mm_prefetch(reinterpret_cast<const char*>(wg + kPrefetchBytes), _MM_HINT_T1);
#pragma GCC unroll 16
    for (int r = 0; r < RB; ++r) {
      const int8_t* ap = ar + static_cast<long>(r) * a.qa_stride + 4 * g;
#pragma GCC unroll 2
      for (int j = 0; j < OB; ++j) dpbusd_bcast(acc[j][r], wv[j], ap);
    }
  }
#pragma GCC unroll 2
  for (int j = 0; j < OB; ++j) {
    const int valid = n - 8 * j < 8 ? n - 8 * j : 8;
    store_half<RB>(a, r0, b * 16 + 8 * j, valid, acc[j]);
  }
}

using TileFn = void (*)(const Args&, int, int, int, const int32_t*);

template <int OB>
constexpr TileFn kTiles[kRowTile] = {tile<1, OB>, tile<2, OB>, tile<3, OB>,
                                     tile<4, OB>, tile<5, OB>, tile<6, OB>};

}  // namespace

void linear_i8_avxvnni(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                       const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                       int y_stride, bool accumulate) {
  static constexpr const TileFn* kByHalves[2] = {kTiles<1>, kTiles<2>};
  const Args a{qa, sa, qa_stride, w, sw, w_stride, (in + 63) & ~63, bias, y, y_stride, accumulate};
  int32_t neg[kRowGroup];
  for (int g0 = 0; g0 < rows; g0 += kRowGroup) {
    const int n_rows = rows - g0 < kRowGroup ? rows - g0 : kRowGroup;
    offset_terms(a, g0, n_rows, neg);
    // Rows split into nearly equal tiles (14 -> 5 5 4), so no tile runs nearly empty.
    const int groups = (n_rows + kRowTile - 1) / kRowTile;
    const int base = n_rows / groups, extra = n_rows % groups;
    // Blocks outside: a block's weights come from memory once, then from cache for the other
    // row tiles.
    for (int b = 0; b * 16 < out; ++b) {
      const int n = out - b * 16 < 16 ? out - b * 16 : 16;
      const TileFn* tiles = kByHalves[n > 8 ? 1 : 0];
      int r0 = 0;
      for (int t = 0; t < groups; ++t) {
        const int rb = base + (t < extra ? 1 : 0);
        tiles[rb - 1](a, g0 + r0, b, n, neg + r0);
        r0 += rb;
      }
    }
  }
}

}  // namespace smodp::runtime::kernels

#endif  // __x86_64__
