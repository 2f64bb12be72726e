// AVX-512 VNNI int8 linear over the packed weight layout (kernels.h, models/int8_layout.h).
// One 64-byte weight vector holds 4 consecutive inputs of 16 output channels, so one zmm
// accumulator holds 16 outputs of one token row: per group of 4 inputs, vpdpbusd multiplies
// the weight vector by that row's 4 activation bytes broadcast to every lane. The sums need
// no horizontal reduction, and the epilogue stores 16 outputs per instruction.
//
// vpdpbusd multiplies unsigned by signed bytes. The weights take the unsigned side, offset by
// 128 (a byte XOR once per loaded weight vector, shared by every token row of the tile); the
// activations are the signed side, broadcast straight from memory. The offset's contribution
// 128 * sum_i a[r][i] is computed once per call per token row and is the accumulators'
// (negated) initial value. All of it is exact int32 arithmetic, so the result equals the
// scalar path's bit for bit, with no bound on w or a.
//
// Blocking: a tile is 1 or 2 channel blocks (16 or 32 outputs, see kL1ActivationBytes) x up to
// 12 token rows (up to 24 zmm accumulators). Its weights are read from memory once (prefetched
// into L2 ahead of use) and reused from cache by the other row groups.
#if defined(__x86_64__)

#include <immintrin.h>

#include "kernels/kernels.h"
#include "kernels/vnni_ops.h"

// GCC 12's AVX-512 lane-extract and masked-load intrinsics pass an undefined-vector placeholder
// that its own -Wuninitialized flags once inlined into a target-attribute function: a false
// alarm.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

// The loops over registers carry `#pragma GCC unroll`: unless they are unrolled before GCC
// scalarises the arrays of vectors, the accumulators live on the stack.

