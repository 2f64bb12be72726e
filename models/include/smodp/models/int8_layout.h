// The byte layout of an int8 linear weight [out, in] in a .smodp file (the schema's Tensor, I8;
// docs/format.md). Output channels are interleaved in blocks of 16 so that one 64-byte vector
// holds 4 consecutive inputs of 16 channels: the int8 kernels then accumulate 16 outputs per
// register with no horizontal reduction, and read the weights as one sequential stream.
//
//   row_stride = round_up(in, 64)                   bytes per channel (inputs, zero padded)
//   block b    = channels 16b .. 16b + 15, 16 * row_stride contiguous bytes
//   in block b, group g (inputs 4g .. 4g + 3): 64 bytes at 64g, channel c's 4 bytes at 4c
//   bytes      = round_up(out, 16) * row_stride     padding channels and inputs are zero
//
// Channel o's weights therefore start at o / 16 * 16 * row_stride: for o a multiple of 16 that
// is o * row_stride, so a range of whole blocks is addressed as in a row-major matrix.
#pragma once

#include <cstdint>

namespace smodp::models {

inline constexpr int kI8ChannelBlock = 16;  // output channels per block
inline constexpr int kI8InputGroup = 4;     // consecutive inputs per channel per group
inline constexpr int kI8InputAlign = 64;    // row_stride is a multiple of this

inline uint32_t i8_row_stride(int64_t in) {
  return static_cast<uint32_t>((in + kI8InputAlign - 1) / kI8InputAlign * kI8InputAlign);
}

// Channels stored: out rounded up to whole blocks.
inline int64_t i8_padded_channels(int64_t out) {
  return (out + kI8ChannelBlock - 1) / kI8ChannelBlock * kI8ChannelBlock;
}

inline uint64_t i8_data_bytes(int64_t out, uint32_t row_stride) {
  return static_cast<uint64_t>(i8_padded_channels(out)) * row_stride;
}

// Offset of weight (o, i) in the data, for o < i8_padded_channels(out), i < row_stride.
inline uint64_t i8_offset(int64_t o, int64_t i, uint32_t row_stride) {
  return static_cast<uint64_t>(o / kI8ChannelBlock) * kI8ChannelBlock * row_stride +
         static_cast<uint64_t>(i / kI8InputGroup) * (kI8ChannelBlock * kI8InputGroup) +
         static_cast<uint64_t>(o % kI8ChannelBlock) * kI8InputGroup +
         static_cast<uint64_t>(i % kI8InputGroup);
}

// Scatters a row-major [out, in] int8 matrix into the layout. `dst` holds
// i8_data_bytes(out, row_stride) bytes and is written entirely (padding zero).
inline void pack_i8(const int8_t* src, int64_t out, int64_t in, int64_t src_stride,
                    uint32_t row_stride, int8_t* dst) {
  const uint64_t n = i8_data_bytes(out, row_stride);
  for (uint64_t p = 0; p < n; ++p) dst[p] = 0;
  for (int64_t o = 0; o < out; ++o)
    for (int64_t i = 0; i < in; ++i) dst[i8_offset(o, i, row_stride)] = src[o * src_stride + i];
}

}  // namespace smodp::models
