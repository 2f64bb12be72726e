// `smodp node` as a separate process, driven by a fake robot in this one.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <fstream>
#include <thread>

#include "dds_harness.h"
#include "smodp/dds/checks.h"
#include "smodp/models/config_json.h"
#include "smodp/sdk/policy_runner.h"

namespace smodp::test {
namespace {

// Regular publications are a period apart, so stamps spanning S seconds hold at most
// S / period + 1 of them, and with one early publication allowed after each regular one, twice
// that plus one (an early one of the period before the first). One period of slack more: a
// stamp is taken a moment after the decision to publish, which may move it across a period.
int most_in_span(const std::vector<int64_t>& stamps_ns, double period_s, int per_period) {
  if (stamps_ns.empty()) return 0;
  const auto [lo, hi] = std::minmax_element(stamps_ns.begin(), stamps_ns.end());
  const double span_s = (*hi - *lo) * 1e-9;
  return per_period * (static_cast<int>(span_s / period_s) + 2) + 1;
}

constexpr int kSize = 64;  // the tiny model's image size
const char* kTask = "put the red cube on the blue plate";

class NodeTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    use_loopback_config();
    dir_ = new std::string(temp_dir("node"));
    model_ = new std::string(make_tiny_model(
        *dir_, {{"red_cube_blue_plate", kTask}, {"open_drawer", "open the drawer"}}));
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete model_;
  }
  void start(int domain, const std::string& extra = "") {
    domain_ = domain;
    config_ = write_node_config(*dir_, extra);
    log_ = *dir_ + "/node_" + std::to_string(domain) + ".log";
    node_ = std::make_unique<NodeProcess>(*model_, config_, domain, log_);
    robot_ = std::make_unique<FakeRobot>(domain);
    ASSERT_TRUE(robot_->wait_node(20)) << node_->log();
  }
  // What the node must compute: the same images, proprio, task and seed in process.
  std::vector<float> expected(const std::vector<uint8_t>& img, const std::vector<double>& pos,
                              uint64_t seed) {
    std::unique_ptr<sdk::PolicyRunner> r;
    const runtime::Status s = sdk::PolicyRunner::load(*model_, sdk::RunnerOptions{}, &r);
    EXPECT_TRUE(s.ok()) << s.message;
    const uint8_t* imgs[2] = {img.data(), img.data()};
    float proprio[9];
    for (int i = 0; i < 9; ++i) proprio[i] = static_cast<float>(pos[i]);
    runtime::Observation obs;
    obs.images = imgs;
    obs.image_count = 2;
    obs.image_width = obs.image_height = kSize;
    obs.proprio = proprio;
    obs.proprio_dim = 9;
    runtime::ActResult res;
    EXPECT_TRUE(r->act(obs, runtime::Goal::task(r->find_task(kTask)), seed, &res).ok());
    return std::vector<float>(res.actions, res.actions + res.horizon * res.action_dim);
  }

  static std::string* dir_;
  static std::string* model_;
  int domain_ = 0;
  std::string config_, log_;
  std::unique_ptr<NodeProcess> node_;
  std::unique_ptr<FakeRobot> robot_;
};
std::string* NodeTest::dir_ = nullptr;
std::string* NodeTest::model_ = nullptr;

