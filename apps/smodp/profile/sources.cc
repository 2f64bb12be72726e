// Where profiled observations come from: HDF5 demonstrations with annotations, or closed-loop
// episodes of the simulated robot. Each needs its library in the build.
#include <algorithm>
#include <stdexcept>

#include "profile.h"

#if SMODP_PROFILE_HAVE_DATA
#include "smodp/trainer/annotations.h"
#include "smodp/trainer/data.h"
#endif
#if SMODP_PROFILE_HAVE_SIM
#include "smodp/models/text_encoder.h"
#include "smodp/sim/env.h"
#include "smodp/sim/skill_from_state.h"
#include "smodp/sim/tasks.h"
#endif

namespace smodp::profile {

#if SMODP_PROFILE_HAVE_DATA
void run_demos(Session& s, const std::string& data, const std::string& annotations, int every,
               int limit) {
  const auto& cfg = s.config();
  const auto demos =
      trainer::read_demos(trainer::expand_data_paths({data}), trainer::DataOptions(), &cfg);
  const auto ann = trainer::AnnotationSet::load(annotations);
  std::vector<const uint8_t*> images(static_cast<size_t>(cfg.n_views) * cfg.n_frames);
  int done = 0;
  for (const auto& d : demos) {
    const auto* a = ann.find(d.file_stem, d.instruction, d.name);
    if (!a) throw std::runtime_error(d.where() + ": no annotation");
    const auto segs = trainer::to_segments(*a, d.length, d.control_freq, d.where());
    const int task = s.find_task(d.instruction);
    if (task < 0) throw std::runtime_error("the model has no task '" + d.instruction + "'");
    for (int t = 0; t < d.length; t += std::max(1, every)) {
      if (limit > 0 && done >= limit) return;
      for (int v = 0; v < cfg.n_views; ++v)
        for (int f = 0; f < cfg.n_frames; ++f)
          images[v * cfg.n_frames + f] = d.image(v, std::max(0, t - (cfg.n_frames - 1 - f)));
      runtime::Observation obs;
      obs.images = images.data();
      obs.image_count = static_cast<int>(images.size());
      obs.image_width = obs.image_height = cfg.image_size;
      obs.proprio = d.proprio.data() + static_cast<size_t>(t) * d.proprio_dim;
      obs.proprio_dim = d.proprio_dim;
      std::string truth;
      for (const auto& sg : segs)
        if (t >= sg.start && t < sg.end) truth = sg.label;
      s.act(obs, runtime::Goal::task(task), static_cast<uint64_t>(t), "demo " + d.key(), t, truth);
      ++done;
    }
  }
}
#else
void run_demos(Session&, const std::string&, const std::string&, int, int) {
  throw std::runtime_error("--data needs the trainer's HDF5 reader, which this build leaves out");
}
#endif

#if SMODP_PROFILE_HAVE_SIM
void run_sim(Session& s, const std::string& suite_name, int episodes, int limit, uint64_t seed) {
  const auto& cfg = s.config();
  if (cfg.action_dim != 7 || cfg.proprio_dim != 9 || cfg.n_views != 2)
    throw std::runtime_error(
        "--sim needs a policy for the simulated robot (7 actions, 9 proprio, "
        "2 views)");
  const sim::Suite suite = sim::make_suite(suite_name);
  if (episodes < 1 || episodes > sim::kInitialStatesPerTask)
    throw std::runtime_error("--episodes must be in [1, 50]");
  const int S = cfg.image_size, F = cfg.n_frames, n_exec = cfg.n_exec;
  const size_t frame = static_cast<size_t>(S) * S * 3;
  int done = 0;
  for (int e = 0; e < episodes; ++e)
    for (size_t ti = 0; ti < suite.tasks.size(); ++ti) {
      const sim::Task& task = suite.tasks[ti];
      const auto labels = task.skill_labels();
      int task_index = s.find_task(task.name);
      if (task_index < 0) task_index = s.find_task(task.instruction);
      std::vector<float> goal_vec;
      runtime::Goal goal = runtime::Goal::task(task_index);
      if (task_index < 0) {
        goal_vec = models::lexical_embedding(task.instruction, cfg.text_dim);
        goal = runtime::Goal::raw(goal_vec.data(), cfg.text_dim);
      }
      sim::SimEnv env(task, S);
      env.reset(sim::initial_state(suite, static_cast<int>(ti), e));
      const sim::SkillFromState labeller(task, env);
      std::vector<std::vector<uint8_t>> history(2 * F, std::vector<uint8_t>(frame));
      std::vector<const uint8_t*> images(2 * F);
      std::vector<float> chunk(static_cast<size_t>(cfg.horizon) * cfg.action_dim);
      sim::Observation ob;
      float proprio[9];
      int in_chunk = n_exec, k = 0;
      bool first = true;
      const std::string source = "episode " + task.name + "/" + std::to_string(e);
      while (!env.done()) {
        env.observe(&ob);
        for (int v = 0; v < 2; ++v) {
          const auto& img = v == 0 ? ob.agentview : ob.eye_in_hand;
          if (first) {
            for (int f = 0; f < F; ++f) history[v * F + f] = img;
          } else {
            for (int f = 0; f + 1 < F; ++f) history[v * F + f].swap(history[v * F + f + 1]);
            history[v * F + F - 1] = img;
          }
        }
        first = false;
        if (in_chunk >= n_exec) {
          if (limit > 0 && done >= limit) return;
          for (int i = 0; i < 2 * F; ++i) images[i] = history[i].data();
          std::copy(ob.joint_states, ob.joint_states + 7, proprio);
          std::copy(ob.gripper_states, ob.gripper_states + 2, proprio + 7);
          runtime::Observation obs;
          obs.images = images.data();
          obs.image_count = 2 * F;
          obs.image_width = obs.image_height = S;
          obs.proprio = proprio;
          obs.proprio_dim = 9;
          const int sk = labeller.skill(env);  // the skill this state calls for
          const std::string truth =
              sk >= 0 && sk < static_cast<int>(labels.size()) ? labels[sk] : "";
          const auto& r = s.act(obs, goal, seed * 1000003 + (ti << 20) + (e << 10) + k, source,
                                env.steps(), truth);
          std::copy(r.actions, r.actions + chunk.size(), chunk.begin());
          in_chunk = 0;
          ++k;
          ++done;
        }
        env.step(chunk.data() + static_cast<size_t>(in_chunk) * cfg.action_dim);
        ++in_chunk;
      }
    }
}
#else
void run_sim(Session&, const std::string&, int, int, uint64_t) {
  throw std::runtime_error("--sim needs the simulated robot, which this build leaves out");
}
#endif

}  // namespace smodp::profile
