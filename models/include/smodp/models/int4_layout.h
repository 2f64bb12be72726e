// The byte layout of an int4 linear weight [out, in] in a .smodp file (the schema's Tensor, I4,
// format_version 3; docs/format.md). It is the int8 layout (int8_layout.h) with two of its
// 64-byte groups folded into one 64-byte vector: the low nibbles of the 64 bytes at 64v are
// int8 group 2v (inputs 8v .. 8v + 3 of 16 channels, channel c's four at bytes 4c .. 4c + 3),
// the high nibbles group 2v + 1 (inputs 8v + 4 .. 8v + 7). So one load and a mask, or a
// shift and a mask, give a kernel the 64 bytes it would have read from an int8 weight.
//
//   group      = 32 consecutive inputs of one channel, with their own scale (kI4Group)
//   groups     = ceil(in / 32) per channel; inputs are zero padded to 32 * groups
//   row_stride = 16 * groups                       bytes per channel (two weights a byte)
//   block b    = channels 16b .. 16b + 15, 16 * row_stride contiguous bytes
//   in block b, vector v (inputs 8v .. 8v + 7): 64 bytes at 64v; byte 4c + k holds input
//              8v + k (low nibble) and 8v + 4 + k (high nibble) of channel 16b + c
//   bytes      = round_up(out, 16) * row_stride    padding channels and inputs are zero
//
// A nibble is a 4-bit two's complement value in [-7, 7]; -8 (0x8) never occurs, so the range is
// symmetric and padding (q = 0) is a zero byte. Scales are per (channel, group), stored in the
// same blocks: block b's 16 * groups floats, group s's 16 channel scales at 16s. Scales of
// padding channels are zero. A range of whole blocks starting at channel o0 = 16b therefore
// starts at byte o0 * row_stride of the data and at float o0 * groups of the scales.
#pragma once

#include <cstdint>

#include "smodp/models/int8_layout.h"

namespace smodp::models {

inline constexpr int kI4Group = 32;  // inputs per scale group
inline constexpr int kI4Max = 7;     // |q| <= 7

inline int64_t i4_groups(int64_t in) {
  return (in + kI4Group - 1) / kI4Group;
}

inline uint32_t i4_row_stride(int64_t in) {
  return static_cast<uint32_t>(i4_groups(in) * (kI4Group / 2));
}

inline uint64_t i4_data_bytes(int64_t out, uint32_t row_stride) {
  return static_cast<uint64_t>(i8_padded_channels(out)) * row_stride;
}

// Floats of the scales vector: every stored channel (padding included) times the groups.
inline uint64_t i4_scale_count(int64_t out, int64_t in) {
  return static_cast<uint64_t>(i8_padded_channels(out)) * static_cast<uint64_t>(i4_groups(in));
}

// Byte holding weight (o, i), for o < i8_padded_channels(out), i < 2 * row_stride; the weight is
// its high nibble if i4_high_nibble(i).
inline uint64_t i4_offset(int64_t o, int64_t i, uint32_t row_stride) {
  return static_cast<uint64_t>(o / kI8ChannelBlock) * kI8ChannelBlock * row_stride +
         static_cast<uint64_t>(i / 8) * 64 + static_cast<uint64_t>(o % kI8ChannelBlock) * 4 +
         static_cast<uint64_t>(i % 4);
}

inline bool i4_high_nibble(int64_t i) {
  return (i / 4) % 2 != 0;
}

// Index of the scale of channel o, group s (s < groups) in the scales vector.
inline uint64_t i4_scale_index(int64_t o, int64_t s, int64_t groups) {
  return static_cast<uint64_t>(o / kI8ChannelBlock) * kI8ChannelBlock *
             static_cast<uint64_t>(groups) +
         static_cast<uint64_t>(s) * kI8ChannelBlock + static_cast<uint64_t>(o % kI8ChannelBlock);
}

// The value of weight (o, i) of the data.
inline int i4_value(const uint8_t* data, int64_t o, int64_t i, uint32_t row_stride) {
  const uint8_t b = data[i4_offset(o, i, row_stride)];
  const int nib = i4_high_nibble(i) ? b >> 4 : b & 0x0f;
  return (nib ^ 8) - 8;  // sign-extends the 4-bit two's complement value
}

// Sets weight (o, i) to q (in [-7, 7]), leaving the byte's other nibble as it is.
inline void i4_store(uint8_t* data, int64_t o, int64_t i, uint32_t row_stride, int q) {
  uint8_t& b = data[i4_offset(o, i, row_stride)];
  const uint8_t nib = static_cast<uint8_t>(q) & 0x0f;
  b = i4_high_nibble(i) ? static_cast<uint8_t>((b & 0x0f) | (nib << 4))
                        : static_cast<uint8_t>((b & 0xf0) | nib);
}

}  // namespace smodp::models
