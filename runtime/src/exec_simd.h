// The vision encoder's 3x3 convolutions and GroupNorm, with a fixed summation order that the
// scalar reference and every SIMD clone reproduce bit for bit.
//
// A convolution first copies its input, zero-padded, into a "prepared" layout in which every
// output pixel reads its 9 taps at fixed flat offsets from its own flat index (stride 1: the
// padded plane, output rows as wide as padded rows; stride 2: six phase planes, one per kernel
// row and column parity). The kernel then runs along flat output indices with no boundary
// tests, and the few columns past the output's width are dropped when the result is copied out.
//
// Order, per output pixel: acc = bias; for ci ascending, for ky, kx: acc = acc + w * x, with x
// the zero-padded input (padding taps included) and the product rounded before the add. SIMD
// lanes are output pixels, so vectorising changes nothing in any pixel's sequence.
#pragma once

#include <algorithm>
#include <cstdint>

#include "smodp/models/config.h"
#include "smodp/runtime/kernels.h"

namespace smodp::runtime::exec {

class ThreadPool;

// Flat output runs are padded to this many floats (two vectors of the widest clone).
inline constexpr int kConvFlatAlign = 32;

struct ConvGeometry {
  int out_side = 0;    // side / stride
  int row = 0;         // floats per flat output row (out_side plus dropped columns)
  long flat = 0;       // flat outputs per channel, padded to kConvFlatAlign
  long ci_stride = 0;  // floats per prepared input channel (zero slack after the data)
  long prepared = 0;   // floats of real prepared data per channel
  long phase = 0;      // floats per phase plane (stride 2)
  int taps[9] = {};    // flat offset of tap ky * 3 + kx
};

inline long conv_round_up(long n, long m) {
  return (n + m - 1) / m * m;
}

inline ConvGeometry conv_geometry(int side, int stride) {
  ConvGeometry g;
  g.out_side = side / stride;
  if (stride == 1) {
    g.row = side + 2;
    g.prepared = static_cast<long>(g.row) * g.row;
    for (int ky = 0; ky < 3; ++ky)
      for (int kx = 0; kx < 3; ++kx) g.taps[ky * 3 + kx] = ky * g.row + kx;
  } else {
    // Phase plane (ky, p) holds padded rows 2 oy + ky and padded columns 2 j + p.
    g.row = g.out_side + 1;
    g.phase = static_cast<long>(g.out_side) * g.row;
    g.prepared = 6 * g.phase;
    for (int ky = 0; ky < 3; ++ky)
      for (int kx = 0; kx < 3; ++kx)
        g.taps[ky * 3 + kx] = static_cast<int>((ky * 2 + (kx & 1)) * g.phase + (kx == 2 ? 1 : 0));
  }
  g.flat = conv_round_up(static_cast<long>(g.out_side) * g.row, kConvFlatAlign);
  int max_tap = 0;
  for (int t : g.taps) max_tap = std::max(max_tap, t);
  g.ci_stride = conv_round_up(std::max(g.prepared, g.flat + max_tap), kConvFlatAlign);
  return g;
}

// Floats of prepared input (`pad`) and of flat output (`flat`) that the largest convolution of
// config c's vision encoder needs; the memory plan reserves them.
inline void conv_scratch_floats(const models::ModelConfig& c, uint64_t* pad, uint64_t* flat) {
  *pad = 0;
  *flat = 0;
  auto need = [&](int cin, int side, int cout, int stride) {
    const ConvGeometry g = conv_geometry(side, stride);
    *pad = std::max<uint64_t>(*pad, static_cast<uint64_t>(cin) * g.ci_stride);
    *flat = std::max<uint64_t>(*flat, static_cast<uint64_t>(cout) * g.flat);
  };
  int side = c.image_size;
  need(3, side, c.cnn_channels[0], 2);
  side /= 2;
  for (int s = 0; s < c.cnn_stages; ++s) {
    const int ch = c.cnn_channels[s];
    need(ch, side, ch, 1);
    if (s + 1 < c.cnn_stages) {
      need(ch, side, c.cnn_channels[s + 1], 2);
      side /= 2;
    }
  }
}

// out [cout][side/stride]^2 = Conv3x3_stride(in [cin][side]^2) + bias, zero padding 1, in the
// order above. w is [cout][cin][3][3]. pad and flat are scratch of conv_scratch_floats' sizes
// (64-byte aligned); out must not alias in. Every path gives the same bits. With a pool the
// output channels are split between its threads (the same bits again).
void conv3x3(KernelPath path, const float* in, int cin, int side, const float* w, const float* bias,
             int cout, int stride, float* pad, float* flat, float* out, ThreadPool* pool = nullptr);

// In place: x = GN(x) over `groups` groups of (channels / groups) planes of `plane` floats,
// per-channel affine, then ReLU if relu. Group statistics in double, in a fixed order: 8
// partial sums (element i of the group into sum i mod 8), combined as
// ((s0 + s4) + (s2 + s6)) + ((s1 + s5) + (s3 + s7)); the variance likewise over (x - mean)^2.
void group_norm(KernelPath path, float* x, int channels, long plane, int groups, const float* gamma,
                const float* beta, bool relu);

// y = max(y + t, 0) elementwise over n floats (the residual join of a stage).
void add_relu(KernelPath path, float* y, const float* t, long n);

// y[r] = (x[r] - mean) * inv * gamma + beta per row of dim floats, inv = 1 / sqrt(var + 1e-5);
// mean and variance in double in group_norm's order. The same bits on every CPU; y may be x.
void layer_norm(const float* x, int rows, int dim, const float* gamma, const float* beta, float* y);

// In place: x = 0.5 x (1 + erf(x / sqrt 2)), evaluated in float lanes as
// 1 + erf(z) = 2 - erfc(|z|) (z >= 0) or erfc(|z|) (z < 0), erfc(a) = t exp(-a^2 + P(t)),
// t = 1 / (1 + a / 2), P a degree-10 least-squares fit (erfc is 0 beyond a = 9), exp by range
// reduction and a degree-7 Taylor polynomial. Within 1e-6 relative of the exact value plus
// 1e-9 absolute (below x = -3.5 the rounding of a^2 dominates). The same operations on every
// CPU.
void gelu(float* x, long n);

// One query row against key/value rows [0, ncols), `dim` floats apart, per head of
// dh = dim / heads columns: out_j = softmax(q_j K_j^T / sqrt(dh)) V_j. Each dot product keeps
// 8 partial sums (element d into sum d mod 8, increasing d), combined as
// ((p0 + p4) + (p2 + p6)) + ((p1 + p5) + (p3 + p7)), then scaled; each output column sums
// p_t v_t in increasing t from 0. Products are rounded before the add. `scores` holds ncols
// floats. The same operations on every CPU.
void attend(const float* q, const float* K, const float* V, int ncols, int dim, int heads,
            float* scores, float* out);

}  // namespace smodp::runtime::exec
