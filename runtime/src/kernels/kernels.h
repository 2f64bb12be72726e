// Compute kernels of the executor: flat C-style functions, no exceptions, no heap, no locks,
// no system calls. Each SIMD path has a scalar twin and matches it bit for bit:
//
// - int8 linear: the integer dot products are exact on every path (int32 accumulation of
//   products bounded by 127*127), and the float epilogue below is one inline function shared
//   by all paths, so the result cannot differ;
// - int4 linear: the same exact int32 dot products, one per group of 32 inputs, and the group
//   scales combined in one fixed float order written once (add_i4_group, store_i4_result);
// - float32 linear: one fixed summation order (8 interleaved partial sums, then a fixed
//   tree) that the SIMD path reproduces lane for lane, compiled with -ffp-contract=off.
#pragma once

#include <cstdint>

#include "smodp/runtime/kernels.h"

namespace smodp::runtime::kernels {

// Per-row symmetric int8 quantisation: s[r] = max|x[r]| / 127, q = nearbyint(x * (127 / max))
// clamped to [-127, 127]; an all-zero row gives s = 0 and q = 0. Bytes cols..q_stride-1 of
// every q row are zeroed, so q can feed linear_i8 with in = cols. Every kernel path uses it;
// the CPU picks a vector clone with the scalar loop's bits. Non-finite inputs are the
// caller's problem (the executor checks its observations); they produce some q in range,
// never undefined behaviour.
void quantize_rows_i8(const float* x, int rows, int cols, int x_stride, int8_t* q, int q_stride,
                      float* scales);
// The plain loop that defines it (quantize_rows_i8 may run a vector clone with the same bits).
void quantize_rows_i8_scalar(const float* x, int rows, int cols, int x_stride, int8_t* q,
                             int q_stride, float* scales);

// y[r][o] = v or y[r][o] + v (accumulate) with
//   v = (float)acc * (sa[r] * sw[o]) (+ bias[o] if bias),  acc = sum_i qa[r][i] * w[o][i]
// in int32. qa rows are qa_stride bytes, a multiple of 64, zero from `in` up to the next
// multiple of 64. w is in the file's packed layout (models/int8_layout.h, docs/format.md):
// blocks of 16 output channels, each 16 * w_stride bytes, within a block 64-byte groups of
// 4 consecutive inputs x 16 channels (channel c's 4 bytes at 4c). w_stride (bytes per channel,
// a multiple of 64) is the row_stride; weights at inputs >= in and channels >= out up to the
// next multiple of 16 are zero and are read. y rows are y_stride floats. bias may be null.
// path must be supported (resolve_kernel_path); a path this build does not carry runs the
// scalar code. A caller that splits the outputs splits at multiples of 16 channels: channel
// o0 = 16b starts at w + o0 * w_stride.
void linear_i8(KernelPath path, const int8_t* qa, const float* sa, int rows, int qa_stride,
               const int8_t* w, const float* sw, int w_stride, int in, int out, const float* bias,
               float* y, int y_stride, bool accumulate);

// y[r][o] = v or y[r][o] + v (accumulate) for int4 weights with a scale per group of 32 inputs
// (models/int4_layout.h, docs/format.md): with G = ceil(in / 32) groups,
//   acc_s = sum over i in [32s, 32s + 32) of qa[r][i] * q(o, i)       exact, in int32
//   t     = 0.0f, then t = t + (float)acc_s * sw(o, s) for s = 0, 1, ..., G - 1 in that order,
//           each product rounded before the add (add_i4_group)
//   v     = t * sa[r] (+ bias[o] if bias)                             (store_i4_result)
// qa as for linear_i8 (rows qa_stride bytes, a multiple of 64, zero from `in` on). w holds
// nibbles in blocks of 16 channels, w_stride = 16 * G bytes per channel; sw the group scales in
// the same blocks (block b's 16 * G floats, group s's 16 channel scales at 16s). Weights at
// inputs >= in and channels >= out up to the next multiple of 16 are zero and are read, as are
// those channels' scales. A caller that splits the outputs splits at multiples of 16 channels:
// channel o0 = 16b starts at w + o0 * w_stride and sw + o0 * G. path as for linear_i8.
void linear_i4(KernelPath path, const int8_t* qa, const float* sa, int rows, int qa_stride,
               const uint8_t* w, const float* sw, int w_stride, int in, int out, const float* bias,
               float* y, int y_stride, bool accumulate);

// y[r][o] = s or y[r][o] + s (accumulate), s = dot(x[r], w[o]) (+ bias[o] if bias), with w
// row-major [out][in] (rows of `in` floats, no padding) and bias possibly null. The dot
// product's order, the same on every path:
//   p[j] = sum over i = j, j+8, j+16, ... < in of x[i]*w[i], each partial sum accumulated
//          in increasing i, products rounded before the add (no fused multiply-add);
//   dot  = ((p0 + p4) + (p2 + p6)) + ((p1 + p5) + (p3 + p7)).
// The first form runs the portable code; the second may use the path's SIMD (same bits).
void linear_f32(const float* x, int rows, int x_stride, const float* w, int in, int out,
                const float* bias, float* y, int y_stride, bool accumulate);
void linear_f32(KernelPath path, const float* x, int rows, int x_stride, const float* w, int in,
                int out, const float* bias, float* y, int y_stride, bool accumulate);

// The epilogue every int8 path uses, so the float expression is written once.
inline void store_i8_result(int32_t acc, float sa, float sw, const float* bias, int o, float* y,
                            bool accumulate) {
  float v = static_cast<float>(acc) * (sa * sw);
  if (bias) v = v + bias[o];
  *y = accumulate ? *y + v : v;
}

// One group's term of the int4 sum (linear_i4): every path adds the groups through it, in
// increasing group order, so the float result cannot depend on the path.
inline float add_i4_group(float t, int32_t acc, float sw) {
  return t + static_cast<float>(acc) * sw;
}

inline void store_i4_result(float t, float sa, const float* bias, int o, float* y,
                            bool accumulate) {
  float v = t * sa;
  if (bias) v = v + bias[o];
  *y = accumulate ? *y + v : v;
}

// The SIMD int4 paths add u = q + 8 (a nibble XOR 8, in [1, 15]: the unsigned operand their
// instructions need) times a, and take 8 * sum(a) of each group back out. This writes
// -8 * sum of qa[r][i] over group s of row r to neg[r * groups + s], for rows [0, rows).
inline void i4_offset_terms(const int8_t* qa, int rows, int qa_stride, int groups, int32_t* neg) {
  for (int r = 0; r < rows; ++r) {
    const int8_t* ar = qa + static_cast<long>(r) * qa_stride;
    for (int s = 0; s < groups; ++s) {
      int32_t sum = 0;
      for (int i = 0; i < 32; ++i) sum += ar[32 * s + i];
      neg[static_cast<long>(r) * groups + s] = -8 * sum;
    }
  }
}

// Offset terms a SIMD int4 path keeps on its stack at once (16 KiB): rows are taken in passes
// of kI4OffsetWords / groups; a layer with more groups than this (over 131072 inputs, in no
// config) runs the scalar code, which gives the same bits.
inline constexpr int kI4OffsetWords = 4096;

// The order of the float32 dot product's final reduction, shared by all paths.
inline float reduce_f32_partials(const float* p) {
  return ((p[0] + p[4]) + (p[2] + p[6])) + ((p[1] + p[5]) + (p[3] + p[7]));
}

inline void store_f32_result(float dot, const float* bias, int o, float* y, bool accumulate) {
  float v = bias ? dot + bias[o] : dot;
  *y = accumulate ? *y + v : v;
}

// Per-path entry points (defined in their own files; the SIMD ones exist only where the
// architecture has them). Same contract as linear_i8 / linear_f32.
void linear_i8_scalar(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                      const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                      int y_stride, bool accumulate);
void linear_i4_scalar(const int8_t* qa, const float* sa, int rows, int qa_stride, const uint8_t* w,
                      const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                      int y_stride, bool accumulate);
void linear_f32_scalar(const float* x, int rows, int x_stride, const float* w, int in, int out,
                       const float* bias, float* y, int y_stride, bool accumulate);
#if defined(__x86_64__)
void linear_i4_avx2(const int8_t* qa, const float* sa, int rows, int qa_stride, const uint8_t* w,
                    const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                    int y_stride, bool accumulate);
void linear_i4_avx512vnni(const int8_t* qa, const float* sa, int rows, int qa_stride,
                          const uint8_t* w, const float* sw, int w_stride, int in, int out,
                          const float* bias, float* y, int y_stride, bool accumulate);
void linear_i8_avx2(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                    const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                    int y_stride, bool accumulate);
void linear_i8_avx512vnni(const int8_t* qa, const float* sa, int rows, int qa_stride,
                          const int8_t* w, const float* sw, int w_stride, int in, int out,
                          const float* bias, float* y, int y_stride, bool accumulate);
void linear_i8_avxvnni(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                       const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                       int y_stride, bool accumulate);
void linear_f32_avx2(const float* x, int rows, int x_stride, const float* w, int in, int out,
                     const float* bias, float* y, int y_stride, bool accumulate);
void linear_f32_avx512(const float* x, int rows, int x_stride, const float* w, int in, int out,
                       const float* bias, float* y, int y_stride, bool accumulate);
#endif
#if defined(__aarch64__)
void linear_i8_neondot(const int8_t* qa, const float* sa, int rows, int qa_stride, const int8_t* w,
                       const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                       int y_stride, bool accumulate);
void linear_i4_neondot(const int8_t* qa, const float* sa, int rows, int qa_stride, const uint8_t* w,
                       const float* sw, int w_stride, int in, int out, const float* bias, float* y,
                       int y_stride, bool accumulate);
void linear_f32_neon(const float* x, int rows, int x_stride, const float* w, int in, int out,
                     const float* bias, float* y, int y_stride, bool accumulate);
#endif

// The instruction peak of a path's int8 multiply sequence (kernels/peak.cc): the byte products
// one iteration of i8_peak_loop performs (0 for paths without one: scalar, auto), and the
// loop itself, register-only, `iters` iterations.
int i8_peak_macs_per_iteration(KernelPath path);
void i8_peak_loop(KernelPath path, long iters);

}  // namespace smodp::runtime::kernels
