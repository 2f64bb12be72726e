#include "smodp/sdk/trajectory.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace smodp::sdk {
namespace {

TEST(Trajectory, OnePointPerActionWithCentralDifferenceVelocitiesAndRestAtTheEnd) {
  const float a[4] = {0.0f, 1.0f, 4.0f, 9.0f};  // one dimension
  double p[4], v[4], t[4];
  ASSERT_EQ(fill_trajectory(a, 4, 1, 0.5, 1, p, v, t), 4);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(p[i], a[i]);
    EXPECT_DOUBLE_EQ(t[i], (i + 1) * 0.5);
  }
  EXPECT_DOUBLE_EQ(v[0], 2.0);  // (1 - 0) / 0.5
  EXPECT_DOUBLE_EQ(v[1], 4.0);  // (4 - 0) / 1
  EXPECT_DOUBLE_EQ(v[2], 8.0);  // (9 - 1) / 1
  EXPECT_DOUBLE_EQ(v[3], 0.0);  // no motion past the chunk
}

TEST(Trajectory, UpsamplingPassesThroughEveryKnotAndIsSmooth) {
  const int H = 5, A = 2, U = 4;
  std::vector<float> a(H * A);
  for (int i = 0; i < H; ++i) {
    a[i * A] = static_cast<float>(i);  // a ramp: velocity 1 / dt
    a[i * A + 1] = static_cast<float>(std::sin(i));
  }
  const int n = trajectory_point_count(H, U);
  ASSERT_EQ(n, 17);
  std::vector<double> p(n * A), v(n * A), t(n);
  ASSERT_EQ(fill_trajectory(a.data(), H, A, 0.1, U, p.data(), v.data(), t.data()), n);
  for (int i = 0; i < H; ++i) {  // knots land on the actions at their times
    EXPECT_EQ(p[i * U * A], a[i * A]);
    EXPECT_EQ(p[i * U * A + 1], a[i * A + 1]);
    EXPECT_NEAR(t[i * U], (i + 1) * 0.1, 1e-12);
  }
  for (int k = 1; k < n; ++k) EXPECT_NEAR(t[k] - t[k - 1], 0.1 / U, 1e-12);
  // Inside the ramp the interpolation is exact: positions on the line, velocity 10.
  for (int k = 0; k < 3 * U; ++k) {
    EXPECT_NEAR(p[k * A], k / static_cast<double>(U), 1e-12) << k;
    if (k > 0 && k < 3 * U) EXPECT_NEAR(v[k * A], 10.0, 1e-9) << k;
  }
  // Velocities between points agree with the positions' slope (cubic, not piecewise linear).
  for (int k = 1; k < n; ++k) {
    const double slope = (p[k * A + 1] - p[(k - 1) * A + 1]) / (t[k] - t[k - 1]);
    EXPECT_NEAR(slope, 0.5 * (v[k * A + 1] + v[(k - 1) * A + 1]), 0.6) << k;
  }
}

TEST(Trajectory, DegenerateInputsGiveNoPoints) {
  EXPECT_EQ(trajectory_point_count(0, 1), 0);
  EXPECT_EQ(trajectory_point_count(4, 0), 0);
  EXPECT_EQ(trajectory_point_count(1, 8), 1);
  const float a[2] = {3, 4};
  double p[2], v[2], t[1];
  ASSERT_EQ(fill_trajectory(a, 1, 2, 0.05, 8, p, v, t), 1);
  EXPECT_EQ(v[0], 0.0);
  EXPECT_EQ(p[1], 4.0);
}

}  // namespace
}  // namespace smodp::sdk
