// `smodp eval`: closed-loop success of a .smodp policy on a simulated suite, through the SDK's
// public API, with receding-horizon execution and parallel episodes.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace smodp::sim {

struct EvalOptions {
  std::string model;  // .smodp file
  // "single": the LIBERO-like gripper (7-D actions, 2 views); "bimanual": the two-arm robot
  // (14-D joint targets, 4 views in the order cam_high, cam_low, cam_left_wrist,
  // cam_right_wrist, qpos as proprio), whose suite is "bimanual".
  std::string robot = "single";
  std::string suite = "multi";
  int episodes = 10;  // per task, initial states 0 .. episodes-1 (at most 50)
  // Training states instead: states kInitialStatesPerTask + 0 .. episodes-1, the ones
  // `sim collect` records demonstrations from (memorisation against generalisation).
  bool training_states = false;
  std::vector<int> tasks;  // empty: every task
  int workers = 0;         // 0: one per core
  bool fp32 = false;       // require a float32 model (the verification path)
  std::string kernel = "auto";
  uint64_t seed = 0;  // chunk seeds derive from it, the task and the episode
  int n_exec = 0;     // actions executed per chunk; 0: the model's n_exec
  // Condition the policy on one goal at a time (the one-goal task of the first goal not yet
  // satisfied) instead of the whole instruction: how a task planner runs a `long` task with a
  // policy trained on one-goal tasks.
  bool goal_by_goal = false;
  std::string contact_sheet;  // PNG of a few episodes' frames with the predicted skill
  int sheet_episodes = 4;
  bool progress = true;
};

struct TaskResult {
  std::string name, instruction;
  int episodes = 0, successes = 0;
  double mean_steps = 0;
  // Goals (pick-and-place steps) per episode, and how many were satisfied at some step over
  // the task's episodes: the progress of episodes that do not finish (the `long` suite).
  int goals_per_episode = 0, goals_reached = 0;
};

struct EvalResult {
  double success_rate = 0;
  int episodes = 0, successes = 0;
  // Episodes ended early because the physics diverged (counted as failures).
  int unstable_episodes = 0;
  bool training_states = false;  // run from the demonstrations' states (EvalOptions)
  bool goal_by_goal = false;     // conditioned one goal at a time (EvalOptions)
  std::string robot = "single";  // EvalOptions
  std::vector<TaskResult> tasks;
  double seconds = 0;
  double act_ms_median = 0;  // policy latency per chunk, over all chunks
  int64_t chunks = 0;
  int goals = 0, goals_reached = 0;  // over all episodes (TaskResult)
  std::string to_json() const;
};

// Throws std::runtime_error with a clear message (missing model, mismatched config, ...).
EvalResult evaluate(const EvalOptions& opts);

}  // namespace smodp::sim
