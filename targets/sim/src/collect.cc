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
#include <set>
#include <stdexcept>

#include "progress_line.h"
#include "sim_random.h"
#include "smodp/models/atomic_file.h"
#include "smodp/sim/env.h"
#include "smodp/sim/expert.h"
#include "smodp/sim/tasks.h"

namespace smodp::sim {
namespace {

using nlohmann::json;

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

// HDF5 helpers; every call is checked so a full disk gives a clear error, not a broken file.
void check(herr_t e, const std::string& what) {
  if (e < 0) throw std::runtime_error("sim collect: HDF5 error writing " + what);
}

void string_attr(hid_t obj, const char* name, const std::string& value) {
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, value.size() + 1);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  check(H5Awrite(attr, type, value.c_str()), name);
  H5Aclose(attr), H5Sclose(space), H5Tclose(type);
}

void number_attr(hid_t obj, const char* name, double value) {
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate2(obj, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT);
  check(H5Awrite(attr, H5T_NATIVE_DOUBLE, &value), name);
  H5Aclose(attr), H5Sclose(space);
}

void dataset(hid_t parent, const char* name, hid_t file_type, hid_t mem_type,
             const std::vector<hsize_t>& dims, const void* data, bool compress) {
  const hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t plist = H5Pcreate(H5P_DATASET_CREATE);
  if (compress && dims[0] > 0) {
    std::vector<hsize_t> chunk = dims;
    chunk[0] = 1;  // one frame per chunk: random access for training
    H5Pset_chunk(plist, static_cast<int>(chunk.size()), chunk.data());
    H5Pset_deflate(plist, 4);
  }
  const hid_t ds = H5Dcreate2(parent, name, file_type, space, H5P_DEFAULT, plist, H5P_DEFAULT);
  if (ds < 0) throw std::runtime_error(std::string("sim collect: cannot create dataset ") + name);
  check(H5Dwrite(ds, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), name);
  H5Dclose(ds), H5Pclose(plist), H5Sclose(space);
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
  H5Gclose(obs), H5Gclose(g);
}

// Skill segments of an episode: runs of equal skill index, as [start, end) steps.
struct Segment {
  int skill, start, end;
};
std::vector<Segment> segments(const std::vector<int>& skill) {
  std::vector<Segment> out;
  for (int t = 0; t < static_cast<int>(skill.size()); ++t) {
    if (out.empty() || out.back().skill != skill[t])
      out.push_back({skill[t], t, t + 1});
    else
      out.back().end = t + 1;
  }
  return out;
}

json annotation(const std::vector<Segment>& segs, const std::vector<std::string>& labels) {
  json details = json::array();
  for (size_t i = 0; i < segs.size(); ++i)
    details.push_back(
        {{"skill_number", i + 1},
         {"temporal_boundary", {segs[i].start / kControlFreq, segs[i].end / kControlFreq}},
         {"description", labels[segs[i].skill]}});
  return {{"task_skill_count", segs.size()}, {"skill_details", details}};
}

// The label-noise study: other labels for a share of segments, shifted inner boundaries.
void corrupt(std::vector<Segment>& segs, int n_labels, double p_label, double p_shift, Rng& rng) {
  for (auto& s : segs)
    if (n_labels > 1 && rng.unit() < p_label) {
      int other = static_cast<int>(rng.below(n_labels - 1));
      s.skill = other >= s.skill ? other + 1 : other;
    }
  for (size_t i = 1; i < segs.size(); ++i)
    if (rng.unit() < p_shift) {
      const int shift = static_cast<int>(rng.below(21)) - 10;
      const int b = std::clamp(segs[i].start + shift, segs[i - 1].start + 1, segs[i].end - 1);
      segs[i - 1].end = segs[i].start = b;
    }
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
  const hid_t f = H5Fcreate(file.temp_path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (f < 0) throw std::runtime_error("sim collect: cannot create " + file.temp_path());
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
                           o.expert_noise, &ep);
    ++state;
    if (!ok) {
      if (++out.failures > 5 * o.demos_per_task + 10)
        throw std::runtime_error("sim collect: the expert keeps failing on task " + task.name);
      continue;
    }
    write_demo(data, out.demos, ep, o.image_size);
    auto segs = segments(ep.skill);
    corrupt(segs, static_cast<int>(labels.size()), o.corrupt_labels, o.shift_boundaries, noise_rng);
    out.annotations[stem + "/demo_" + std::to_string(out.demos)] = annotation(segs, labels);
    out.steps += ep.length;
    ++out.demos;
    if (progress_fd >= 0) {
      const char c = 1;
      if (::write(progress_fd, &c, 1) != 1) {
      }
    }
  }
  number_attr(data, "total", static_cast<double>(out.steps));
  H5Gclose(data);
  if (H5Fclose(f) < 0) throw std::runtime_error("sim collect: cannot finish " + out.file);
  file.commit();
  return out;
}

void write_text(const std::string& path, const std::string& text) {
  models::write_file_atomic(path, text + "\n");
}

}  // namespace

