#include "smodp/sim/eval.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "eval_internal.h"
#include "progress_line.h"
#include "sim_random.h"
#include "smodp/models/text_encoder.h"
#include "smodp/sdk/policy_runner.h"
#include "smodp/sim/env.h"
#include "smodp/sim/tasks.h"

namespace smodp::sim {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

struct Job {
  int task, episode;
};

void check_model(const models::ModelConfig& c, const std::string& path) {
  auto need = [&](bool ok, const std::string& what) {
    if (!ok) throw std::runtime_error(path + ": not a policy for the simulated robot: " + what);
  };
  const std::string hint = c.action_dim == 14 ? " (a 14-D policy is one for --robot bimanual)" : "";
  need(c.action_dim == 7,
       "action_dim must be 7, the model has " + std::to_string(c.action_dim) + hint);
  need(c.proprio_dim == 9, "proprio_dim must be 9 (hand pose 7 + fingers 2), the model has " +
                               std::to_string(c.proprio_dim));
  need(c.n_views == 2,
       "n_views must be 2 (agentview, eye_in_hand), the model has " + std::to_string(c.n_views));
}

EpisodeOutcome run_episode(sdk::PolicyRunner& runner, SimEnv& env, const Suite& suite, int t, int e,
                           const EvalOptions& o, SheetStrip* strip) {
  const auto& cfg = runner.config();
  const Task& task = suite.tasks[t];
  // What the policy is conditioned on: the whole task, or (goal by goal) each goal's one-goal
  // task. raw_goals keeps the embeddings a raw Goal points into.
  const int conditions = o.goal_by_goal ? static_cast<int>(task.goals.size()) : 1;
  std::vector<std::vector<float>> raw_goals(static_cast<size_t>(conditions));
  std::vector<runtime::Goal> goals(static_cast<size_t>(conditions));
  for (int c = 0; c < conditions; ++c) {
    const std::string name = o.goal_by_goal ? goal_name(task, c) : task.name;
    const std::string instruction = o.goal_by_goal ? goal_instruction(task, c) : task.instruction;
    int task_index = runner.find_task(name);
    if (task_index < 0) task_index = runner.find_task(instruction);
    if (task_index >= 0) {
      goals[c] = runtime::Goal::task(task_index);
    } else {  // not in the model's table: the built-in encoder's embedding of the instruction
      raw_goals[c] = models::lexical_embedding(instruction, cfg.text_dim);
      goals[c] = runtime::Goal::raw(raw_goals[c].data(), cfg.text_dim);
    }
  }
  const int n_exec = o.n_exec > 0 ? std::min(o.n_exec, cfg.horizon) : cfg.n_exec;
  const int S = cfg.image_size, F = cfg.n_frames;
  const size_t frame = static_cast<size_t>(S) * S * 3;
  // history[view][frame]: oldest first; at the start the first frame is repeated.
  std::vector<std::vector<uint8_t>> history(2 * F, std::vector<uint8_t>(frame));
  std::vector<const uint8_t*> images(2 * F);
  std::vector<float> chunk(static_cast<size_t>(cfg.horizon) * cfg.action_dim);
  float proprio[9];
  Observation ob;
  EpisodeOutcome out;
  env.reset(initial_state(suite, t, e));
  int in_chunk = n_exec, chunk_index = 0;
  bool first = true;
  std::string skill;
  std::vector<bool> reached(task.goals.size(), false);
  int current = 0;  // the condition of the chunks being executed
  while (!env.done()) {
    if (o.goal_by_goal) {
      // The first goal not satisfied now (an object knocked off its receptacle is put back
      // first); a change of goal discards the rest of the chunk.
      int next = 0;
      while (next + 1 < conditions && env.goal_satisfied(next)) ++next;
      if (next != current) in_chunk = n_exec;
      current = next;
    }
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
      for (int i = 0; i < 2 * F; ++i) images[i] = history[i].data();
      std::copy(ob.joint_states, ob.joint_states + 7, proprio);
      std::copy(ob.gripper_states, ob.gripper_states + 2, proprio + 7);
      runtime::Observation obs;
      obs.images = images.data();
      obs.image_count = 2 * F;
      obs.image_width = obs.image_height = S;
      obs.proprio = proprio;
      obs.proprio_dim = 9;
      runtime::ActResult res;
      const uint64_t seed =
          hash_seed("eval", o.seed, static_cast<uint64_t>(t) << 32 | e) + chunk_index;
      const auto t0 = Clock::now();
      const runtime::Status s = runner.act(obs, goals[current], seed, &res);
      out.act_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      if (!s.ok())
        throw std::runtime_error(std::string("policy error: ") + runtime::to_string(s.code) + ": " +
                                 s.message);
      std::copy(res.actions, res.actions + chunk.size(), chunk.begin());
      skill = res.skill_label ? res.skill_label : "";
      in_chunk = 0;
      ++chunk_index;
    }
    if (strip) strip->add(ob.agentview, ob.eye_in_hand, S, env.steps(), skill);
    env.step(chunk.data() + static_cast<size_t>(in_chunk) * cfg.action_dim);
    ++in_chunk;
    for (size_t g = 0; g < reached.size(); ++g)
      reached[g] = reached[g] || env.goal_satisfied(static_cast<int>(g));
  }
  out.goals_reached = static_cast<int>(std::count(reached.begin(), reached.end(), true));
  out.success = env.success();
  out.unstable = env.unstable();
  out.steps = env.steps();
  if (strip) strip->finish(out.success);
  return out;
}

