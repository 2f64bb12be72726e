// `smodp eval --via-dds`: the in-process eval's episodes, with the policy in a node.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "eval_internal.h"
#include "progress_line.h"
#include "smodp/sdk/policy_runner.h"
#include "smodp/sim/bimanual_env.h"
#include "smodp/sim/dds_robot.h"

namespace smodp::sim {
namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Execution mode and smoothness over all episodes: the mean of the episodes' mean squared
// jerk, and the share of control steps that had no action.
void add_smoothness(const DdsEvalResult& r, nlohmann::json* out) {
  auto& j = *out;
  const RealtimeOptions& realtime = r.realtime;
  j["execution"] = realtime.rate_hz > 0 ? "realtime" : "lockstep";
  if (realtime.rate_hz > 0) {
    j["rate_hz"] = realtime.rate_hz;
    j["merge"] = sdk::to_string(realtime.merge);
    j["ensemble_k"] = realtime.ensemble_k;
    j["blend_steps"] = realtime.blend_steps;
    j["threshold_actions"] = realtime.threshold_actions >= 0 ? realtime.threshold_actions
                                                             : realtime.horizon - realtime.n_exec;
  }
  double jerk = 0;
  int64_t steps = 0, idle = 0, stale_chunks = 0, stale_actions = 0, clipped = 0, late = 0;
  for (const auto& e : r.episodes) {
    jerk += e.mean_sq_jerk;
    steps += e.steps;
    idle += e.no_action_steps;
    stale_chunks += e.stale_chunks;
    stale_actions += e.stale_actions;
    clipped += e.clipped_actions;
    late += e.late_ticks;
  }
  // The hand's jerk comes from the single arm's position deltas; joint targets have none.
  if (r.eval.robot != "bimanual")
    j["mean_sq_jerk"] = r.episodes.empty() ? 0.0 : jerk / r.episodes.size();
  j["steps"] = steps;
  j["no_action_steps"] = idle;
  j["no_action_share"] = steps ? static_cast<double>(idle) / steps : 0.0;
  j["stale_chunks"] = stale_chunks;
  j["stale_actions"] = stale_actions;
  j["clipped_actions"] = clipped;
  j["late_ticks"] = late;
}

}  // namespace

std::string DdsEvalResult::to_json() const {
  nlohmann::json j = nlohmann::json::parse(eval.to_json());
  j["via_dds"] = true;
  j["seed_mismatches"] = seed_mismatches;
  j["round_trip_ms_median"] = round_trip_ms_median;
  add_smoothness(*this, &j);
  nlohmann::json eps = nlohmann::json::array();
  for (size_t i = 0; i < episodes.size(); ++i) {
    const auto& e = episodes[i];
    char digest[24];
    std::snprintf(digest, sizeof(digest), "%016llx",
                  static_cast<unsigned long long>(e.action_digest));
    eps.push_back({{"task", episode_task[i]},
                   {"episode", episode_index[i]},
                   {"success", e.success},
                   {"steps", e.steps},
                   {"chunks", e.chunks},
                   {"republished", e.republished},
                   {"seed_mismatches", e.seed_mismatches},
                   {"mean_sq_jerk", e.mean_sq_jerk},
                   {"no_action_steps", e.no_action_steps},
                   {"stale_chunks", e.stale_chunks},
                   {"stale_actions", e.stale_actions},
                   {"clipped_actions", e.clipped_actions},
                   {"late_ticks", e.late_ticks},
                   {"action_digest", digest}});
  }
  j["episode_results"] = eps;
  return j.dump(2);
}

namespace {

// What the DDS eval needs of a robot: its tasks for the report and one episode through the
// node. Each keeps the environment of the last task it ran.
struct DdsEpisodes {
  std::vector<EvalTaskInfo> tasks;
  std::function<DdsEpisode(int t, int e)> run;
};

DdsEpisodes single_arm_episodes(const EvalOptions& o, DdsRobot* robot, int image_size) {
  auto suite = std::make_shared<Suite>(make_suite(o.suite));
  auto env = std::make_shared<std::unique_ptr<SimEnv>>();
  auto env_task = std::make_shared<int>(-1);
  DdsEpisodes d;
  for (const auto& t : suite->tasks) d.tasks.push_back({t.name, t.instruction, 1});
  d.run = [=](int t, int e) {
    if (t != *env_task) {
      *env = std::make_unique<SimEnv>(suite->tasks[t], image_size);
      *env_task = t;
    }
    return robot->run_episode(**env, *suite, t, e, o.seed);
  };
  return d;
}

DdsEpisodes bimanual_episodes(const EvalOptions& o, DdsRobot* robot, int image_size) {
  auto suite = std::make_shared<BimanualSuite>(make_bimanual_suite(o.suite));
  auto env = std::make_shared<std::unique_ptr<BimanualEnv>>();
  auto env_task = std::make_shared<int>(-1);
  DdsEpisodes d;
  d.tasks = bimanual_eval_tasks(o.suite);
  d.run = [=](int t, int e) {
    if (t != *env_task) {
      *env = std::make_unique<BimanualEnv>(suite->tasks[t], image_size);
      *env_task = t;
    }
    return robot->run_bimanual_episode(**env, *suite, t, e, o.seed);
  };
  return d;
}

// The model's camera resolution, chunk horizon and n_exec, checked against the robot.
void probe_model(const EvalOptions& o, int* image_size, int* horizon, int* n_exec) {
  std::unique_ptr<sdk::PolicyRunner> probe;
  if (const auto s = sdk::PolicyRunner::load(o.model, sdk::RunnerOptions{}, &probe); !s.ok())
    throw std::runtime_error(s.message);
  const auto& c = probe->config();
  if (o.robot == "bimanual")
    check_bimanual_model(c, o.model);
  else if (c.action_dim != 7 || c.proprio_dim != 9 || c.n_views != 2)
    throw std::runtime_error(o.model + ": not a policy for the simulated robot");
  if (*image_size <= 0) *image_size = c.image_size;
  *horizon = c.horizon;
  *n_exec = o.n_exec > 0 ? std::min(o.n_exec, c.horizon) : c.n_exec;
}

}  // namespace

