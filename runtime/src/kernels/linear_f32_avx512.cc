// AVX-512 float32 linear in the documented order (kernels.h): each dot product keeps 8
// partial sums, so one zmm register carries two dot products side by side, lanes 0-7 for
// output o and 8-15 for output o + 1 of the same token row. The x row's 8 values are
// broadcast to both halves; the two weight rows' 8 values fill one half each. Multiply and
// add stay separate instructions (the order rounds every product), so each lane performs the
// scalar sequence exactly.
//
// A tile is up to 4 token rows x 4 output pairs (16 accumulators). An odd last output goes to
// the AVX2 kernel, which computes the same bits.
#if defined(__x86_64__)

#include <immintrin.h>

#include "kernels/kernels.h"

// GCC 12's AVX-512 broadcast intrinsics pass an undefined-vector placeholder that its own
// -Wmaybe-uninitialized flags once inlined into a target-attribute function: a false alarm.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#define SMODP_AVX512F __attribute__((target("avx2,avx512f,avx512dq")))

namespace smodp::runtime::kernels {
namespace {

constexpr int kRowBlock = 4;
constexpr int kPairBlock = 4;

struct Args {
  const float* x;
  int x_stride;
  const float* w;
  int in;
  const float* bias;
  float* y;
  int y_stride;
  bool accumulate;
};

template <int RB, int PB>
SMODP_AVX512F void block(const Args& a, int r0, int o0) {
  __m512 acc[RB][PB];
#pragma GCC unroll 4
  for (int r = 0; r < RB; ++r)
#pragma GCC unroll 4
    for (int j = 0; j < PB; ++j) acc[r][j] = _mm512_setzero_ps();
  const float* xr = a.x + static_cast<long>(r0) * a.x_stride;
  const float* wr = a.w + static_cast<long>(o0) * a.in;
  const int body = a.in & ~7;
  for (int i = 0; i < body; i += 8) {
    __m512 wv[PB];
#pragma GCC unroll 4
    for (int j = 0; j < PB; ++j) {
      const float* w0 = wr + static_cast<long>(2 * j) * a.in + i;
      wv[j] = _mm512_insertf32x8(_mm512_castps256_ps512(_mm256_loadu_ps(w0)),
                                 _mm256_loadu_ps(w0 + a.in), 1);
    }
#pragma GCC unroll 4
    for (int r = 0; r < RB; ++r) {
      const __m512 xv =
          _mm512_broadcast_f32x8(_mm256_loadu_ps(xr + static_cast<long>(r) * a.x_stride + i));
#pragma GCC unroll 4
      for (int j = 0; j < PB; ++j) acc[r][j] = _mm512_add_ps(acc[r][j], _mm512_mul_ps(xv, wv[j]));
    }
  }
  for (int r = 0; r < RB; ++r) {
    const float* xrow = xr + static_cast<long>(r) * a.x_stride;
    float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride;
    for (int j = 0; j < PB; ++j) {
      float p[16];
      _mm512_storeu_ps(p, acc[r][j]);
      for (int h = 0; h < 2; ++h) {
        const int o = 2 * j + h;
        const float* wrow = wr + static_cast<long>(o) * a.in;
        float* part = p + 8 * h;
        for (int t = 0; body + t < a.in; ++t) part[t] = part[t] + xrow[body + t] * wrow[body + t];
        store_f32_result(reduce_f32_partials(part), a.bias, o0 + o, yr + o0 + o, a.accumulate);
      }
    }
  }
}

using Block = void (*)(const Args&, int, int);

}  // namespace

void linear_f32_avx512(const float* x, int rows, int x_stride, const float* w, int in, int out,
                       const float* bias, float* y, int y_stride, bool accumulate) {
  static_assert(kRowBlock == 4 && kPairBlock == 4, "the table below assumes 4 x 4 blocks");
  static constexpr Block kBlocks[kRowBlock][kPairBlock] = {
      {block<1, 1>, block<1, 2>, block<1, 3>, block<1, 4>},
      {block<2, 1>, block<2, 2>, block<2, 3>, block<2, 4>},
      {block<3, 1>, block<3, 2>, block<3, 3>, block<3, 4>},
      {block<4, 1>, block<4, 2>, block<4, 3>, block<4, 4>}};
  const Args a{x, x_stride, w, in, bias, y, y_stride, accumulate};
  const int pairs = out / 2;
  for (int p0 = 0; p0 < pairs; p0 += kPairBlock) {
    const int pb = pairs - p0 < kPairBlock ? pairs - p0 : kPairBlock;
    for (int r0 = 0; r0 < rows; r0 += kRowBlock) {
      const int rb = rows - r0 < kRowBlock ? rows - r0 : kRowBlock;
      kBlocks[rb - 1][pb - 1](a, r0, 2 * p0);
    }
  }
  if (out % 2)
    linear_f32_avx2(x, rows, x_stride, w + static_cast<long>(out - 1) * in, in, 1,
                    bias ? bias + out - 1 : nullptr, y + out - 1, y_stride, accumulate);
}

}  // namespace smodp::runtime::kernels

#endif  // __x86_64__
