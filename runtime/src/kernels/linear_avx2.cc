// AVX2 linear kernels.
//
// int8: the sign trick. vpmaddubsw needs one unsigned operand, so it gets |a| and w takes a's
// sign (vpsignb); each 16-bit pair sum is at most 2 * 128 * 127 < 32767, so nothing saturates
// and the int32 sums (vpmaddwd by ones) are exact: bit-identical to the scalar path. This needs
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

constexpr int kRowBlock = 2;
constexpr int kOutBlock = 4;

SMODP_AVX2 inline __m128i hsum4(__m256i a, __m256i b, __m256i c, __m256i d) {
  __m256i abcd = _mm256_hadd_epi32(_mm256_hadd_epi32(a, b), _mm256_hadd_epi32(c, d));
  return _mm_add_epi32(_mm256_castsi256_si128(abcd), _mm256_extracti128_si256(abcd, 1));
}

SMODP_AVX2 inline int32_t hsum1(__m256i v) {
  __m128i x = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
  x = _mm_add_epi32(x, _mm_shuffle_epi32(x, 0x4e));
  x = _mm_add_epi32(x, _mm_shuffle_epi32(x, 0xb1));
  return _mm_cvtsi128_si32(x);
}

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

template <int RB, int OB>
SMODP_AVX2 void block_i8(const ArgsI8& a, int r0, int o0) {
  const __m256i ones = _mm256_set1_epi16(1);
  __m256i acc[RB][OB];
  for (int r = 0; r < RB; ++r)
    for (int j = 0; j < OB; ++j) acc[r][j] = _mm256_setzero_si256();
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  const int8_t* wr = a.w + static_cast<long>(o0) * a.w_stride;
  for (int k = 0; k < a.k; k += 32) {
    __m256i wv[OB];
    for (int j = 0; j < OB; ++j)
      wv[j] = _mm256_loadu_si256(
          reinterpret_cast<const __m256i*>(wr + static_cast<long>(j) * a.w_stride + k));
    for (int r = 0; r < RB; ++r) {
      const __m256i av = _mm256_loadu_si256(
          reinterpret_cast<const __m256i*>(ar + static_cast<long>(r) * a.qa_stride + k));
      const __m256i abs_a = _mm256_sign_epi8(av, av);
      for (int j = 0; j < OB; ++j) {
        const __m256i p16 = _mm256_maddubs_epi16(abs_a, _mm256_sign_epi8(wv[j], av));
        acc[r][j] = _mm256_add_epi32(acc[r][j], _mm256_madd_epi16(p16, ones));
      }
    }
  }
  for (int r = 0; r < RB; ++r) {
    int32_t sums[kOutBlock];
    if constexpr (OB == 4) {
      _mm_storeu_si128(reinterpret_cast<__m128i*>(sums),
                       hsum4(acc[r][0], acc[r][1], acc[r][2], acc[r][3]));
    } else {
      for (int j = 0; j < OB; ++j) sums[j] = hsum1(acc[r][j]);
    }
    float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride;
    for (int j = 0; j < OB; ++j)
      store_i8_result(sums[j], a.sa[r0 + r], a.sw[o0 + j], a.bias, o0 + j, yr + o0 + j,
                      a.accumulate);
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

using BlockI8 = void (*)(const ArgsI8&, int, int);
using BlockF32 = void (*)(const ArgsF32&, int, int);

}  // namespace

void linear_i8_avx2(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                    const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                    int y_stride, bool accumulate) {
  static_assert(kRowBlock == 2 && kOutBlock == 4, "dispatch tables below assume 2x4 blocks");
  static constexpr BlockI8 kBlocks[kRowBlock][kOutBlock] = {
      {block_i8<1, 1>, block_i8<1, 2>, block_i8<1, 3>, block_i8<1, 4>},
      {block_i8<2, 1>, block_i8<2, 2>, block_i8<2, 3>, block_i8<2, 4>}};
  const ArgsI8 a{qa,   sa, qa_stride, w,         sw, w_stride, (in + 63) & ~63,
                 bias, y,  y_stride,  accumulate};
  for (int o0 = 0; o0 < out; o0 += kOutBlock) {
    const int ob = out - o0 < kOutBlock ? out - o0 : kOutBlock;
    for (int r0 = 0; r0 < rows; r0 += kRowBlock) {
      const int rb = rows - r0 < kRowBlock ? rows - r0 : kRowBlock;
      kBlocks[rb - 1][ob - 1](a, r0, o0);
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
