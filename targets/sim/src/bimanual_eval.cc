// `smodp eval --robot bimanual`: a 14-D policy on the bimanual robot, fed its four cameras in
// the trainer's default ALOHA view order and qpos as proprio.
#include <algorithm>
#include <chrono>
#include <stdexcept>

#include "eval_internal.h"
#include "sim_random.h"
#include "smodp/models/text_encoder.h"
#include "smodp/sim/bimanual_env.h"

namespace smodp::sim {
namespace {

using Clock = std::chrono::steady_clock;

// The policy's conditioning: the task's row in the model's table (by name, then by
// instruction), else the built-in encoder's embedding of the instruction.
runtime::Goal goal_of(sdk::PolicyRunner& runner, const BimanualTask& task,
                      std::vector<float>* raw) {
  int index = runner.find_task(task.name);
  if (index < 0) index = runner.find_task(task.instruction);
  if (index >= 0) return runtime::Goal::task(index);
  *raw = models::lexical_embedding(task.instruction, runner.config().text_dim);
  return runtime::Goal::raw(raw->data(), runner.config().text_dim);
}

class BimanualRunner : public EpisodeRunner {
 public:
  explicit BimanualRunner(const std::string& suite) : suite_(make_bimanual_suite(suite)) {}

  EpisodeOutcome run(sdk::PolicyRunner& runner, int t, int e, const EvalOptions& o,
                     SheetStrip* strip) override {
    const auto& cfg = runner.config();
    if (t != env_task_) {
      env_ = std::make_unique<BimanualEnv>(suite_.tasks[t], cfg.image_size);
      env_task_ = t;
    }
    BimanualEnv& env = *env_;
    std::vector<float> raw;
    const runtime::Goal goal = goal_of(runner, suite_.tasks[t], &raw);
    const int n_exec = o.n_exec > 0 ? std::min(o.n_exec, cfg.horizon) : cfg.n_exec;
    const int S = cfg.image_size, F = cfg.n_frames;
    // history[view * F + frame], oldest frame first; the first frame fills the history.
    std::vector<std::vector<uint8_t>> history(4 * F);
    std::vector<const uint8_t*> images(4 * F);
    std::vector<float> chunk(static_cast<size_t>(cfg.horizon) * kBimanualDim);
    BimanualObservation ob;
    EpisodeOutcome out;
    env.reset(bimanual_initial_state(suite_, t, e));
    int in_chunk = n_exec, chunk_index = 0;
    bool reached = false;
    std::string skill;
    while (!env.done()) {
      env.observe(&ob);
      for (int v = 0; v < 4; ++v) {
        if (env.steps() == 0) {
          for (int f = 0; f < F; ++f) history[v * F + f] = ob.images[v];
        } else {
          for (int f = 0; f + 1 < F; ++f) history[v * F + f].swap(history[v * F + f + 1]);
          history[v * F + F - 1] = ob.images[v];
        }
      }
      if (in_chunk >= n_exec) {
        for (int i = 0; i < 4 * F; ++i) images[i] = history[i].data();
        runtime::Observation obs;
        obs.images = images.data();
        obs.image_count = 4 * F;
        obs.image_width = obs.image_height = S;
        obs.proprio = ob.qpos;
        obs.proprio_dim = kBimanualDim;
        runtime::ActResult res;
        const uint64_t seed =
            hash_seed("eval_bimanual", o.seed, static_cast<uint64_t>(t) << 32 | e) + chunk_index;
        const auto t0 = Clock::now();
        const runtime::Status s = runner.act(obs, goal, seed, &res);
        out.act_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        if (!s.ok())
          throw std::runtime_error(std::string("policy error: ") + runtime::to_string(s.code) +
                                   ": " + s.message);
        std::copy(res.actions, res.actions + chunk.size(), chunk.begin());
        skill = res.skill_label ? res.skill_label : "";
        in_chunk = 0;
        ++chunk_index;
      }
      if (strip) strip->add(ob.images[0], ob.images[1], S, env.steps(), skill);
      env.step(chunk.data() + static_cast<size_t>(in_chunk) * kBimanualDim);
      ++in_chunk;
      reached = reached || env.goal_satisfied();
    }
    out.goals_reached = reached ? 1 : 0;
    out.success = env.success();
    out.unstable = env.unstable();
    out.steps = env.steps();
    if (strip) strip->finish(out.success);
    return out;
  }

 private:
  BimanualSuite suite_;
  std::unique_ptr<BimanualEnv> env_;
  int env_task_ = -1;
};

}  // namespace

std::vector<EvalTaskInfo> bimanual_eval_tasks(const std::string& suite) {
  std::vector<EvalTaskInfo> out;
  for (const auto& t : make_bimanual_suite(suite).tasks) out.push_back({t.name, t.instruction, 1});
  return out;
}

std::unique_ptr<EpisodeRunner> make_bimanual_runner(const std::string& suite) {
  return std::make_unique<BimanualRunner>(suite);
}

void check_bimanual_model(const models::ModelConfig& c, const std::string& path) {
  auto need = [&](bool ok, const std::string& what, int got) {
    if (!ok)
      throw std::runtime_error(path + ": not a policy for the bimanual robot: " + what +
                               ", the model has " + std::to_string(got));
  };
  need(c.action_dim == kBimanualDim,
       "action_dim must be 14 (per arm 6 joint targets and the gripper, left arm first)",
       c.action_dim);
  need(c.proprio_dim == kBimanualDim, "proprio_dim must be 14 (qpos: per arm 6 joints, gripper)",
       c.proprio_dim);
  need(c.n_views == 4, "n_views must be 4 (cam_high, cam_low, cam_left_wrist, cam_right_wrist)",
       c.n_views);
}

}  // namespace smodp::sim
