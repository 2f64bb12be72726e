#include "smodp/sim/collect.h"

#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "collect_common.h"
#include "sim_random.h"
#include "smodp/models/atomic_file.h"
#include "smodp/sim/bimanual_tasks.h"
#include "smodp/sim/env.h"
#include "smodp/sim/expert.h"
#include "smodp/sim/tasks.h"

namespace smodp::sim {
namespace {

using nlohmann::json;
using namespace collect_io;

struct Episode {
  int length = 0;
  int state_index = 0;
  std::vector<uint8_t> agentview, eye_in_hand;
  std::vector<double> joint_states, gripper_states, ee_states, actions;
  std::vector<int> skill;  // per step, index into the task's skill labels
};

bool record(const Task& task, const InitialState& init, int image_size, uint64_t seed, float noise,
            Episode* ep) {
  SimEnv env(task, image_size);
  env.reset(init);
  ScriptedExpert expert(task, seed, noise);
  Observation o;
  float a[7], run[7];
  while (!env.done()) {
    env.observe(&o);
    expert.act(env, a, run);
    ep->agentview.insert(ep->agentview.end(), o.agentview.begin(), o.agentview.end());
    ep->eye_in_hand.insert(ep->eye_in_hand.end(), o.eye_in_hand.begin(), o.eye_in_hand.end());
    ep->joint_states.insert(ep->joint_states.end(), o.joint_states, o.joint_states + 7);
    ep->gripper_states.insert(ep->gripper_states.end(), o.gripper_states, o.gripper_states + 2);
    ep->ee_states.insert(ep->ee_states.end(), o.ee_states, o.ee_states + 6);
    ep->actions.insert(ep->actions.end(), a, a + 7);
    ep->skill.push_back(expert.skill());
    env.step(run);
  }
  ep->length = static_cast<int>(ep->skill.size());
  return env.success();
}

void write_demo(hid_t data, int index, const Episode& ep, int S) {
  const std::string name = "demo_" + std::to_string(index);
  const hid_t g = H5Gcreate2(data, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  const hid_t obs = H5Gcreate2(g, "obs", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  const hsize_t T = static_cast<hsize_t>(ep.length), s = static_cast<hsize_t>(S);
  dataset(obs, "agentview_rgb", H5T_STD_U8LE, H5T_NATIVE_UINT8, {T, s, s, 3}, ep.agentview.data(),
          true);
  dataset(obs, "eye_in_hand_rgb", H5T_STD_U8LE, H5T_NATIVE_UINT8, {T, s, s, 3},
          ep.eye_in_hand.data(), true);
  dataset(obs, "joint_states", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {T, 7}, ep.joint_states.data(),
          false);
  dataset(obs, "gripper_states", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {T, 2},
          ep.gripper_states.data(), false);
  dataset(obs, "ee_states", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {T, 6}, ep.ee_states.data(), false);
  dataset(g, "actions", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {T, 7}, ep.actions.data(), false);
  std::vector<uint8_t> dones(T, 0), rewards(T, 0);
  if (T) dones.back() = rewards.back() = 1;
  dataset(g, "dones", H5T_STD_U8LE, H5T_NATIVE_UINT8, {T}, dones.data(), false);
  dataset(g, "rewards", H5T_STD_U8LE, H5T_NATIVE_UINT8, {T}, rewards.data(), false);
  dataset(g, "skill_index", H5T_STD_I32LE, H5T_NATIVE_INT, {T}, ep.skill.data(), false);
  number_attr(g, "num_samples", static_cast<double>(T));
  number_attr(g, "init_state_index", ep.state_index);
  close_group(obs, "obs"), close_group(g, "demo");
}

struct TaskOutput {
  std::string file;
  json annotations = json::object();
  int demos = 0, failures = 0;
  int64_t steps = 0;
};

TaskOutput collect_task(const Suite& suite, int t, const CollectOptions& o, int progress_fd) {
  const Task& task = suite.tasks[t];
  TaskOutput out;
  const std::string stem = task.name + "_demo";
  out.file = o.out_dir + "/" + stem + ".hdf5";
  // Written under a temporary name and moved into place once complete: a killed or failed
  // collection never leaves a truncated file for the trainer to pick up (docs/reliability.md).
  models::AtomicFile file(out.file);
  const hid_t f = create_file(file.temp_path());
  const hid_t data = H5Gcreate2(f, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  const auto labels = task.skill_labels();
  const json problem = {{"problem_name", task.name}, {"language_instruction", task.instruction}};
  string_attr(data, "problem_info", problem.dump());
  string_attr(data, "env_args",
              json{{"env_name", "smodp_sim_" + suite.name},
                   {"env_kwargs",
                    {{"control_freq", kControlFreq},
                     {"camera_heights", o.image_size},
                     {"camera_widths", o.image_size}}}}
                  .dump());
  string_attr(data, "skills", json(labels).dump());
  number_attr(data, "control_freq", kControlFreq);
  Rng noise_rng(hash_seed("corrupt", o.seed, static_cast<uint64_t>(t)));
  int state = kInitialStatesPerTask;  // training states never overlap the evaluation states
  while (out.demos < o.demos_per_task) {
    Episode ep;
    ep.state_index = state;
    const bool ok = record(task, initial_state(suite, t, state), o.image_size,
                           hash_seed(suite.name, o.seed, static_cast<uint64_t>(t * 100000 + state)),
                           o.expert_noise < 0 ? 0.05f : o.expert_noise, &ep);
    ++state;
    if (!ok) {
      if (++out.failures > 5 * o.demos_per_task + 10)
        throw std::runtime_error("sim collect: the expert keeps failing on task " + task.name);
      continue;
    }
    write_demo(data, out.demos, ep, o.image_size);
    auto segs = segments(ep.skill);
    corrupt(segs, static_cast<int>(labels.size()), o.corrupt_labels, o.shift_boundaries, noise_rng);
    out.annotations[stem + "/demo_" + std::to_string(out.demos)] =
        annotation(segs, labels, kControlFreq);
    out.steps += ep.length;
    ++out.demos;
    report_progress(progress_fd);
  }
  number_attr(data, "total", static_cast<double>(out.steps));
  close_group(data, "data");
  finish_file(f, out.file);
  file.commit();
  return out;
}

}  // namespace

CollectResult collect(const CollectOptions& opts) {
  if (opts.robot == "bimanual") return collect_bimanual(opts);
  if (opts.robot != "single")
    throw std::runtime_error("sim collect: unknown robot '" + opts.robot + "' (single, bimanual)");
  CollectOptions o = opts;
  if (o.suite.empty()) o.suite = default_suite(o.robot);
  const auto t0 = std::chrono::steady_clock::now();
  const Suite suite = make_suite(o.suite);
  check_options(o);
  std::vector<int> tasks = o.tasks;
  if (tasks.empty())
    for (size_t t = 0; t < suite.tasks.size(); ++t) tasks.push_back(static_cast<int>(t));
  for (int t : tasks)
    if (t < 0 || t >= static_cast<int>(suite.tasks.size()))
      throw std::runtime_error("sim collect: task index " + std::to_string(t) + " out of range");
  CollectResult res;
  json annotations = json::object();
  run_workers(
      o, tasks, static_cast<int>(tasks.size()) * o.demos_per_task,
      [&](int t, int fd) {
        const TaskOutput r = collect_task(suite, t, o, fd);
        return json{{"annotations", r.annotations},
                    {"demos", r.demos},
                    {"failures", r.failures},
                    {"steps", r.steps},
                    {"files", json::array({r.file})}};
      },
      &res, &annotations);
  write_suite_lists(o.out_dir, annotations, suite, tasks);
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace smodp::sim