TEST_F(NodeTest, ObservationInChunkAndTrajectoryOutAcrossProcesses) {
  start(61);
  robot_->send_task(kTask, 7, true, 1000);
  const auto img = test_image(kSize, 1);
  const auto pos = test_joints(1);
  FakeRobot::Chunk c;
  bool got = false;
  int64_t stamp = 0;
  for (int attempt = 0; attempt < 5 && !got; ++attempt) {  // the task may still be on its way
    stamp = dds::now_ns();
    robot_->send_observation(stamp, img, kSize, pos);
    got = robot_->wait_chunk(stamp, 2, &c);
  }
  ASSERT_TRUE(got) << node_->log();
  EXPECT_EQ(c.task_id, 7u);
  EXPECT_EQ(c.task, kTask);
  EXPECT_EQ(c.horizon, 10u);
  EXPECT_EQ(c.action_dim, 7u);
  EXPECT_EQ(c.n_exec, 8u);
  EXPECT_FLOAT_EQ(c.dt, 0.05f);
  EXPECT_EQ(c.seed, 1000u);              // the first chunk of a seeded task: seed + 0
  EXPECT_EQ(c.experts.size(), 2u * 2u);  // tiny: 2 layers x top-2
  // Bit for bit what the policy computes in process from the same inputs and seed.
  EXPECT_EQ(c.actions, expected(img, pos, 1000));

  FakeRobot::Trajectory t;
  ASSERT_TRUE(robot_->wait_trajectory(2, &t, false));
  ASSERT_EQ(t.points.size(), 10u);
  EXPECT_EQ(t.stamp, stamp);
  EXPECT_EQ(t.names.front(), "a0");
  for (int i = 0; i < 10; ++i) {
    EXPECT_NEAR(t.times[i], (i + 1) * 0.05, 1e-9);
    for (int a = 0; a < 7; ++a)
      EXPECT_EQ(t.points[i][a], static_cast<double>(c.actions[i * 7 + a]));
  }
  // The next observation of the same task gets the next seed.
  const int64_t s2 = dds::now_ns();
  robot_->send_observation(s2, img, kSize, pos);
  FakeRobot::Chunk c2;
  ASSERT_TRUE(robot_->wait_chunk(s2, 3, &c2));
  EXPECT_EQ(c2.seed, 1001u);
  EXPECT_EQ(c2.seq, c.seq + 1);
  EXPECT_EQ(node_->stop(SIGTERM), 0) << node_->log();  // clean shutdown on SIGTERM
  EXPECT_NE(node_->log().find("stopped on"), std::string::npos);
}

TEST_F(NodeTest, StaleObservationsHoldWithADiagnosticAndFreshOnesResume) {
  start(62, ", \"max_age\": 0.3");
  robot_->send_task(kTask, 1, false, 0);
  const auto img = test_image(kSize, 2);
  const auto pos = test_joints(2);
  // Two seconds old: the robot's clock says this is history.
  const int64_t old = dds::now_ns() - 2000000000LL;
  // Camera samples are best effort and the node may still be discovering the robot's
  // writers, so the stale observation is repeated until the node says it holds.
  FakeRobot::Heartbeat hb;
  bool held = false;
  for (int i = 0; i < 50 && !held; ++i) {
    robot_->send_observation(old, img, kSize, pos);
    held = robot_->wait_heartbeat("HOLD", "stale", 0.1, &hb);
  }
  ASSERT_TRUE(held) << node_->log();
  EXPECT_EQ(hb.state, 3);
  std::string v;
  EXPECT_TRUE(robot_->wait_diagnostic(
      "reason", [](const std::string& s) { return s.find("stale") != std::string::npos; }, 3, &v));
  FakeRobot::Trajectory stop;
  EXPECT_TRUE(robot_->wait_trajectory(2, &stop, true));  // the hold's stop trajectory
  FakeRobot::Chunk c;
  EXPECT_FALSE(robot_->wait_chunk(0, 0.5, &c));  // nothing planned from stale input
  // A camera that stops while the other goes on: HOLD naming that camera.
  for (int i = 0; i < 20; ++i) {
    const int64_t s = dds::now_ns();
    robot_->send_image(1, s, kSize, kSize, "rgb8", kSize * 3, img);
    robot_->send_joints(s, pos);
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
  }
  EXPECT_TRUE(robot_->wait_heartbeat("HOLD", "camera agentview", 3)) << node_->log();
  bool got = false;
  for (int attempt = 0; attempt < 5 && !got; ++attempt) {
    const int64_t s = dds::now_ns();
    robot_->send_observation(s, img, kSize, pos);
    got = robot_->wait_chunk(s, 2, &c);
  }
  EXPECT_TRUE(got) << node_->log();
  EXPECT_TRUE(robot_->wait_heartbeat("RUNNING", "", 3));
}

