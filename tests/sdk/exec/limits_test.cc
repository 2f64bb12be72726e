#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "smodp/sdk/action_limits.h"

namespace smodp::sdk {
namespace {

LimitsOptions options() {
  LimitsOptions o;
  o.action_dim = 3;
  o.min = {-1, -1, -1};
  o.max = {1, 1, 1};
  o.max_step = {0.5f, 0, 0};  // only dimension 0 is rate-limited
  o.hold.keep_last = {2};
  return o;
}

TEST(Limits, PassesActionsInsideTheLimitsUnchanged) {
  ActionLimits l(options());
  const float in[3] = {0.25f, -0.5f, 1.0f};
  float out[3];
  EXPECT_EQ(l.apply(in, out), LimitResult::kPassed);
  EXPECT_EQ(out[0], 0.25f);
  EXPECT_EQ(out[1], -0.5f);
  EXPECT_EQ(l.stats().clipped, 0u);
}

TEST(Limits, ClipsToTheBoundsAndCountsEachClippedAction) {
  ActionLimits l(options());
  const float in[3] = {0.0f, 3.0f, -7.0f};
  float out[3];
  EXPECT_EQ(l.apply(in, out), LimitResult::kClipped);
  EXPECT_EQ(out[1], 1.0f);
  EXPECT_EQ(out[2], -1.0f);
  EXPECT_EQ(l.stats().clipped, 1u) << "one action, however many dimensions";
  EXPECT_EQ(l.stats().clipped_bounds, 1u);
  EXPECT_EQ(l.stats().clipped_rate, 0u);
}

TEST(Limits, LimitsTheChangePerStep) {
  ActionLimits l(options());
  float a[3] = {-1.0f, 0, 0};
  l.apply(a, a);
  a[0] = 1.0f;
  EXPECT_EQ(l.apply(a, a), LimitResult::kClipped);  // in place
  EXPECT_FLOAT_EQ(a[0], -0.5f);
  a[0] = 1.0f;
  l.apply(a, a);
  EXPECT_FLOAT_EQ(a[0], 0.0f);
  EXPECT_EQ(l.stats().clipped_rate, 2u);
  l.reset();  // a new episode: no previous action to limit against
  a[0] = 1.0f;
  EXPECT_EQ(l.apply(a, a), LimitResult::kPassed);
  const float current[3] = {-1, 0, 0};
  l.reset(current);  // against the robot's present command
  a[0] = 1.0f;
  l.apply(a, a);
  EXPECT_FLOAT_EQ(a[0], -0.5f);
}

TEST(Limits, NeverPassesNanOrInfButHolds) {
  ActionLimits l(options());
  float a[3] = {0.5f, 0.5f, 1.0f};  // gripper closed
  l.apply(a, a);
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                    -std::numeric_limits<float>::infinity()}) {
    const float in[3] = {0.1f, bad, 0.0f};
    float out[3];
    EXPECT_EQ(l.apply(in, out), LimitResult::kHold);
    EXPECT_EQ(out[0], 0.0f);
    EXPECT_EQ(out[1], 0.0f);
    EXPECT_EQ(out[2], 1.0f) << "the gripper keeps its command";
  }
  EXPECT_EQ(l.stats().nonfinite, 3u);
  EXPECT_EQ(l.stats().holds, 3u);
  EXPECT_EQ(l.stats().actions, 4u);
}

TEST(Limits, BadOptionsNameTheField) {
  LimitsOptions o = options();
  o.min = {0, 0};
  EXPECT_NE(validate(o).find("min has 2 values"), std::string::npos);
  o = options();
  o.max[1] = -2;
  EXPECT_EQ(validate(o), "min[1] is above max[1]");
  o = options();
  o.max_step[0] = std::nanf("");
  EXPECT_NE(validate(o).find("max_step has a NaN"), std::string::npos);
  o = options();
  o.hold.keep_last = {3};
  EXPECT_THROW(ActionLimits{o}, std::invalid_argument);
  o = LimitsOptions{};
  EXPECT_EQ(validate(o), "action_dim must be > 0");
  o.action_dim = 2;
  EXPECT_EQ(validate(o), "") << "no limits at all is valid (NaN is still held)";
}

}  // namespace
}  // namespace smodp::sdk