// The single arm's episodes, keeping the environment of the last task.
class SingleRunner : public EpisodeRunner {
 public:
  explicit SingleRunner(const Suite& suite) : suite_(suite) {}
  EpisodeOutcome run(sdk::PolicyRunner& runner, int t, int e, const EvalOptions& o,
                     SheetStrip* strip) override {
    if (t != env_task_) {
      env_ = std::make_unique<SimEnv>(suite_.tasks[t], runner.config().image_size);
      env_task_ = t;
    }
    return run_episode(runner, *env_, suite_, t, e, o, strip);
  }

 private:
  const Suite& suite_;
  std::unique_ptr<SimEnv> env_;
  int env_task_ = -1;
};

}  // namespace

std::string EvalResult::to_json() const {
  // Ordered, so success_rate comes first for anyone reading the file by eye or by head.
  nlohmann::ordered_json j;
  j["success_rate"] = success_rate;
  j["episodes"] = episodes;
  j["successes"] = successes;
  j["unstable_episodes"] = unstable_episodes;
  j["initial_states"] = training_states ? "training" : "evaluation";
  j["conditioning"] = goal_by_goal ? "goal_by_goal" : "instruction";
  j["robot"] = robot;
  j["seconds"] = seconds;
  j["chunks"] = chunks;
  j["act_ms_median"] = act_ms_median;
  j["goals"] = goals;
  j["goals_reached"] = goals_reached;
  nlohmann::ordered_json ts = nlohmann::ordered_json::array();
  for (const auto& t : tasks) {
    nlohmann::ordered_json e;
    e["name"] = t.name;
    e["instruction"] = t.instruction;
    e["success_rate"] = t.episodes ? static_cast<double>(t.successes) / t.episodes : 0.0;
    e["episodes"] = t.episodes;
    e["successes"] = t.successes;
    e["mean_steps"] = t.mean_steps;
    e["goals_per_episode"] = t.goals_per_episode;
    e["goals_reached"] = t.goals_reached;
    ts.push_back(e);
  }
  j["tasks"] = ts;
  return j.dump(2);
}