CollectResult collect(const CollectOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  const Suite suite = make_suite(o.suite);
  if (o.out_dir.empty()) throw std::runtime_error("sim collect: no output directory");
  if (o.demos_per_task <= 0) throw std::runtime_error("sim collect: --demos must be positive");
  if (o.image_size < 16 || o.image_size > 512)
    throw std::runtime_error("sim collect: --image-size must be in [16, 512]");
  std::error_code mkdir_error;
  std::filesystem::create_directories(o.out_dir, mkdir_error);
  if (mkdir_error)
    throw std::runtime_error("sim collect: cannot create " + o.out_dir + ": " +
                             mkdir_error.message());
  std::vector<int> tasks = o.tasks;
  if (tasks.empty())
    for (size_t t = 0; t < suite.tasks.size(); ++t) tasks.push_back(static_cast<int>(t));
  for (int t : tasks)
    if (t < 0 || t >= static_cast<int>(suite.tasks.size()))
      throw std::runtime_error("sim collect: task index " + std::to_string(t) + " out of range");
  int workers = o.workers > 0 ? o.workers : static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN));
  workers = std::max(1, std::min(workers, static_cast<int>(tasks.size())));

  // Worker processes (HDF5 is not thread-safe; OSMesa contexts are per process too). Each
  // writes its tasks' files and a JSON of their annotations; a pipe carries progress.
  int pipe_fd[2];
  if (::pipe(pipe_fd) != 0) throw std::runtime_error("sim collect: pipe failed");
  std::vector<pid_t> pids;
  for (int w = 0; w < workers; ++w) {
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error("sim collect: fork failed");
    if (pid == 0) {
      ::close(pipe_fd[0]);
      int rc = 0;
      try {
        json part = json::object();
        for (size_t i = w; i < tasks.size(); i += workers) {
          const TaskOutput r = collect_task(suite, tasks[i], o, pipe_fd[1]);
          part[std::to_string(tasks[i])] = {{"annotations", r.annotations},
                                            {"demos", r.demos},
                                            {"failures", r.failures},
                                            {"steps", r.steps},
                                            {"file", r.file}};
        }
        write_text(o.out_dir + "/.collect_part_" + std::to_string(w) + ".json", part.dump());
      } catch (const std::exception& e) {
        std::fprintf(stderr, "\n%s\n", e.what());
        rc = 1;
      }
      ::close(pipe_fd[1]);
      ::_exit(rc);
    }
    pids.push_back(pid);
  }
  ::close(pipe_fd[1]);
  const int total = static_cast<int>(tasks.size()) * o.demos_per_task;
  int done = 0;
  char buf[64];
  ssize_t n;
  ProgressLine progress(o.progress, total);
  while ((n = ::read(pipe_fd[0], buf, sizeof(buf))) > 0) {
    for (ssize_t i = 0; i < n; ++i) {
      ++done;
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const int w = 30, filled = total ? w * done / total : w;
      progress.update(done, "sim collect %s: [%s%s] %d/%d demos  %.0f s", o.suite.c_str(),
                      std::string(filled, '#').c_str(), std::string(w - filled, '.').c_str(), done,
                      total, s);
    }
  }
  ::close(pipe_fd[0]);
  bool failed = false;
  for (pid_t p : pids) {
    int status = 0;
    ::waitpid(p, &status, 0);
    failed = failed || !WIFEXITED(status) || WEXITSTATUS(status) != 0;
  }
  progress.finish();
  if (failed) throw std::runtime_error("sim collect: a worker failed (see above)");

  CollectResult res;
  json annotations = json::object();
  json task_list = json::array();
  std::set<std::string> skills;
  for (int w = 0; w < workers; ++w) {
    const std::string p = o.out_dir + "/.collect_part_" + std::to_string(w) + ".json";
    std::ifstream f(p);
    const json part = json::parse(f);
    std::remove(p.c_str());
    for (auto it = part.begin(); it != part.end(); ++it) {
      for (auto a = it.value()["annotations"].begin(); a != it.value()["annotations"].end(); ++a)
        annotations[a.key()] = a.value();
      res.demos += it.value()["demos"].get<int>();
      res.expert_failures += it.value()["failures"].get<int>();
      res.steps += it.value()["steps"].get<int64_t>();
      res.files.push_back(it.value()["file"].get<std::string>());
    }
  }
  std::sort(res.files.begin(), res.files.end());
  for (int t : tasks) {
    const Task& task = suite.tasks[t];
    task_list.push_back({{"name", task.name}, {"instruction", task.instruction}});
    for (const auto& l : task.skill_labels()) skills.insert(l);
  }
  write_text(o.out_dir + "/annotations.json", annotations.dump(1));
  write_text(o.out_dir + "/tasks.json", task_list.dump(1));
  write_text(o.out_dir + "/skills.json",
             json(std::vector<std::string>(skills.begin(), skills.end())).dump(1));
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace smodp::sim