TEST_F(NodeTest, MalformedSamplesAreCountedAndRejectedWhileTheNodeKeepsServing) {
  start(63);
  robot_->send_task(kTask, 1, false, 0);
  // The task topic keeps only the newest sample: let the node take this one first.
  ASSERT_TRUE(robot_->wait_task(1, 5)) << node_->log();
  const auto img = test_image(kSize, 3);
  const auto pos = test_joints(3);
  const int64_t s = dds::now_ns();
  robot_->send_image(0, s, kSize, kSize, "yuv422", kSize * 2, img);    // unknown encoding
  robot_->send_image(1, s, kSize, kSize + 1, "rgb8", kSize * 3, img);  // too few bytes
  robot_->send_image(0, s, kSize, kSize, "rgb8", kSize * 3 - 1, img);  // bad step
  std::vector<double> nan_pos = pos;
  nan_pos[4] = std::nan("");
  robot_->send_joints(s, nan_pos);
  robot_->send_joints(s, std::vector<double>(5, 0.0));       // wrong joint count
  robot_->send_task("juggle three chainsaws", 2, false, 0);  // not in the model's table
  auto positive = [](const std::string& v) { return std::stoll(v) > 0; };
  EXPECT_TRUE(robot_->wait_diagnostic("malformed_images", positive, 5)) << node_->log();
  EXPECT_TRUE(robot_->wait_diagnostic("malformed_joint_states", positive, 5));
  EXPECT_TRUE(robot_->wait_diagnostic("unknown_tasks", positive, 5));
  std::string images;
  EXPECT_TRUE(robot_->wait_diagnostic(
      "malformed_images", [](const std::string& v) { return std::stoll(v) >= 3; }, 5, &images));
  // A large BGR frame of another size is fine: cropped, resized, converted.
  std::vector<uint8_t> big(160 * 120 * 3, 90);
  FakeRobot::Chunk c;
  bool got = false;
  for (int attempt = 0; attempt < 5 && !got; ++attempt) {
    const int64_t t = dds::now_ns();
    robot_->send_image(0, t, 160, 120, "bgr8", 160 * 3, big);
    robot_->send_image(1, t, kSize, kSize, "rgb8", kSize * 3, img);
    robot_->send_joints(t, pos);
    got = robot_->wait_chunk(t, 2, &c);
  }
  ASSERT_TRUE(got) << node_->log();
  EXPECT_EQ(c.task, kTask);  // the unknown task was rejected, the old one kept
  EXPECT_TRUE(node_->running());
}

