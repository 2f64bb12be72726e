// What the evaluation's robots share: one episode's outcome, and the worker's episode runner
// for each robot (eval.cc for the single arm, bimanual_eval.cc for the bimanual robot).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "contact_sheet.h"
#include "smodp/models/config.h"
#include "smodp/sdk/policy_runner.h"
#include "smodp/sim/eval.h"

namespace smodp::sim {

struct EpisodeOutcome {
  bool success = false;
  bool unstable = false;
  int steps = 0;
  int goals_reached = 0;  // goals satisfied at some step, of the task's goals
  std::vector<double> act_ms;
};

// What the report says about a task of either robot's suite.
struct EvalTaskInfo {
  std::string name, instruction;
  int goals = 1;
};

// Runs episodes in one worker process; keeps the environment of the last task it ran.
class EpisodeRunner {
 public:
  virtual ~EpisodeRunner() = default;
  virtual EpisodeOutcome run(sdk::PolicyRunner& runner, int task, int episode, const EvalOptions& o,
                             SheetStrip* strip) = 0;
};

// The bimanual robot's suite for the report, its runner, and its check of a model's shapes
// (throws std::runtime_error saying what the robot expects).
std::vector<EvalTaskInfo> bimanual_eval_tasks(const std::string& suite);
std::unique_ptr<EpisodeRunner> make_bimanual_runner(const std::string& suite);
void check_bimanual_model(const models::ModelConfig& c, const std::string& path);

}  // namespace smodp::sim