namespace {

// What evaluate() decided before any worker starts: the robot, its tasks, the episodes to run
// and the runner options.
struct EvalPlan {
  bool bimanual = false;
  Suite suite;  // the single arm's
  std::vector<EvalTaskInfo> infos;
  std::vector<int> tasks;
  std::vector<Job> jobs;
  sdk::RunnerOptions ro;
  std::string sheet_dir;
};

std::vector<EvalTaskInfo> task_infos(const EvalOptions& o, EvalPlan* p) {
  if (p->bimanual) return bimanual_eval_tasks(o.suite);
  p->suite = make_suite(o.suite);
  std::vector<EvalTaskInfo> infos;
  for (const auto& t : p->suite.tasks)
    infos.push_back({t.name, t.instruction, static_cast<int>(t.goals.size())});
  return infos;
}

// Checks every option and the model (in this process, so a bad one fails early).
EvalPlan plan_eval(const EvalOptions& o) {
  EvalPlan p;
  p.bimanual = o.robot == "bimanual";
  if (!p.bimanual && o.robot != "single")
    throw std::runtime_error("eval: unknown robot '" + o.robot + "' (single, bimanual)");
  if (p.bimanual && o.goal_by_goal)
    throw std::runtime_error("eval: --goal-by-goal is for the single arm's multi-goal tasks");
  p.infos = task_infos(o, &p);
  if (o.episodes <= 0 || o.episodes > kInitialStatesPerTask)
    throw std::runtime_error("eval: --episodes must be in [1, 50] (the fixed initial states)");
  p.tasks = o.tasks;
  if (p.tasks.empty())
    for (size_t t = 0; t < p.infos.size(); ++t) p.tasks.push_back(static_cast<int>(t));
  for (int t : p.tasks)
    if (t < 0 || t >= static_cast<int>(p.infos.size()))
      throw std::runtime_error("eval: task index " + std::to_string(t) + " out of range (" +
                               std::to_string(p.infos.size()) + " tasks)");
  p.ro.policy.fp32 = o.fp32;
  if (!runtime::parse_kernel_path(o.kernel.c_str(), &p.ro.policy.kernel))
    throw std::runtime_error("eval: unknown kernel '" + o.kernel + "'");
  std::unique_ptr<sdk::PolicyRunner> probe;
  if (const auto s = sdk::PolicyRunner::load(o.model, p.ro, &probe); !s.ok())
    throw std::runtime_error(s.message);
  if (p.bimanual)
    check_bimanual_model(probe->config(), o.model);
  else
    check_model(probe->config(), o.model);
  const int first_state = o.training_states ? kInitialStatesPerTask : 0;
  for (int e = 0; e < o.episodes; ++e)
    for (int t : p.tasks) p.jobs.push_back({t, first_state + e});
  p.sheet_dir = o.contact_sheet.empty() ? "" : o.contact_sheet + ".parts";
  if (!p.sheet_dir.empty()) {
    std::filesystem::remove_all(p.sheet_dir);
    std::filesystem::create_directories(p.sheet_dir);
  }
  return p;
}

// A worker process's life: its own policy (the model pages are shared) and environments
// (made after the fork, as their renderers must be), every workers-th job, one JSON line per
// finished episode into fd. Returns the exit status.
int run_worker(const EvalOptions& o, const EvalPlan& p, int w, int workers, int fd) {
  int rc = 0;
  try {
    std::unique_ptr<sdk::PolicyRunner> runner;
    if (const auto s = sdk::PolicyRunner::load(o.model, p.ro, &runner); !s.ok())
      throw std::runtime_error(s.message);
    std::unique_ptr<EpisodeRunner> episodes;
    if (p.bimanual)
      episodes = make_bimanual_runner(o.suite);
    else
      episodes = std::make_unique<SingleRunner>(p.suite);
    for (size_t j = w; j < p.jobs.size(); j += workers) {
      const Job& job = p.jobs[j];
      std::unique_ptr<SheetStrip> strip;
      if (!p.sheet_dir.empty() && static_cast<int>(j) < o.sheet_episodes)
        strip = std::make_unique<SheetStrip>(p.sheet_dir, static_cast<int>(j),
                                             p.infos[job.task].instruction);
      const auto r = episodes->run(*runner, job.task, job.episode, o, strip.get());
      const std::string line = json{{"task", job.task},
                                    {"episode", job.episode},
                                    {"success", r.success},
                                    {"unstable", r.unstable},
                                    {"steps", r.steps},
                                    {"act_ms", r.act_ms},
                                    {"goals_reached", r.goals_reached}}
                                   .dump() +
                               "\n";
      if (::write(fd, line.data(), line.size()) != static_cast<ssize_t>(line.size())) rc = 1;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "\neval worker: %s\n", e.what());
    rc = 1;
  }
  return rc;
}

// Reads the workers' episode lines until every worker has closed its end of the pipe.
void read_episodes(int fd, const EvalOptions& o, const EvalPlan& p, Clock::time_point t0,
                   std::vector<TaskResult>* per, std::vector<double>* act_ms, int* unstable) {
  std::string buf;
  char tmp[4096];
  ssize_t n;
  int done = 0;
  ProgressLine progress(o.progress, static_cast<int>(p.jobs.size()));
  while ((n = ::read(fd, tmp, sizeof(tmp))) > 0) {
    buf.append(tmp, static_cast<size_t>(n));
    size_t nl;
    while ((nl = buf.find('\n')) != std::string::npos) {
      const json j = json::parse(buf.substr(0, nl));
      buf.erase(0, nl + 1);
      TaskResult& tr = (*per)[j["task"].get<int>()];
      tr.episodes += 1;
      tr.successes += j["success"].get<bool>();
      *unstable += j["unstable"].get<bool>();
      tr.mean_steps += j["steps"].get<int>();
      tr.goals_reached += j["goals_reached"].get<int>();
      for (double x : j["act_ms"]) act_ms->push_back(x);
      ++done;
      const double s = std::chrono::duration<double>(Clock::now() - t0).count();
      int succ = 0;
      for (const auto& t : *per) succ += t.successes;
      progress.update(done, "eval %s: %d/%zu episodes, %d successes (%.0f%%)  %.0f s",
                      o.suite.c_str(), done, p.jobs.size(), succ, 100.0 * succ / done, s);
    }
  }
  progress.finish();
}

// The per-task sums into the report, in the order the tasks were asked for.
void summarise(const EvalPlan& p, const std::vector<TaskResult>& per, std::vector<double> act_ms,
               EvalResult* res) {
  for (int t : p.tasks) {
    TaskResult tr = per[t];
    tr.name = p.infos[t].name;
    tr.instruction = p.infos[t].instruction;
    tr.goals_per_episode = p.infos[t].goals;
    if (tr.episodes) tr.mean_steps /= tr.episodes;
    res->goals += tr.goals_per_episode * tr.episodes;
    res->goals_reached += tr.goals_reached;
    res->episodes += tr.episodes;
    res->successes += tr.successes;
    res->tasks.push_back(tr);
  }
  res->success_rate = res->episodes ? static_cast<double>(res->successes) / res->episodes : 0.0;
  res->chunks = static_cast<int64_t>(act_ms.size());
  if (!act_ms.empty()) {
    std::nth_element(act_ms.begin(), act_ms.begin() + act_ms.size() / 2, act_ms.end());
    res->act_ms_median = act_ms[act_ms.size() / 2];
  }
}

}  // namespace

