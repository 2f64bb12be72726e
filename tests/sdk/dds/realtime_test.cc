// The simulated robot in real time (a 20 Hz controller that never waits) against `smodp node`
// in its own process: the robot holds when the node is gone, resumes when it is back, and
// drops chunks that arrive after every action in them is stale.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "dds_harness.h"
#include "smodp/sim/dds_robot.h"

namespace smodp::test {
namespace {

std::string make_suite_model(const std::string& dir, const sim::Suite& suite) {
  std::vector<TaskEntry> tasks;
  for (const auto& t : suite.tasks) tasks.push_back({t.name, t.instruction});
  return make_tiny_model(dir, tasks);
}

sim::DdsRobotOptions realtime_robot(int domain) {
  sim::DdsRobotOptions o;
  o.domain = domain;
  o.realtime.rate_hz = 20;
  o.realtime.merge = sdk::MergePolicy::kBlend;
  o.realtime.horizon = 10;  // the tiny config's
  o.realtime.n_exec = 8;
  return o;
}

TEST(Realtime, HoldsWhileTheNodeIsGoneAndResumesWithoutARestartOfTheRobot) {
  use_loopback_config();
  const std::string dir = temp_dir("realtime");
  const sim::Suite suite = sim::make_suite("multi");
  const std::string model = make_suite_model(dir, suite);
  const std::string cfg = write_node_config(dir);
  const int domain = 74;
  auto node = std::make_unique<NodeProcess>(model, cfg, domain, dir + "/node.log");
  sim::DdsRobot robot(realtime_robot(domain));
  ASSERT_TRUE(robot.wait_for_node(20)) << node->log();
  sim::SimEnv env(suite.tasks[0], 64);
  std::thread outage([&] {
    std::this_thread::sleep_for(std::chrono::seconds(4));
    node->stop(SIGTERM);
    std::this_thread::sleep_for(std::chrono::seconds(2));
    node = std::make_unique<NodeProcess>(model, cfg, domain, dir + "/node2.log");
  });
  const auto t0 = std::chrono::steady_clock::now();
  const sim::DdsEpisode ep = robot.run_realtime_episode(env, suite, 0, 0, 3);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  outage.join();
  // A random model never succeeds: the episode runs its 300 steps at 20 Hz, in real time.
  EXPECT_EQ(ep.steps, suite.tasks[0].max_steps);
  EXPECT_NEAR(seconds, ep.steps / 20.0, 1.5);
  // About 2 s without a node, plus its start: held, then served again.
  EXPECT_GE(ep.no_action_steps, 30);
  EXPECT_LE(ep.no_action_steps, 150);
  EXPECT_GE(ep.republished, 1) << "the unanswered request was made again";
  EXPECT_GE(ep.chunks, 15);
  EXPECT_GT(ep.mean_sq_jerk, 0.0);
  EXPECT_EQ(node->stop(SIGTERM), 0) << node->log();
}

TEST(Realtime, ChunksSlowerThanTheirHorizonAreDroppedAndTheHandHoldsStill) {
  use_loopback_config();
  const std::string dir = temp_dir("realtime_slow");
  const sim::Suite suite = sim::make_suite("multi");
  const std::string model = make_suite_model(dir, suite);
  // 10 actions at 20 Hz last 0.5 s: a chunk 0.7 s after its observation is all stale.
  const int domain = 75;
  NodeProcess node(model, write_node_config(dir, ", \"added_delay_ms\": 700"), domain,
                   dir + "/node.log");
  sim::DdsRobot robot(realtime_robot(domain));
  ASSERT_TRUE(robot.wait_for_node(20)) << node.log();
  sim::SimEnv env(suite.tasks[1], 64);
  env.reset(sim::initial_state(suite, 1, 0));
  double start[3];
  env.hand_position(start);
  const sim::DdsEpisode ep = robot.run_realtime_episode(env, suite, 1, 0, 3);
  EXPECT_GE(ep.stale_chunks, 10);
  // The robot rests until the first chunk, so that one is executed whole; after it every
  // tick holds: no stale action is executed, nothing is extrapolated.
  EXPECT_EQ(ep.no_action_steps, ep.steps - 10);
  for (int k = 0; k < 3; ++k)  // at most the first chunk's 10 steps of 1.5 cm
    EXPECT_LE(std::fabs(ep.hand[k] - start[k]), 10 * 0.015 + 1e-3) << "axis " << k;
  EXPECT_EQ(node.stop(SIGTERM), 0) << node.log();
}

}  // namespace
}  // namespace smodp::test
