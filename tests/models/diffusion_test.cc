#include "smodp/models/diffusion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "smodp/models/normalize.h"

namespace smodp::models {
namespace {

TEST(Schedule, SquaredCosineMatchesClosedForm) {
  ModelConfig c;
  std::vector<double> ab(c.train_steps);
  alphas_cumprod(c, ab.data());
  // Without the 0.999 cap the product telescopes to abar((t+1)/S) / abar(0).
  auto abar = [](double t) {
    const double x = std::cos((t + 0.008) / 1.008 * M_PI / 2.0);
    return x * x;
  };
  for (int t = 0; t < c.train_steps - 1; ++t)
    EXPECT_NEAR(ab[t], abar((t + 1.0) / c.train_steps) / abar(0.0), 1e-12) << t;
  for (int t = 1; t < c.train_steps; ++t) EXPECT_LT(ab[t], ab[t - 1]);
  EXPECT_GT(ab.back(), 0.0);
}

TEST(Schedule, DdimTimestepsEvenlySpacedHighestFirst) {
  ModelConfig c;
  int ts[10];
  ddim_timesteps(c, ts);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(ts[i], 90 - 10 * i);
}

TEST(Ddim, RecoversCleanSampleWithTrueNoise) {
  // With the exact noise as eps the x0 estimate is exact, so the last step returns x0.
  const float x0[3] = {0.5f, -0.25f, 0.9f}, eps[3] = {1.0f, -2.0f, 0.3f};
  const double ab = 0.4;
  float x[3];
  for (int i = 0; i < 3; ++i)
    x[i] = static_cast<float>(std::sqrt(ab) * x0[i] + std::sqrt(1 - ab) * eps[i]);
  ddim_step(Prediction::kEpsilon, ab, 1.0, eps, x, 3);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(x[i], x0[i], 1e-6);
}

TEST(Ddim, VPredictionRecoversTheCleanSampleAndTheNoise) {
  // The true v gives the exact x0 and eps, so a step to ab_prev lands on that level's x.
  const float x0[3] = {0.5f, -0.25f, 0.9f}, eps[3] = {1.0f, -2.0f, 0.3f};
  const double ab = 0.4, ab_prev = 0.7;
  float x[3], v[3];
  for (int i = 0; i < 3; ++i)
    x[i] = static_cast<float>(std::sqrt(ab) * x0[i] + std::sqrt(1 - ab) * eps[i]);
  prediction_target(Prediction::kV, ab, x0, eps, v, 3);
  for (int i = 0; i < 3; ++i)
    EXPECT_FLOAT_EQ(v[i], static_cast<float>(std::sqrt(ab) * eps[i] - std::sqrt(1 - ab) * x0[i]));
  ddim_step(Prediction::kV, ab, ab_prev, v, x, 3);
  for (int i = 0; i < 3; ++i)
    EXPECT_NEAR(x[i], std::sqrt(ab_prev) * x0[i] + std::sqrt(1 - ab_prev) * eps[i], 1e-6);
  float e[3];
  prediction_target(Prediction::kEpsilon, ab, x0, eps, e, 3);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(e[i], eps[i]);
}

TEST(Ddim, ClipsTheCleanEstimate) {
  const float eps[1] = {0.0f};
  float x[1] = {5.0f};
  ddim_step(Prediction::kEpsilon, 0.5, 1.0, eps, x, 1);
  EXPECT_FLOAT_EQ(x[0], 1.0f);
}

TEST(Noise, SeedReproducesAndSeedsDiffer) {
  std::vector<float> a(70), b(70), c(70);
  initial_noise(42, a.data(), 70);
  initial_noise(42, b.data(), 70);
  initial_noise(43, c.data(), 70);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(Noise, IsStandardNormal) {
  const int n = 200000;
  std::vector<float> z(n);
  initial_noise(7, z.data(), n);
  double m = 0, v = 0;
  for (float x : z) m += x;
  m /= n;
  for (float x : z) v += (x - m) * (x - m);
  v /= n;
  EXPECT_NEAR(m, 0.0, 0.01);
  EXPECT_NEAR(v, 1.0, 0.01);
}

TEST(Noise, OddLengthFillsEveryValue) {
  std::vector<float> z(7, NAN);
  initial_noise(1, z.data(), 7);
  for (float x : z) EXPECT_TRUE(std::isfinite(x));
}

TEST(Sinusoid, Values) {
  std::vector<float> e(8);
  step_sinusoid(3, 8, e.data());
  EXPECT_FLOAT_EQ(e[0], static_cast<float>(std::sin(3.0)));
  EXPECT_FLOAT_EQ(e[4], static_cast<float>(std::cos(3.0)));
  EXPECT_FLOAT_EQ(e[1], static_cast<float>(std::sin(3.0 * std::exp(-std::log(10000.0) / 4))));
}

TEST(Normalize, ActionRoundTripAndConstantDimension) {
  EXPECT_FLOAT_EQ(normalize_action(2.0f, 0.0f, 4.0f), 0.0f);
  EXPECT_FLOAT_EQ(normalize_action(4.0f, 0.0f, 4.0f), 1.0f);
  EXPECT_NEAR(denormalize_action(normalize_action(1.3f, -2.0f, 3.0f), -2.0f, 3.0f), 1.3f, 1e-6);
  // A constant dimension is centred, not scaled, and the policy outputs the constant whatever
  // the model predicts there.
  EXPECT_FLOAT_EQ(normalize_action(0.7f, 0.5f, 0.5f), 0.2f);
  EXPECT_FLOAT_EQ(denormalize_action(0.2f, 0.5f, 0.5f), 0.5f);
  EXPECT_FLOAT_EQ(denormalize_action(-0.9f, 0.5f, 0.5f), 0.5f);
  EXPECT_FLOAT_EQ(normalize_proprio(3.0f, 1.0f, 0.0f), 2.0f);
}

}  // namespace
}  // namespace smodp::models
