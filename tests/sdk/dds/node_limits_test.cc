// The node's safety limits and emulated delay, with `smodp node` in its own process and a fake
// robot in this one (loopback Cyclone DDS).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>

#include "dds_harness.h"

namespace smodp::test {
namespace {

constexpr int kSize = 64;  // the tiny model's image size
const char* kTask = "put the red cube on the blue plate";

std::string model_in(const std::string& dir) {
  return make_tiny_model(dir, {{"red_cube_blue_plate", kTask}});
}

// Sends observations until one is answered; the chunk and the stamp it answers.
bool observe_until_chunk(FakeRobot& robot, int seed, FakeRobot::Chunk* c, int64_t* stamp) {
  const auto img = test_image(kSize, seed);
  const auto pos = test_joints(seed);
  for (int attempt = 0; attempt < 5; ++attempt) {
    *stamp = dds::now_ns();
    robot.send_observation(*stamp, img, kSize, pos);
    if (robot.wait_chunk(*stamp, 2, c)) return true;
  }
  return false;
}

TEST(NodeLimits, EveryPublishedActionIsWithinTheLimitsAndClippingIsCounted) {
  use_loopback_config();
  const std::string dir = temp_dir("limits");
  const std::string model = model_in(dir);
  const std::string cfg =
      write_node_config(dir,
                        ", \"action_min\": [-0.01, -0.01, -0.01, -0.01, -0.01, -0.01, -0.01],"
                        " \"action_max\": [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01],"
                        " \"action_max_step\": [0.004, 0, 0, 0, 0, 0, 0]");
  const int domain = 71;
  NodeProcess node(model, cfg, domain, dir + "/node.log");
  FakeRobot robot(domain);
  ASSERT_TRUE(robot.wait_node(20)) << node.log();
  robot.send_task(kTask, 3, true, 5);
  ASSERT_TRUE(robot.wait_task(3, 5)) << node.log();
  for (int k = 0; k < 2; ++k) {
    FakeRobot::Chunk c;
    int64_t stamp = 0;
    ASSERT_TRUE(observe_until_chunk(robot, k + 1, &c, &stamp)) << node.log();
    const int A = static_cast<int>(c.action_dim);
    for (size_t i = 0; i < c.actions.size(); ++i) {
      EXPECT_LE(std::fabs(c.actions[i]), 0.01f) << i;
      if (i >= static_cast<size_t>(A) && i % A == 0) {  // dimension 0 moves at most 0.004 a step
        EXPECT_LE(std::fabs(c.actions[i] - c.actions[i - A]), 0.004f + 1e-7f) << i;
      }
    }
  }
  // A random model's actions are far outside +-0.01: most of them were clipped.
  auto many = [](const std::string& v) { return std::stoll(v) >= 10; };
  EXPECT_TRUE(robot.wait_diagnostic("clipped_actions", many, 5)) << node.log();
  EXPECT_TRUE(robot.wait_diagnostic(
      "nonfinite_chunks", [](const std::string& v) { return v == "0"; }, 5));
  FakeRobot::Heartbeat hb;
  for (int i = 0; i < 10 && hb.clipped_actions < 10; ++i)
    ASSERT_TRUE(robot.wait_heartbeat("RUNNING", "", 5, &hb));
  EXPECT_GE(hb.clipped_actions, 10u);
  EXPECT_EQ(node.stop(SIGTERM), 0) << node.log();
}

TEST(NodeTrajectory, UpsampledPointsWithVelocitiesPassThroughTheChunk) {
  use_loopback_config();
  const std::string dir = temp_dir("trajectory");
  const std::string model = model_in(dir);
  const int domain = 76;
  NodeProcess node(model, write_node_config(dir, ", \"trajectory_upsample\": 4"), domain,
                   dir + "/node.log");
  FakeRobot robot(domain);
  ASSERT_TRUE(robot.wait_node(20)) << node.log();
  robot.send_task(kTask, 6, true, 5);
  ASSERT_TRUE(robot.wait_task(6, 5)) << node.log();
  FakeRobot::Chunk c;
  int64_t stamp = 0;
  ASSERT_TRUE(observe_until_chunk(robot, 2, &c, &stamp)) << node.log();
  FakeRobot::Trajectory t;
  ASSERT_TRUE(robot.wait_trajectory(2, &t, false));
  EXPECT_EQ(t.stamp, stamp) << "the trajectory starts at its observation";
  const int H = static_cast<int>(c.horizon), A = static_cast<int>(c.action_dim);
  ASSERT_EQ(t.points.size(), static_cast<size_t>(1 + (H - 1) * 4));
  for (size_t k = 0; k < t.points.size(); ++k) {
    EXPECT_NEAR(t.times[k], 0.05 + k * 0.0125, 1e-9);
    ASSERT_EQ(t.velocities[k].size(), static_cast<size_t>(A));
  }
  for (int i = 0; i < H; ++i)
    for (int a = 0; a < A; ++a)
      EXPECT_EQ(t.points[i * 4][a], static_cast<double>(c.actions[i * A + a]));
  for (int a = 0; a < A; ++a) EXPECT_EQ(t.velocities.back()[a], 0.0) << "at rest at the end";
  EXPECT_EQ(node.stop(SIGTERM), 0) << node.log();
}

TEST(NodeLimits, AddedDelayIsInTheRoundTrip) {
  use_loopback_config();
  const std::string dir = temp_dir("delay");
  const std::string model = model_in(dir);
  const int domain = 72;
  NodeProcess node(model, write_node_config(dir, ", \"added_delay_ms\": 150"), domain,
                   dir + "/node.log");
  FakeRobot robot(domain);
  ASSERT_TRUE(robot.wait_node(20)) << node.log();
  robot.send_task(kTask, 4, true, 5);
  ASSERT_TRUE(robot.wait_task(4, 5)) << node.log();
  FakeRobot::Chunk c;
  int64_t stamp = 0;
  ASSERT_TRUE(observe_until_chunk(robot, 1, &c, &stamp)) << node.log();
  EXPECT_GE((dds::now_ns() - stamp) * 1e-6, 150.0);
  EXPECT_EQ(node.stop(SIGTERM), 0) << node.log();
}

TEST(NodeLimits, LimitsOfTheWrongSizeStopTheNodeWithAClearError) {
  use_loopback_config();
  const std::string dir = temp_dir("badlimits");
  const std::string model = model_in(dir);
  const std::string cfg = write_node_config(dir, ", \"action_max\": [1, 1, 1]");
  const std::string cmd = std::string(SMODP_CLI) + " node --model " + model + " --config " + cfg +
                          " --domain 73 --duration 5 2>&1";
  FILE* f = popen(cmd.c_str(), "r");
  ASSERT_NE(f, nullptr);
  std::string out;
  char buf[512];
  while (fgets(buf, sizeof(buf), f)) out += buf;
  const int status = pclose(f);
  EXPECT_NE(status, 0);
  EXPECT_NE(out.find("action_max has 3 values, the model's action_dim is 7"), std::string::npos)
      << out;
}

}  // namespace
}  // namespace smodp::test
