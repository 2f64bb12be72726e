// Helpers shared by the kernel tests: padded int8 matrices, random fills, bitwise compares.
#pragma once

#include <cstdint>
#include <cstring>
#include <random>
#include <vector>

#include "smodp/runtime/kernels.h"

namespace smodp::runtime::kernels::testing {

inline int round_up(int v, int m) {
  return (v + m - 1) / m * m;
}

// Every SIMD path; a test instantiated over these skips the ones this CPU cannot run.
inline const KernelPath kSimdPaths[] = {KernelPath::kAvx2, KernelPath::kAvxVnni,
                                        KernelPath::kAvx512Vnni, KernelPath::kNeonDot};

struct I8Matrix {
  int rows = 0, cols = 0, stride = 0;
  std::vector<int8_t> data;  // rows * stride, zero padded
  std::vector<float> scales;
  I8Matrix(int r, int c, int extra_stride = 0)
      : rows(r),
        cols(c),
        stride(round_up(c, 64) + extra_stride),
        data(size_t(r) * stride, 0),
        scales(r, 0.0f) {}
  int8_t* row(int r) { return data.data() + size_t(r) * stride; }
};

// The weight layout linear_i8 reads (docs/format.md): blocks of 16 output channels, each
// 16 * stride bytes; in a block, group g of inputs 4g..4g+3 is 64 bytes, channel c's 4 bytes
// at 4c. Channels past m.rows up to the next multiple of 16 are zero, as are inputs past cols.
inline std::vector<int8_t> pack_i8(const I8Matrix& m) {
  const int channels = round_up(m.rows, 16);
  std::vector<int8_t> p(size_t(channels) * m.stride, 0);
  for (int o = 0; o < m.rows; ++o)
    for (int i = 0; i < m.cols; ++i)
      p[size_t(o / 16) * 16 * m.stride + size_t(i / 4) * 64 + (o % 16) * 4 + i % 4] =
          m.data[size_t(o) * m.stride + i];
  return p;
}

// Values uniform in [-127, 127]; row kinds: 0 random, 1 all +127, 2 all -127, 3 zero,
// 4 alternating +-127.
inline void fill_row(I8Matrix* m, int r, int kind, std::mt19937* rng) {
  std::uniform_int_distribution<int> d(-127, 127);
  for (int i = 0; i < m->cols; ++i) {
    int v = 0;
    switch (kind) {
      case 0:
        v = d(*rng);
        break;
      case 1:
        v = 127;
        break;
      case 2:
        v = -127;
        break;
      case 3:
        v = 0;
        break;
      default:
        v = (i & 1) ? 127 : -127;
    }
    m->row(r)[i] = static_cast<int8_t>(v);
  }
}

// An int4 weight [rows, cols] with a scale per channel and group of 32 inputs, row-major here;
// pack_i4 / pack_i4_scales put it in the layout linear_i4 reads (docs/format.md).
struct I4Matrix {
  int rows = 0, cols = 0, groups = 0;
  std::vector<int8_t> q;      // rows * cols, in [-7, 7]
  std::vector<float> scales;  // rows * groups
  I4Matrix(int r, int c)
      : rows(r), cols(c), groups((c + 31) / 32), q(size_t(r) * c, 0), scales(size_t(r) * groups) {}
  int8_t& at(int o, int i) { return q[size_t(o) * cols + i]; }
  int8_t at(int o, int i) const { return q[size_t(o) * cols + i]; }
  int stride() const { return 16 * groups; }  // bytes per channel
};

// Blocks of 16 channels, 16 * stride bytes each; in a block the 64 bytes at 64v hold inputs
// 8v..8v+7, byte 4c + k input 8v + k of channel c (low nibble) and 8v + 4 + k (high nibble).
inline std::vector<uint8_t> pack_i4(const I4Matrix& m) {
  const int channels = round_up(m.rows, 16);
  std::vector<uint8_t> p(size_t(channels) * m.stride(), 0);
  for (int o = 0; o < m.rows; ++o)
    for (int i = 0; i < m.cols; ++i) {
      const size_t at =
          size_t(o / 16) * 16 * m.stride() + size_t(i / 8) * 64 + (o % 16) * 4 + i % 4;
      const uint8_t nib = uint8_t(m.at(o, i)) & 0x0f;
      p[at] |= (i / 4) % 2 ? uint8_t(nib << 4) : nib;
    }
  return p;
}

// The same blocks: block b's 16 * groups floats, group s's 16 channels at 16s, padding zero.
inline std::vector<float> pack_i4_scales(const I4Matrix& m) {
  std::vector<float> p(size_t(round_up(m.rows, 16)) * m.groups, 0.0f);
  for (int o = 0; o < m.rows; ++o)
    for (int s = 0; s < m.groups; ++s)
      p[size_t(o / 16) * 16 * m.groups + size_t(s) * 16 + o % 16] =
          m.scales[size_t(o) * m.groups + s];
  return p;
}

inline std::vector<float> random_floats(size_t n, float lo, float hi, std::mt19937* rng) {
  std::uniform_real_distribution<float> d(lo, hi);
  std::vector<float> v(n);
  for (float& x : v) x = d(*rng);
  return v;
}

inline bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

// Index of the first differing float, or -1.
inline long first_difference(const std::vector<float>& a, const std::vector<float>& b) {
  for (size_t i = 0; i < a.size() && i < b.size(); ++i)
    if (std::memcmp(&a[i], &b[i], sizeof(float)) != 0) return long(i);
  return a.size() == b.size() ? -1 : long(std::min(a.size(), b.size()));
}

}  // namespace smodp::runtime::kernels::testing