EvalResult evaluate(const EvalOptions& o) {
  const auto t0 = Clock::now();
  const EvalPlan p = plan_eval(o);
  int workers = o.workers > 0 ? o.workers : static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN));
  workers = std::max(1, std::min<int>(workers, static_cast<int>(p.jobs.size())));
  int fds[2];
  if (::pipe(fds) != 0) throw std::runtime_error("eval: pipe failed");
  std::vector<pid_t> pids;
  for (int w = 0; w < workers; ++w) {
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error("eval: fork failed");
    if (pid == 0) {
      ::close(fds[0]);
      const int rc = run_worker(o, p, w, workers, fds[1]);
      ::close(fds[1]);
      ::_exit(rc);
    }
    pids.push_back(pid);
  }
  ::close(fds[1]);
  EvalResult res;
  res.training_states = o.training_states;
  res.goal_by_goal = o.goal_by_goal;
  res.robot = o.robot;
  std::vector<TaskResult> per(p.infos.size());
  std::vector<double> act_ms;
  read_episodes(fds[0], o, p, t0, &per, &act_ms, &res.unstable_episodes);
  ::close(fds[0]);
  bool failed = false;
  for (pid_t pid : pids) {
    int st = 0;
    ::waitpid(pid, &st, 0);
    failed = failed || !WIFEXITED(st) || WEXITSTATUS(st) != 0;
  }
  if (failed) throw std::runtime_error("eval: a worker failed (see above)");
  summarise(p, per, std::move(act_ms), &res);
  if (!p.sheet_dir.empty()) assemble_contact_sheet(p.sheet_dir, o.contact_sheet, o.sheet_episodes);
  res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return res;
}

}  // namespace smodp::sim