namespace smodp::runtime::kernels {

namespace {

constexpr int kBlockTile = 2;  // channel blocks (16 outputs each) per tile
constexpr int kRowTile = 12;   // token rows per tile at most
constexpr int kRowGroup = 96;  // token rows whose offset terms live on the stack at once
// Activation bytes of one row group that still leave L1 room for the weight stream. Below it a
// tile is one channel block: the weights are then one sequential stream, which the hardware
// prefetcher follows across tiles (two blocks read side by side restart two streams 16 KiB
// apart at every tile of a 1024-input layer: fc1_t10 cold about 0.45 ms against 0.55-0.6 ms,
// bench_kernels on the loaded machine). Above it the activations come from L2 on every tile,
// and two blocks per tile halve that traffic (fc2_t10, 7680 inputs: about 0.35 ms against
// 0.55 ms).
constexpr int kL1ActivationBytes = 16 << 10;
// Each weight stream is prefetched into L2 this many bytes ahead, one line per line read. The
// hardware prefetcher alone left the stream at 12-16 GB/s; 4 KiB ahead it read fc1_t10 cold in
// about 0.40-0.43 ms against 0.53-0.67 ms, and fc2_t10 in 0.32 against 0.42-0.62 ms (2 KiB
// ahead into L1 and 8 KiB into L2 were in between; loaded machine, medians of 3, 2 rounds).
// Past the end of a block it prefetches the next block's (or the next layer's) bytes: harmless.
constexpr int kPrefetchBytes = 4096;

using vnni::dpbusd;
using vnni::dpbusd_bcast;

struct Args {
  const int8_t* qa;
  const float* sa;
  int qa_stride;
  const int8_t* w;
  const float* sw;
  int w_stride;
  int k;  // inputs actually read: in rounded up to 64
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
    neg[r] = -128 * _mm512_reduce_add_epi32(acc);
  }
}

// One tile: channel blocks [b0, b0 + OB) x token rows [r0, r0 + RB). neg[i] is the offset term
// of row r0 + i; last is the mask of the outputs of block b0 + OB - 1 that exist.
template <int RB, int OB>
SMODP_VNNI void tile(const Args& a, int r0, int b0, __mmask16 last, const int32_t* neg) {
  const __m512i flip = _mm512_set1_epi8(static_cast<char>(0x80));
  const long block_bytes = 16L * a.w_stride;
  __m512i acc[RB][OB];
#pragma GCC unroll 16
  for (int r = 0; r < RB; ++r) {
    const __m512i init = _mm512_set1_epi32(neg[r]);
#pragma GCC unroll 16
    for (int j = 0; j < OB; ++j) acc[r][j] = init;
  }
  const int8_t* ar = a.qa + static_cast<long>(r0) * a.qa_stride;
  const int8_t* wb = a.w + b0 * block_bytes;
  // Group g of 4 inputs: 64 weight bytes at 64g in each block, 4 activation bytes at 4g.
  for (int g = 0; g < a.k / 4; ++g) {
    __m512i wv[OB];
#pragma GCC unroll 16
    for (int j = 0; j < OB; ++j)
      wv[j] = _mm512_xor_si512(_mm512_loadu_si512(wb + j * block_bytes + 64L * g), flip);
#pragma GCC unroll 16
    for (int j = 0; j < OB; ++j)
      _mm_prefetch(reinterpret_cast<const char*>(wb + j * block_bytes + 64L * g + kPrefetchBytes),
                   _MM_HINT_T1);
#pragma GCC unroll 16
    for (int r = 0; r < RB; ++r) {
      const int8_t* ap = ar + static_cast<long>(r) * a.qa_stride + 4 * g;
#pragma GCC unroll 16
      for (int j = 0; j < OB; ++j) dpbusd_bcast(acc[r][j], wv[j], ap);
    }
  }
  // The epilogue: store_i8_result's IEEE operations in its order, 16 outputs at a time.
#pragma GCC unroll 16
  for (int j = 0; j < OB; ++j) {
    const int o = (b0 + j) * 16;
    const __mmask16 m = j == OB - 1 ? last : static_cast<__mmask16>(0xffff);
    const __m512 swv = _mm512_maskz_loadu_ps(m, a.sw + o);
    const __m512 bv = a.bias ? _mm512_maskz_loadu_ps(m, a.bias + o) : _mm512_setzero_ps();
#pragma GCC unroll 16
    for (int r = 0; r < RB; ++r) {
      const __m512 scale = _mm512_mul_ps(_mm512_set1_ps(a.sa[r0 + r]), swv);
      __m512 v = _mm512_mul_ps(_mm512_cvtepi32_ps(acc[r][j]), scale);
      if (a.bias) v = _mm512_add_ps(v, bv);
      float* yr = a.y + static_cast<long>(r0 + r) * a.y_stride + o;
      if (a.accumulate) v = _mm512_add_ps(_mm512_maskz_loadu_ps(m, yr), v);
      _mm512_mask_storeu_ps(yr, m, v);
    }
  }
}

using TileFn = void (*)(const Args&, int, int, __mmask16, const int32_t*);

template <int OB>
constexpr TileFn kTiles[kRowTile] = {tile<1, OB>, tile<2, OB>,  tile<3, OB>,  tile<4, OB>,
                                     tile<5, OB>, tile<6, OB>,  tile<7, OB>,  tile<8, OB>,
                                     tile<9, OB>, tile<10, OB>, tile<11, OB>, tile<12, OB>};

// Splits n token rows into ceil(n / kRowTile) groups of nearly equal size (34 -> 12 11 11),
// so no tile runs with a few rows and mostly idle weight loads.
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
  static constexpr const TileFn* kByBlocks[kBlockTile] = {kTiles<1>, kTiles<2>};
  const Args a{qa, sa, qa_stride, w, sw, w_stride, (in + 63) & ~63, bias, y, y_stride, accumulate};
  const int blocks = (out + 15) / 16;
  const int tail = out - (blocks - 1) * 16;  // outputs of the last block, 1..16
  const __mmask16 tail_mask = static_cast<__mmask16>(tail == 16 ? 0xffff : (1u << tail) - 1);
  int32_t neg[kRowGroup];
  // Rows beyond the stack's group size (never in the deployed models) take another pass over
  // the weights.
  for (int g0 = 0; g0 < rows; g0 += kRowGroup) {
    const int n = rows - g0 < kRowGroup ? rows - g0 : kRowGroup;
    offset_terms(a, g0, n, neg);
    const RowSplit split(n);
    const int largest = split.base + (split.extra ? 1 : 0);
    const int per_tile = largest * a.k > kL1ActivationBytes ? kBlockTile : 1;
    for (int b0 = 0; b0 < blocks; b0 += per_tile) {
      const int ob = blocks - b0 < per_tile ? blocks - b0 : per_tile;
      const __mmask16 last = b0 + ob == blocks ? tail_mask : static_cast<__mmask16>(0xffff);
      int r0 = 0;
      for (int gi = 0; gi < split.groups; ++gi) {
        const int rb = split.size(gi);
        kByBlocks[ob - 1][rb - 1](a, g0 + r0, b0, last, neg + r0);
        r0 += rb;
      }
    }
  }
}

}  // namespace smodp::runtime::kernels

#endif  // __x86_64__
