// `smodp sim collect --robot bimanual`: scripted demonstrations of the bimanual suite in ALOHA's
// layout, one HDF5 file per episode in a folder per task.
#include <hdf5.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "collect_common.h"
#include "sim_random.h"
#include "smodp/models/atomic_file.h"
#include "smodp/sim/bimanual_env.h"
#include "smodp/sim/bimanual_expert.h"
#include "smodp/sim/collect.h"

namespace smodp::sim {
namespace {

using nlohmann::json;
using namespace collect_io;

struct BimanualEpisode {
  int length = 0;
  int state_index = 0;
  std::vector<uint8_t> images[4];
  std::vector<double> qpos, qvel, action;
  std::vector<int> skill;
};

// Runs the expert from one state; true if the episode ended in success. The renderer is made
// here, in the worker process that records.
bool record(const BimanualTask& task, const BimanualState& init, int image_size, uint64_t seed,
            float noise, BimanualEpisode* ep) {
  BimanualEnv env(task, image_size);
  env.reset(init);
  BimanualExpert expert(task, seed, noise);
  BimanualObservation o;
  float a[kBimanualDim], run[kBimanualDim];
  while (!env.done()) {
    env.observe(&o);
    expert.act(env, a, run);
    for (int c = 0; c < 4; ++c)
      ep->images[c].insert(ep->images[c].end(), o.images[c].begin(), o.images[c].end());
    ep->qpos.insert(ep->qpos.end(), o.qpos, o.qpos + kBimanualDim);
    ep->qvel.insert(ep->qvel.end(), o.qvel, o.qvel + kBimanualDim);
    ep->action.insert(ep->action.end(), a, a + kBimanualDim);
    ep->skill.push_back(expert.skill());
    env.step(run);
  }
  ep->length = static_cast<int>(ep->skill.size());
  return env.success();
}

// One episode file as ALOHA's recorder writes it, plus the instruction and the expert's skills.
void write_episode(const std::string& path, const BimanualTask& task, const BimanualEpisode& ep,
                   int S) {
  models::AtomicFile file(path);  // never a truncated file under the final name
  const hid_t f = create_file(file.temp_path());
  string_attr(f, "language_instruction", task.instruction);
  string_attr(f, "task", task.name);
  string_attr(f, "skills", json(task.skill_labels()).dump());
  number_attr(f, "control_freq", kBimanualControlFreq);
  number_attr(f, "init_state_index", ep.state_index);
  number_attr(f, "sim", 1);
  const hsize_t T = static_cast<hsize_t>(ep.length), s = static_cast<hsize_t>(S);
  const hsize_t D = kBimanualDim;
  const hid_t obs = H5Gcreate2(f, "observations", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  const hid_t images = H5Gcreate2(obs, "images", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  for (int c = 0; c < 4; ++c)
    dataset(images, kBimanualCameras[c], H5T_STD_U8LE, H5T_NATIVE_UINT8, {T, s, s, 3},
            ep.images[c].data(), true);
  dataset(obs, "qpos", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {T, D}, ep.qpos.data(), false);
  dataset(obs, "qvel", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {T, D}, ep.qvel.data(), false);
  dataset(f, "action", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {T, D}, ep.action.data(), false);
  dataset(f, "skill_index", H5T_STD_I32LE, H5T_NATIVE_INT, {T}, ep.skill.data(), false);
  close_group(images, "observations/images"), close_group(obs, "observations");
  finish_file(f, path);
  file.commit();
}

json collect_bimanual_task(const BimanualSuite& suite, int t, const CollectOptions& o, float noise,
                           int progress_fd) {
  const BimanualTask& task = suite.tasks[t];
  const std::string dir = o.out_dir + "/" + task.name;
  std::filesystem::create_directories(dir);
  const auto labels = task.skill_labels();
  Rng noise_rng(hash_seed("corrupt", o.seed, static_cast<uint64_t>(t)));
  json annotations = json::object(), files = json::array();
  int demos = 0, failures = 0;
  int64_t steps = 0;
  int state = kInitialStatesPerTask;  // training states never overlap the evaluation states
  while (demos < o.demos_per_task) {
    BimanualEpisode ep;
    ep.state_index = state;
    const uint64_t seed = hash_seed(suite.name, o.seed, static_cast<uint64_t>(t * 100000 + state));
    const bool ok =
        record(task, bimanual_initial_state(suite, t, state), o.image_size, seed, noise, &ep);
    ++state;
    if (!ok) {
      if (++failures > 5 * o.demos_per_task + 10)
        throw std::runtime_error("sim collect: the expert keeps failing on task " + task.name);
      continue;
    }
    const std::string name = "episode_" + std::to_string(demos);
    write_episode(dir + "/" + name + ".hdf5", task, ep, o.image_size);
    files.push_back(dir + "/" + name + ".hdf5");
    auto segs = segments(ep.skill);
    corrupt(segs, static_cast<int>(labels.size()), o.corrupt_labels, o.shift_boundaries, noise_rng);
    annotations[task.name + "/" + name] = annotation(segs, labels, kBimanualControlFreq);
    steps += ep.length;
    ++demos;
    report_progress(progress_fd);
  }
  return json{{"annotations", annotations},
              {"demos", demos},
              {"failures", failures},
              {"steps", steps},
              {"files", files}};
}

}  // namespace

CollectResult collect_bimanual(const CollectOptions& opts) {
  CollectOptions o = opts;
  if (o.suite.empty()) o.suite = default_suite("bimanual");
  const auto t0 = std::chrono::steady_clock::now();
  const BimanualSuite suite = make_bimanual_suite(o.suite);
  check_options(o);
  const float noise = o.expert_noise < 0 ? 0.004f : o.expert_noise;
  std::vector<int> tasks = o.tasks;
  if (tasks.empty())
    for (size_t t = 0; t < suite.tasks.size(); ++t) tasks.push_back(static_cast<int>(t));
  for (int t : tasks)
    if (t < 0 || t >= static_cast<int>(suite.tasks.size()))
      throw std::runtime_error("sim collect: task index " + std::to_string(t) +
                               " out of range (the bimanual suite has " +
                               std::to_string(suite.tasks.size()) + " tasks)");
  CollectResult res;
  json annotations = json::object();
  run_workers(
      o, tasks, static_cast<int>(tasks.size()) * o.demos_per_task,
      [&](int t, int fd) { return collect_bimanual_task(suite, t, o, noise, fd); }, &res,
      &annotations);
  write_suite_lists(o.out_dir, annotations, suite, tasks);
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace smodp::sim