TEST_F(NodeTest, RestartedNodePicksUpTheLatchedTaskAndServesAgain) {
  start(64);
  robot_->send_task(kTask, 5, true, 77);
  const auto img = test_image(kSize, 4);
  const auto pos = test_joints(4);
  // The robot streams at 50 Hz throughout, whatever the node does.
  std::atomic<bool> stop{false};
  std::thread streamer([&] {
    while (!stop) {
      robot_->send_observation(dds::now_ns(), img, kSize, pos);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  FakeRobot::Chunk c;
  ASSERT_TRUE(robot_->wait_chunk(0, 10, &c)) << node_->log();
  EXPECT_EQ(node_->stop(SIGINT), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  while (robot_->wait_chunk(0, 0.05, &c)) {
  }  // drain what was in flight
  node_ = std::make_unique<NodeProcess>(*model_, config_, domain_, log_ + ".2");
  ASSERT_TRUE(robot_->wait_chunk(0, 20, &c)) << node_->log();
  EXPECT_EQ(c.task_id, 5u);  // the task came from the writer's latched sample
  EXPECT_EQ(c.task, kTask);
  stop = true;
  streamer.join();
  EXPECT_EQ(node_->stop(SIGTERM), 0);
}

// Thousands of bad samples in two seconds (frames with a 100 KiB encoding name, NaN joint
// states, 100 KiB unknown instructions): the node publishes heartbeat and diagnostics at
// their configured rates (20 Hz and 10 Hz here), the counters carry the whole burst, every
// text field stays within kMaxTextBytes and -v logs a few lines, not one per sample.
TEST_F(NodeTest, BurstOfBadInputIsCountedAtTheConfiguredRatesWithBoundedText) {
  start(68);
  robot_->send_task(kTask, 1, false, 0);
  ASSERT_TRUE(robot_->wait_task(1, 5)) << node_->log();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the task's own publications
  robot_->drain_status();
  const size_t log_before = node_->log().size();
  const std::string huge(100 * 1024, 'x');
  const auto img = test_image(kSize, 5);
  std::vector<double> nan_pos = test_joints(5);
  nan_pos[2] = std::nan("");
  constexpr double kSeconds = 2.0;
  FakeRobot::Published pub;
  std::thread counter([&] { pub = robot_->count_published(kSeconds); });
  int sent = 0;
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(kSeconds);
  while (std::chrono::steady_clock::now() < until) {
    const int64_t s = dds::now_ns();
    robot_->send_image(0, s, kSize, kSize, huge.c_str(), kSize * 3, img);
    robot_->send_image(1, s, kSize, kSize, "rgb8", kSize * 3 - 1, img);
    robot_->send_joints(s, nan_pos);
    robot_->send_instruction(huge + std::to_string(sent));
    sent += 4;
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  counter.join();
  std::printf(
      "sent %d bad samples in %.1f s; node published %d heartbeats, %d diagnostics; "
      "longest text %zu bytes; malformed_images %s\n",
      sent, kSeconds, pub.heartbeats(), pub.diagnostics(), pub.longest_text,
      pub.malformed_images.c_str());
  ASSERT_GT(sent, 1000);
  // The configured rates, judged on the node's stamps (delivery may be late under load).
  EXPECT_LE(pub.heartbeats(), most_in_span(pub.heartbeat_stamps_ns, 1.0 / 20, 1));
  EXPECT_LE(pub.diagnostics(), most_in_span(pub.diagnostics_stamps_ns, 1.0 / 10, 1));
  // ... and it kept publishing through the burst (lenient: a loaded machine may be late).
  EXPECT_GE(pub.heartbeats(), 10);
  EXPECT_GE(pub.diagnostics(), 5);
  EXPECT_LE(pub.longest_text, dds::kMaxTextBytes);
  EXPECT_FALSE(pub.last_rejection.empty());
  // Counters accumulate between publications: far more than one per diagnostics message.
  EXPECT_GT(std::stoll(pub.malformed_images), 10LL * pub.diagnostics()) << pub.malformed_images;
  EXPECT_GT(std::stoll(pub.malformed_joint_states), 10LL * pub.diagnostics());
  EXPECT_GT(std::stoll(pub.unknown_tasks), 1);
  // -v: at most one line per second per reason (4 reasons over ~2 s, each <= 256 bytes + note).
  const size_t logged = node_->log().size() - log_before;
  EXPECT_LE(logged, 4u * 1024) << node_->log().substr(log_before, 2000);
  EXPECT_TRUE(node_->running());
}

// A state or task change may bring one publication forward per period, never more: a robot
// switching tasks as fast as it can still gets at most twice the configured rate.
TEST_F(NodeTest, TaskChangesPublishEarlyAtMostOncePerPeriod) {
  start(69);
  robot_->send_task(kTask, 1, false, 0);
  ASSERT_TRUE(robot_->wait_task(1, 5)) << node_->log();
  robot_->drain_status();
  constexpr double kSeconds = 1.5;
  FakeRobot::Published pub;
  std::thread counter([&] { pub = robot_->count_published(kSeconds); });
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(kSeconds);
  for (int i = 0; std::chrono::steady_clock::now() < until; ++i) {
    robot_->send_instruction(i % 2 ? kTask : "open the drawer");
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  counter.join();
  std::printf("task flipping for %.1f s: %d heartbeats, %d diagnostics\n", kSeconds,
              pub.heartbeats(), pub.diagnostics());
  // Judged on the node's stamps: samples delayed in delivery (a slow, instrumented build) fall
  // into the receiving window late and would count twice against the window's rate.
  EXPECT_LE(pub.heartbeats(), most_in_span(pub.heartbeat_stamps_ns, 1.0 / 20, 2));
  EXPECT_LE(pub.diagnostics(), most_in_span(pub.diagnostics_stamps_ns, 1.0 / 10, 2));
  EXPECT_GE(pub.heartbeats(), 10);
}

// A camera whose frames are all rejected goes stale; the hold names the rejection, which is
// what the robot has to fix.
TEST_F(NodeTest, HoldNamesTheRejectionThatCausedIt) {
  start(70, ", \"max_age\": 0.3");
  robot_->send_task(kTask, 1, false, 0);
  ASSERT_TRUE(robot_->wait_task(1, 5)) << node_->log();
  const auto img = test_image(kSize, 6);
  const auto pos = test_joints(6);
  FakeRobot::Chunk c;
  bool got = false;
  for (int attempt = 0; attempt < 5 && !got; ++attempt) {
    const int64_t s = dds::now_ns();
    robot_->send_observation(s, img, kSize, pos);
    got = robot_->wait_chunk(s, 2, &c);
  }
  ASSERT_TRUE(got) << node_->log();
  FakeRobot::Heartbeat hb;
  bool held = false;
  for (int i = 0; i < 60 && !held; ++i) {
    const int64_t s = dds::now_ns();
    robot_->send_image(0, s, kSize, kSize, "yuv422", kSize * 2, img);
    robot_->send_image(1, s, kSize, kSize, "rgb8", kSize * 3, img);
    robot_->send_joints(s, pos);
    held = robot_->wait_heartbeat("HOLD", "rejected", 0.05, &hb);
  }
  ASSERT_TRUE(held) << node_->log();
  EXPECT_NE(hb.reason.find("camera agentview"), std::string::npos) << hb.reason;
  EXPECT_NE(hb.reason.find("unsupported encoding 'yuv422'"), std::string::npos) << hb.reason;
  // Joint states rejected while the cameras are fine: the hold names the joint states.
  bool joints_held = false;
  std::vector<double> nan_pos = pos;
  nan_pos[0] = std::nan("");
  for (int i = 0; i < 60 && !joints_held; ++i) {
    const int64_t s = dds::now_ns();
    robot_->send_image(0, s, kSize, kSize, "rgb8", kSize * 3, img);
    robot_->send_image(1, s, kSize, kSize, "rgb8", kSize * 3, img);
    robot_->send_joints(s, nan_pos);
    joints_held = robot_->wait_heartbeat("HOLD", "joint states rejected", 0.05, &hb);
  }
  ASSERT_TRUE(joints_held) << node_->log();
  EXPECT_NE(hb.reason.find("not finite"), std::string::npos) << hb.reason;
}

// The bimanual robot's node config as shipped (sdk/config/node_bimanual.json) with a 4-camera,
// 14-joint model: the trajectory names the 14 joints and steps at 50 Hz.
TEST(NodeBimanual, ShippedConfigServesFourCamerasAndFourteenJoints) {
  use_loopback_config();
  const std::string dir = temp_dir("node_bimanual");
  auto cfg = models::load_config("tiny");
  cfg.n_views = 4;
  cfg.action_dim = 14;
  cfg.proprio_dim = 14;
  {
    std::ofstream f(dir + "/bimanual_tiny.json");
    f << models::config_to_json(cfg);
  }
  const std::string task = "hand the red cube to the other arm";
  const std::string model =
      make_tiny_model(dir, {{"hand_over_red_cube", task}}, dir + "/bimanual_tiny.json");
  const std::string config = std::string(SMODP_SOURCE_DIR) + "/sdk/config/node_bimanual.json";
  NodeProcess node(model, config, 79, dir + "/node.log");
  FakeRobot robot(79, {"rt/robot/cam_high/image_raw", "rt/robot/cam_low/image_raw",
                       "rt/robot/cam_left_wrist/image_raw", "rt/robot/cam_right_wrist/image_raw"});
  ASSERT_TRUE(robot.wait_node(20)) << node.log();
  robot.send_task(task, 1, true, 5);
  const auto img = test_image(kSize, 2);
  const auto pos = test_joints(2, 14);
  FakeRobot::Chunk c;
  bool got = false;
  for (int attempt = 0; attempt < 5 && !got; ++attempt) {  // the task may still be on its way
    const int64_t stamp = dds::now_ns();
    robot.send_observation(stamp, img, kSize, pos);
    got = robot.wait_chunk(stamp, 2, &c);
  }
  ASSERT_TRUE(got) << node.log();
  EXPECT_EQ(c.action_dim, 14u);
  EXPECT_FLOAT_EQ(c.dt, 0.02f);
  FakeRobot::Trajectory t;
  ASSERT_TRUE(robot.wait_trajectory(2, &t, false)) << node.log();
  const std::vector<std::string> names = {
      "left_waist",         "left_shoulder",     "left_elbow",         "left_forearm_roll",
      "left_wrist_angle",   "left_wrist_rotate", "left_gripper",       "right_waist",
      "right_shoulder",     "right_elbow",       "right_forearm_roll", "right_wrist_angle",
      "right_wrist_rotate", "right_gripper"};
  EXPECT_EQ(t.names, names);
  ASSERT_FALSE(t.points.empty());
  EXPECT_EQ(t.points.front().size(), 14u);
  EXPECT_NEAR(t.times.front(), 0.02, 1e-9);
  EXPECT_EQ(node.stop(SIGTERM), 0) << node.log();
}

}  // namespace
}  // namespace smodp::test