DdsEvalResult evaluate_via_dds(const EvalOptions& o, const DdsEvalOptions& d) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  if (o.robot != "single" && o.robot != "bimanual")
    throw std::runtime_error("eval: unknown robot '" + o.robot + "' (single, bimanual)");
  if (o.episodes <= 0 || d.first_episode < 0)
    throw std::runtime_error("eval: --episodes must be >= 1 and the first episode >= 0");
  int image_size = d.image_size, horizon = 0, n_exec = 0;
  if (!o.model.empty()) probe_model(o, &image_size, &horizon, &n_exec);
  if (image_size <= 0) image_size = 128;
  DdsRobotOptions ro = d.robot;
  ro.robot = o.robot;
  if (o.n_exec > 0) ro.n_exec = o.n_exec;
  if (ro.realtime.rate_hz > 0) {
    if (o.robot == "bimanual")
      throw std::runtime_error("eval --via-dds --rate: the bimanual robot runs lockstep only");
    if (horizon == 0)
      throw std::runtime_error(
          "eval --via-dds --rate: give --model (the chunk horizon and n_exec)");
    ro.realtime.horizon = horizon;
    ro.realtime.n_exec = n_exec;
  }
  DdsRobot robot(ro);
  const DdsEpisodes robot_episodes = o.robot == "bimanual"
                                         ? bimanual_episodes(o, &robot, image_size)
                                         : single_arm_episodes(o, &robot, image_size);
  std::vector<int> tasks = o.tasks;
  const int n_tasks = static_cast<int>(robot_episodes.tasks.size());
  if (tasks.empty())
    for (int t = 0; t < n_tasks; ++t) tasks.push_back(t);
  for (int t : tasks)
    if (t < 0 || t >= n_tasks)
      throw std::runtime_error("eval: task index " + std::to_string(t) + " out of range");
  if (!robot.wait_for_node(ro.node_timeout))
    throw std::runtime_error("eval --via-dds: no node publishes chunks on domain " +
                             std::to_string(ro.domain) + " (start `smodp node`)");
  DdsEvalResult res;
  res.realtime = ro.realtime;
  std::vector<TaskResult> per(n_tasks);
  std::vector<double> inference, round_trip;
  int done = 0, succ = 0;
  const size_t total = static_cast<size_t>(o.episodes) * tasks.size();
  ProgressLine progress(o.progress, static_cast<int>(total));
  for (int e = d.first_episode; e < d.first_episode + o.episodes; ++e) {
    for (int t : tasks) {
      DdsEpisode ep = robot_episodes.run(t, e);
      per[t].episodes++;
      per[t].successes += ep.success;
      per[t].mean_steps += ep.steps;
      res.seed_mismatches += ep.seed_mismatches;
      inference.insert(inference.end(), ep.inference_ms.begin(), ep.inference_ms.end());
      round_trip.insert(round_trip.end(), ep.round_trip_ms.begin(), ep.round_trip_ms.end());
      res.eval.chunks += ep.chunks;
      succ += ep.success;
      ++done;
      res.episode_task.push_back(t);
      res.episode_index.push_back(e);
      res.episodes.push_back(std::move(ep));
      progress.update(done, "eval %s via DDS: %d/%zu episodes, %d successes  %.0f s",
                      o.suite.c_str(), done, total, succ,
                      std::chrono::duration<double>(Clock::now() - t0).count());
    }
  }
  progress.finish();
  for (int t : tasks) {
    TaskResult tr = per[t];
    tr.name = robot_episodes.tasks[t].name;
    tr.instruction = robot_episodes.tasks[t].instruction;
    if (tr.episodes) tr.mean_steps /= tr.episodes;
    res.eval.episodes += tr.episodes;
    res.eval.successes += tr.successes;
    res.eval.tasks.push_back(tr);
  }
  res.eval.success_rate =
      res.eval.episodes ? static_cast<double>(res.eval.successes) / res.eval.episodes : 0.0;
  res.eval.act_ms_median = median(inference);
  res.round_trip_ms_median = median(round_trip);
  res.eval.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  res.eval.robot = o.robot;
  return res;
}

}  // namespace smodp::sim
