// AVX-512 VNNI int8 linear. vpdpbusd multiplies unsigned by signed bytes, so activations are
// offset to unsigned (a + 128, a byte XOR) and the offset's contribution 128 * sum_i w[o][i]
// is subtracted per output. All of it is exact int32 arithmetic, so the result equals the
// scalar path's bit for bit; unlike the AVX2 sign trick it also needs no bound on w.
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

namespace smodp::runtime::kernels {

namespace {

constexpr int kRowBlock = 4;
constexpr int kOutBlock = 4;

SMODP_VNNI inline __m256i fold_to_256(__m512i v) {
  return _mm256_add_epi32(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64(v, 1));
}

// Four horizontal sums in one go: the hadd tree costs far less than four separate ones.
SMODP_VNNI inline __m128i hsum4(__m512i a, __m512i b, __m512i c, __m512i d) {
  __m256i ab = _mm256_hadd_epi32(fold_to_256(a), fold_to_256(b));
  __m256i cd = _mm256_hadd_epi32(fold_to_256(c), fold_to_256(d));
  __m256i abcd = _mm256_hadd_epi32(ab, cd);
  return _mm_add_epi32(_mm256_castsi256_si128(abcd), _mm256_extracti128_si256(abcd, 1));
}

template <int OB>
SMODP_VNNI inline void hsum_block(const __m512i* acc, int32_t* out) {
  if constexpr (OB == 4) {
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out), hsum4(acc[0], acc[1], acc[2], acc[3]));
  } else {
    for (int j = 0; j < OB; ++j) {
      const __m256i v = fold_to_256(acc[j]);
      __m128i x = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
      x = _mm_add_epi32(x, _mm_shuffle_epi32(x, 0x4e));
      x = _mm_add_epi32(x, _mm_shuffle_epi32(x, 0xb1));
      out[j] = _mm_cvtsi128_si32(x);
    }
  }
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

// 128 * sum_i w[o][i] for OB consecutive outputs.
template <int OB>
SMODP_VNNI void offset_terms(const Args& a, int o0, int32_t* corr) {
  const __m512i offset = _mm512_set1_epi8(static_cast<char>(0x80));
  __m512i acc[OB];
  for (int j = 0; j < OB; ++j) acc[j] = _mm512_setzero_si512();
  for (int k = 0; k < a.k; k += 64)
    for (int j = 0; j < OB; ++j) {
      __m512i wv = _mm512_loadu_si512(a.w + static_cast<long>(o0 + j) * a.w_stride + k);
      acc[j] = _mm512_dpbusd_epi32(acc[j], offset, wv);
    }
  hsum_block<OB>(acc, corr);
}

template <int RB, int OB>
SMODP_VNNI void block(const Args& a, int r0, int o0, const int32_t* corr) {
  const __m512i flip = _mm512_set1_epi8(static_cast<char>(0x80));
  __m512i acc[RB][OB];
  for (int r = 0; r < RB; ++r)
    for (int j = 0; j < OB; ++j) acc[r][j] = _mm512_setzero_si512();
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  const int8_t* wr = a.w + static_cast<long>(o0) * a.w_stride;
  for (int k = 0; k < a.k; k += 64) {
    __m512i wv[OB];
    for (int j = 0; j < OB; ++j)
      wv[j] = _mm512_loadu_si512(wr + static_cast<long>(j) * a.w_stride + k);
    for (int r = 0; r < RB; ++r) {
      __m512i av =
          _mm512_xor_si512(_mm512_loadu_si512(ar + static_cast<long>(r) * a.qa_stride + k), flip);
      for (int j = 0; j < OB; ++j) acc[r][j] = _mm512_dpbusd_epi32(acc[r][j], av, wv[j]);
    }
  }
  for (int r = 0; r < RB; ++r) {
    int32_t sums[kOutBlock];
    hsum_block<OB>(acc[r], sums);
    float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride;
    for (int j = 0; j < OB; ++j)
      store_i8_result(sums[j] - corr[j], a.sa[r0 + r], a.sw[o0 + j], a.bias, o0 + j, yr + o0 + j,
                      a.accumulate);
  }
}

using BlockFn = void (*)(const Args&, int, int, const int32_t*);
using OffsetFn = void (*)(const Args&, int, int32_t*);

}  // namespace

void linear_i8_avx512vnni(const int8_t* qa, const float* sa, int rows, int qa_stride,
                          const int8_t* w, const float* sw, int w_stride, int in, int out,
                          const float* bias, float* y, int y_stride, bool accumulate) {
  static_assert(kRowBlock == 4 && kOutBlock == 4, "dispatch tables below assume 4x4 blocks");
  static constexpr BlockFn kBlocks[kRowBlock][kOutBlock] = {
      {block<1, 1>, block<1, 2>, block<1, 3>, block<1, 4>},
      {block<2, 1>, block<2, 2>, block<2, 3>, block<2, 4>},
      {block<3, 1>, block<3, 2>, block<3, 3>, block<3, 4>},
      {block<4, 1>, block<4, 2>, block<4, 3>, block<4, 4>}};
  static constexpr OffsetFn kOffsets[kOutBlock] = {offset_terms<1>, offset_terms<2>,
                                                   offset_terms<3>, offset_terms<4>};
  const Args a{qa, sa, qa_stride, w, sw, w_stride, (in + 63) & ~63, bias, y, y_stride, accumulate};
  // Output blocks outside, rows inside: each weight row comes from memory once and is then
  // reused from L1 by every row block.
  for (int o0 = 0; o0 < out; o0 += kOutBlock) {
    const int ob = out - o0 < kOutBlock ? out - o0 : kOutBlock;
    int32_t corr[kOutBlock];
    kOffsets[ob - 1](a, o0, corr);
    for (int r0 = 0; r0 < rows; r0 += kRowBlock) {
      const int rb = rows - r0 < kRowBlock ? rows - r0 : kRowBlock;
      kBlocks[rb - 1][ob - 1](a, r0, o0, corr);
    }
  }
}

}  // namespace smodp::runtime::kernels

#endif  // __x86_64__
