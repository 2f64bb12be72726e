#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "kernels/kernels.h"
#include "test_util.h"

namespace smodp::runtime::kernels {
namespace {

using testing::round_up;

TEST(QuantizeRows, ScaleIsMaxOver127AndTheMaximumMapsTo127) {
  std::mt19937 rng(1);
  const int rows = 7, cols = 100, x_stride = 104, q_stride = 128;
  std::vector<float> x = testing::random_floats(size_t(rows) * x_stride, -3.0f, 3.0f, &rng);
  x[2 * x_stride + 17] = -5.0f;  // row 2's maximum is negative
  std::vector<int8_t> q(size_t(rows) * q_stride, 0x55);
  std::vector<float> s(rows);
  quantize_rows_i8(x.data(), rows, cols, x_stride, q.data(), q_stride, s.data());
  for (int r = 0; r < rows; ++r) {
    float max_abs = 0;
    int arg = 0;
    for (int i = 0; i < cols; ++i)
      if (std::fabs(x[r * x_stride + i]) > max_abs)
        max_abs = std::fabs(x[r * x_stride + i]), arg = i;
    EXPECT_EQ(s[r], max_abs / 127.0f);
    EXPECT_EQ(std::abs(int(q[r * q_stride + arg])), 127);
    EXPECT_EQ(q[r * q_stride + arg] < 0, x[r * x_stride + arg] < 0);
  }
  EXPECT_EQ(q[2 * q_stride + 17], -127);
}

TEST(QuantizeRows, ValuesInRangeWithinHalfAStepAndPaddingZeroed) {
  std::mt19937 rng(2);
  for (int cols : {1, 63, 64, 65, 1000, 7680}) {
    const int rows = 5, q_stride = round_up(cols, 64) + 64;
    std::vector<float> x = testing::random_floats(size_t(rows) * cols, -10.0f, 10.0f, &rng);
    std::vector<int8_t> q(size_t(rows) * q_stride, 0x7f);
    std::vector<float> s(rows);
    quantize_rows_i8(x.data(), rows, cols, cols, q.data(), q_stride, s.data());
    for (int r = 0; r < rows; ++r) {
      for (int i = 0; i < cols; ++i) {
        int v = q[r * q_stride + i];
        ASSERT_GE(v, -127);
        ASSERT_LE(v, 127);
        // Reconstruction error of round-to-nearest: at most half a step (plus float slack).
        EXPECT_LE(std::fabs(v * s[r] - x[r * cols + i]), 0.5f * s[r] * 1.0001f)
            << "cols " << cols << " r " << r << " i " << i;
      }
      for (int i = cols; i < q_stride; ++i) ASSERT_EQ(q[r * q_stride + i], 0) << "padding " << i;
    }
  }
}

TEST(QuantizeRows, ZeroRowGivesZeroScaleAndZeroCodes) {
  const int cols = 70, q_stride = 128;
  std::vector<float> x(2 * cols, 0.0f);
  x[cols + 3] = 1.0f;
  x[5] = -0.0f;
  std::vector<int8_t> q(2 * q_stride, 0x33);
  float s[2] = {-1, -1};
  quantize_rows_i8(x.data(), 2, cols, cols, q.data(), q_stride, s);
  EXPECT_EQ(s[0], 0.0f);
  for (int i = 0; i < q_stride; ++i) ASSERT_EQ(q[i], 0);
  EXPECT_EQ(s[1], 1.0f / 127.0f);
  EXPECT_EQ(q[q_stride + 3], 127);
}

TEST(QuantizeRows, RoundsHalfToEven) {
  // max 127 gives a multiplier of exactly 1, so these land on exact halves.
  const float x[8] = {127.0f, 0.5f, 1.5f, 2.5f, -0.5f, -1.5f, -2.5f, 126.5f};
  int8_t q[64];
  float s;
  quantize_rows_i8(x, 1, 8, 8, q, 64, &s);
  const int8_t want[8] = {127, 0, 2, 2, 0, -2, -2, 126};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(q[i], want[i]) << i;
  EXPECT_EQ(s, 1.0f);
}

TEST(QuantizeRows, NonFiniteInputStaysInRange) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  const float x[2][4] = {{1.0f, nan, -2.0f, 0.5f}, {inf, 1.0f, -inf, 0.0f}};
  int8_t q[2 * 64];
  float s[2];
  quantize_rows_i8(&x[0][0], 2, 4, 4, q, 64, s);
  for (int i = 0; i < 2 * 64; ++i) {
    EXPECT_GE(q[i], -127);
    EXPECT_LE(q[i], 127);
  }
  EXPECT_EQ(q[2], -127);  // the finite values of a row with a NaN are still quantised
}

}  // namespace
}  // namespace smodp::runtime::kernels

namespace smodp::runtime::kernels {
namespace {

// The vector clone the CPU picks against the plain loop, bit for bit, including NaN, the
// infinities, signed zeros and subnormals, at every length around the 16-float vectors.
TEST(QuantizeRows, VectorCloneEqualsTheScalarLoopBitForBit) {
  std::mt19937 rng(7);
  const float specials[] = {std::numeric_limits<float>::quiet_NaN(),
                            std::numeric_limits<float>::infinity(),
                            -std::numeric_limits<float>::infinity(),
                            -0.0f,
                            0.0f,
                            1e-40f,
                            -1e-40f,
                            3.0e38f};
  for (int cols : {1, 5, 15, 16, 17, 31, 32, 33, 64, 100, 256, 512, 1031}) {
    for (int variant = 0; variant < 3; ++variant) {
      const int rows = 6, q_stride = round_up(cols, 64) + 64, x_stride = cols + 3;
      std::vector<float> x = testing::random_floats(size_t(rows) * x_stride, -4.0f, 4.0f, &rng);
      if (variant == 1)
        for (size_t i = 0; i < x.size(); i += 7) x[i] = specials[(i / 7) % 8];
      if (variant == 2)
        for (int i = 0; i < x_stride; ++i) x[i] = 0.0f;  // an all-zero row
      std::vector<int8_t> qa(size_t(rows) * q_stride, 0x11), qb(qa);
      std::vector<float> sa(rows), sb(rows);
      quantize_rows_i8(x.data(), rows, cols, x_stride, qa.data(), q_stride, sa.data());
      quantize_rows_i8_scalar(x.data(), rows, cols, x_stride, qb.data(), q_stride, sb.data());
      ASSERT_EQ(0, std::memcmp(qa.data(), qb.data(), qa.size())) << cols << " " << variant;
      ASSERT_EQ(0, std::memcmp(sa.data(), sb.data(), sa.size() * 4)) << cols << " " << variant;
    }
  }
}

}  // namespace
}  // namespace smodp::runtime::kernels
