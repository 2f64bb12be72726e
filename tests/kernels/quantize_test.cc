#include <gtest/gtest.h>

#include <cmath>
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
