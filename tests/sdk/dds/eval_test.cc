// `smodp eval --via-dds` against the in-process eval: same model, same seeds, same episodes.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "dds_harness.h"
#include "sim_random.h"
#include "smodp/models/config_json.h"
#include "smodp/sdk/policy_runner.h"
#include "smodp/sim/bimanual_env.h"
#include "smodp/sim/dds_robot.h"

namespace smodp::test {
namespace {

// The in-process closed loop of `smodp eval` for one episode, folding every executed action
// into the digest the DDS robot computes.
sim::DdsEpisode replay(sdk::PolicyRunner& runner, const sim::Suite& suite, int t, int e,
                       uint64_t seed) {
  const auto& cfg = runner.config();
  sim::SimEnv env(suite.tasks[t], cfg.image_size);
  const int task_index = runner.find_task(suite.tasks[t].instruction);
  EXPECT_GE(task_index, 0);
  env.reset(sim::initial_state(suite, t, e));
  sim::Observation ob;
  std::vector<float> chunk(static_cast<size_t>(cfg.horizon) * cfg.action_dim);
  sim::DdsEpisode out;
  out.action_digest = 0xcbf29ce484222325ULL;
  int in_chunk = cfg.n_exec;
  while (!env.done()) {
    if (in_chunk >= cfg.n_exec) {
      env.observe(&ob);
      const uint8_t* imgs[2] = {ob.agentview.data(), ob.eye_in_hand.data()};
      float proprio[9];
      std::copy(ob.joint_states, ob.joint_states + 7, proprio);
      std::copy(ob.gripper_states, ob.gripper_states + 2, proprio + 7);
      runtime::Observation obs;
      obs.images = imgs;
      obs.image_count = 2;
      obs.image_width = obs.image_height = cfg.image_size;
      obs.proprio = proprio;
      obs.proprio_dim = 9;
      runtime::ActResult res;
      const uint64_t s =
          sim::hash_seed("eval", seed, static_cast<uint64_t>(t) << 32 | e) + out.chunks;
      EXPECT_EQ(s, sim::eval_chunk_seed(seed, t, e) + out.chunks);
      EXPECT_TRUE(runner.act(obs, runtime::Goal::task(task_index), s, &res).ok());
      std::copy(res.actions, res.actions + chunk.size(), chunk.begin());
      in_chunk = 0;
      out.chunks++;
    }
    const float* a = chunk.data() + static_cast<size_t>(in_chunk) * cfg.action_dim;
    out.action_digest = sim::digest_action(out.action_digest, a, cfg.action_dim);
    env.step(a);
    ++in_chunk;
  }
  out.success = env.success();
  out.steps = env.steps();
  env.hand_position(out.hand);
  return out;
}

// A random tiny model whose task table is the suite's.
std::string make_suite_model(const std::string& dir, const sim::Suite& suite) {
  std::vector<TaskEntry> tasks;
  for (const auto& t : suite.tasks) tasks.push_back({t.name, t.instruction});
  return make_tiny_model(dir, tasks);
}

TEST(EvalViaDds, SameEpisodesAsTheInProcessEval) {
  use_loopback_config();
  const std::string dir = temp_dir("eval");
  const sim::Suite suite = sim::make_suite("multi");
  const std::string model = make_suite_model(dir, suite);
  const int domain = 65;
  NodeProcess node(model, write_node_config(dir), domain, dir + "/node.log");

  sim::EvalOptions o;
  o.model = model;
  o.suite = "multi";
  o.episodes = 2;
  o.tasks = {0, 3};
  o.seed = 11;
  o.progress = false;
  sim::DdsEvalOptions d;
  d.robot.domain = domain;
  // `smodp eval` in its own process first: its workers fork, and a process that has already
  // rendered (OSMesa's threads) must not fork.
  run_cli("eval --model " + model +
          " --suite multi --episodes 2 --tasks 0 3 --seed 11 --workers 2 --quiet --json " + dir +
          "/in.json");
  const nlohmann::json in = nlohmann::json::parse(std::ifstream(dir + "/in.json"));
  const sim::DdsEvalResult via = sim::evaluate_via_dds(o, d);

  ASSERT_EQ(via.eval.tasks.size(), in["tasks"].size());
  EXPECT_EQ(via.eval.successes, in["successes"].get<int>());
  EXPECT_EQ(via.eval.chunks, in["chunks"].get<int64_t>());
  for (size_t i = 0; i < via.eval.tasks.size(); ++i) {
    const auto& t = in["tasks"][i];
    EXPECT_EQ(via.eval.tasks[i].name, t["name"].get<std::string>());
    EXPECT_EQ(via.eval.tasks[i].successes, t["successes"].get<int>()) << t["name"];
    EXPECT_DOUBLE_EQ(via.eval.tasks[i].mean_steps, t["mean_steps"].get<double>()) << t["name"];
  }
  EXPECT_EQ(via.seed_mismatches, 0);
  std::unique_ptr<sdk::PolicyRunner> runner;
  const runtime::Status load = sdk::PolicyRunner::load(model, sdk::RunnerOptions{}, &runner);
  ASSERT_TRUE(load.ok()) << load.message;
  ASSERT_EQ(via.episodes.size(), 4u);
  for (size_t i = 0; i < via.episodes.size(); ++i) {
    const auto& v = via.episodes[i];
    const auto r = replay(*runner, suite, via.episode_task[i], via.episode_index[i], o.seed);
    EXPECT_EQ(v.action_digest, r.action_digest) << "episode " << i;  // every action, bit for bit
    EXPECT_EQ(v.steps, r.steps);
    EXPECT_EQ(v.chunks, r.chunks);
    EXPECT_EQ(v.success, r.success);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(v.hand[k], r.hand[k]);
  }
  EXPECT_EQ(node.stop(SIGTERM), 0) << node.log();
}

// The bimanual closed loop of `smodp eval --robot bimanual` for one episode, in process.
sim::DdsEpisode replay_bimanual(sdk::PolicyRunner& runner, const sim::BimanualSuite& suite, int t,
                                int e, uint64_t seed) {
  const auto& cfg = runner.config();
  sim::BimanualEnv env(suite.tasks[t], cfg.image_size);
  const int task_index = runner.find_task(suite.tasks[t].name);
  EXPECT_GE(task_index, 0);
  env.reset(sim::bimanual_initial_state(suite, t, e));
  sim::BimanualObservation ob;
  std::vector<float> chunk(static_cast<size_t>(cfg.horizon) * sim::kBimanualDim);
  sim::DdsEpisode out;
  out.action_digest = 0xcbf29ce484222325ULL;
  int in_chunk = cfg.n_exec;
  while (!env.done()) {
    if (in_chunk >= cfg.n_exec) {
      env.observe(&ob);
      const uint8_t* imgs[4] = {ob.images[0].data(), ob.images[1].data(), ob.images[2].data(),
                                ob.images[3].data()};
      runtime::Observation obs;
      obs.images = imgs;
      obs.image_count = 4;
      obs.image_width = obs.image_height = cfg.image_size;
      obs.proprio = ob.qpos;
      obs.proprio_dim = sim::kBimanualDim;
      runtime::ActResult res;
      const uint64_t s = sim::bimanual_eval_chunk_seed(seed, t, e) + out.chunks;
      EXPECT_TRUE(runner.act(obs, runtime::Goal::task(task_index), s, &res).ok());
      std::copy(res.actions, res.actions + chunk.size(), chunk.begin());
      in_chunk = 0;
      out.chunks++;
    }
    const float* a = chunk.data() + static_cast<size_t>(in_chunk) * sim::kBimanualDim;
    out.action_digest = sim::digest_action(out.action_digest, a, sim::kBimanualDim);
    env.step(a);
    ++in_chunk;
  }
  out.success = env.success();
  out.steps = env.steps();
  return out;
}

// The bimanual robot through the node as shipped for it (sdk/config/node_bimanual.json: its
// four camera topics and 14 joints): the same episodes as `smodp eval --robot bimanual`, every
// executed joint target bit for bit.
TEST(EvalViaDds, BimanualSameEpisodesAsTheInProcessEval) {
  use_loopback_config();
  const std::string dir = temp_dir("eval_bimanual");
  auto cfg = models::load_config("tiny");
  cfg.n_views = 4;
  cfg.action_dim = cfg.proprio_dim = sim::kBimanualDim;
  {
    std::ofstream f(dir + "/bimanual_tiny.json");
    f << models::config_to_json(cfg);
  }
  const sim::BimanualSuite suite = sim::make_bimanual_suite();
  std::vector<TaskEntry> tasks;
  for (const auto& t : suite.tasks) tasks.push_back({t.name, t.instruction});
  const std::string model = make_tiny_model(dir, tasks, dir + "/bimanual_tiny.json");
  const int domain = 83;
  NodeProcess node(model, std::string(SMODP_SOURCE_DIR) + "/sdk/config/node_bimanual.json", domain,
                   dir + "/node.log");
  run_cli("eval --robot bimanual --model " + model +
          " --episodes 1 --tasks 0 2 --seed 5 --workers 2 --quiet --json " + dir + "/in.json");
  const nlohmann::json in = nlohmann::json::parse(std::ifstream(dir + "/in.json"));
  sim::EvalOptions o;
  o.robot = "bimanual";
  o.suite = "bimanual";
  o.model = model;
  o.episodes = 1;
  o.tasks = {0, 2};
  o.seed = 5;
  o.progress = false;
  sim::DdsEvalOptions d;
  d.robot.domain = domain;
  const sim::DdsEvalResult via = sim::evaluate_via_dds(o, d);

  ASSERT_EQ(via.eval.tasks.size(), in["tasks"].size());
  EXPECT_EQ(via.eval.successes, in["successes"].get<int>());
  EXPECT_EQ(via.eval.chunks, in["chunks"].get<int64_t>());
  EXPECT_EQ(via.seed_mismatches, 0);
  const nlohmann::json out = nlohmann::json::parse(via.to_json());
  EXPECT_EQ(out["robot"], "bimanual");
  EXPECT_FALSE(out.contains("mean_sq_jerk"));  // the single arm's hand measure
  std::unique_ptr<sdk::PolicyRunner> runner;
  ASSERT_TRUE(sdk::PolicyRunner::load(model, sdk::RunnerOptions{}, &runner).ok());
  ASSERT_EQ(via.episodes.size(), 2u);
  for (size_t i = 0; i < via.episodes.size(); ++i) {
    const auto& v = via.episodes[i];
    const auto r =
        replay_bimanual(*runner, suite, via.episode_task[i], via.episode_index[i], o.seed);
    EXPECT_EQ(v.action_digest, r.action_digest) << "episode " << i;
    EXPECT_EQ(v.steps, r.steps);
    EXPECT_EQ(v.chunks, r.chunks);
    EXPECT_EQ(v.success, r.success);
  }
  EXPECT_EQ(node.stop(SIGTERM), 0) << node.log();
}

// A single-arm model served to the bimanual robot: refused before any episode, with what the
// robot expects.
TEST(EvalViaDds, BimanualRefusesASingleArmModel) {
  const std::string dir = temp_dir("eval_bimanual_wrong");
  const sim::Suite suite = sim::make_suite("multi");
  const std::string model = make_suite_model(dir, suite);
  sim::EvalOptions o;
  o.robot = "bimanual";
  o.suite = "bimanual";
  o.model = model;
  o.episodes = 1;
  sim::DdsEvalOptions d;
  d.robot.domain = 84;
  d.robot.node_timeout = 0.5;
  try {
    sim::evaluate_via_dds(o, d);
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(
        std::string(e.what()).find("not a policy for the bimanual robot: action_dim must be 14"),
        std::string::npos)
        << e.what();
  }
}

// What `smodp sim serve --rate` reported: its summary line and the round-trip row.
struct ServeReport {
  long long observations = -1, chunks = -1, missing = -1;
  double round_trip_p50 = -1, round_trip_p99 = -1, round_trip_max = -1;
};

ServeReport parse_serve_report(const std::string& report) {
  ServeReport r;
  const size_t at = report.find("streamed ");
  if (at != std::string::npos)
    std::sscanf(report.c_str() + at,
                "streamed %lld observations at %*f Hz for %*f s: %lld chunks, "
                "%lld missing",
                &r.observations, &r.chunks, &r.missing);
  const char* row = "round trip (stamp -> chunk here)";
  const size_t rt = report.find(row);
  if (rt != std::string::npos)
    std::sscanf(report.c_str() + rt + std::strlen(row), " p50 %lf ms p99 %lf ms max %lf",
                &r.round_trip_p50, &r.round_trip_p99, &r.round_trip_max);
  return r;
}

// The robot streams like a real one (an observation every 1/30 s for a minute, each control
// tick executing the newest chunk). CI machines are shared, so this asserts what a robot can
// live with on a loaded machine rather than an idle machine's figure: at most 0.5 % of the
// observations unanswered (a chunk still being computed when the next observation came) and
// 99 % of the round trips within one period. The strict figure (every observation answered)
// is the benchmark command in docs/dds.md. The node's resident memory after warm-up must stay
// flat.
TEST(EvalViaDds, SustainedThirtyHertzForAMinuteLosesAtMostHalfAPercentAndDoesNotGrow) {
  use_loopback_config();
  const std::string dir = temp_dir("sustained");
  const std::string model = make_suite_model(dir, sim::make_suite("multi"));
  const int domain = 67;
  NodeProcess node(model, write_node_config(dir), domain, dir + "/node.log");
  std::atomic<uint64_t> rss_warm{0}, rss_peak{0};
  std::atomic<bool> streaming{true};
  std::thread sampler([&] {
    const auto t0 = std::chrono::steady_clock::now();
    while (streaming) {
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const uint64_t r = node.resident_bytes();
      if (s >= 15 && rss_warm == 0) rss_warm = r;
      if (rss_warm != 0) rss_peak = std::max<uint64_t>(rss_peak, r);
    }
  });
  const std::string cmd = std::string(SMODP_CLI) +
                          " sim serve --suite multi --task 0 --rate 30 --duration 60 --domain " +
                          std::to_string(domain) + " > " + dir + "/serve.log 2>&1";
  const int rc = std::system(cmd.c_str());
  streaming = false;
  sampler.join();
  std::ifstream serve(dir + "/serve.log");
  const std::string report((std::istreambuf_iterator<char>(serve)),
                           std::istreambuf_iterator<char>());
  std::printf("sim serve: %s\nnode resident memory: %llu bytes at 15 s, peak %llu after\n",
              report.c_str(), static_cast<unsigned long long>(rss_warm.load()),
              static_cast<unsigned long long>(rss_peak.load()));
  // 0: every observation answered; 3: some were not, which the bound below judges.
  ASSERT_TRUE(WIFEXITED(rc) && (WEXITSTATUS(rc) == 0 || WEXITSTATUS(rc) == 3))
      << report << node.log();
  const ServeReport r = parse_serve_report(report);
  ASSERT_GE(r.observations, 1790) << report;  // 30 Hz for 60 s (the streamer is late at worst)
  EXPECT_EQ(r.chunks + r.missing, r.observations) << report;
  EXPECT_LE(r.missing, r.observations / 200) << "more than 0.5 % unanswered:\n" << report;
  ASSERT_GE(r.round_trip_p99, 0) << report;
  EXPECT_LE(r.round_trip_p99, 1000.0 / 30) << "p99 round trip above one period:\n" << report;
  ASSERT_GT(rss_warm.load(), 0u);
  // From 15 s to the end: at most 256 KiB (a few pages of allocator and DDS bookkeeping).
  EXPECT_LE(rss_peak.load() - rss_warm.load(), 256u * 1024)
      << "resident memory grew from " << rss_warm << " to " << rss_peak << " bytes";
  EXPECT_EQ(node.stop(SIGTERM), 0) << node.log();
}

TEST(EvalViaDds, FailsClearlyWithoutANode) {
  use_loopback_config();
  sim::EvalOptions o;
  o.suite = "multi";
  o.episodes = 1;
  o.tasks = {0};
  o.progress = false;
  sim::DdsEvalOptions d;
  d.robot.domain = 66;
  d.robot.node_timeout = 1.0;
  try {
    sim::evaluate_via_dds(o, d);
    FAIL() << "no node serves domain 66";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no node"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace smodp::test
