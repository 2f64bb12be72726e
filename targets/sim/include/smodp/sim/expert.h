// The scripted expert: solves every task from privileged state, one skill at a time, and
// says which skill it is executing at every step (the ground-truth skill segments).
#pragma once

#include <cstdint>

#include "smodp/sim/env.h"

namespace smodp::sim {

class ScriptedExpert {
 public:
  // `noise` is the standard deviation of Gaussian noise added to the executed position
  // commands, for varied demonstrations; the seed makes it reproducible.
  ScriptedExpert(const Task& task, uint64_t seed, float noise = 0.05f);

  // The next action for the environment's current state. `command` is what the expert intends
  // (the label a demonstration records); `executed`, if given, is that command with the motion
  // noise added (what the collector sends, so demonstrations visit states slightly off the
  // expert's path and record how it comes back, without the noise itself in the labels).
  void act(const SimEnv& env, float command[7], float executed[7] = nullptr);
  // Index into task.skill_labels() of the skill the last act() executed.
  int skill() const { return last_skill_; }
  bool finished() const { return goal_ >= static_cast<int>(task_.goals.size()); }

 private:
  const Task& task_;
  uint64_t rng_;
  float noise_;
  int goal_ = 0;
  int phase_ = 0;  // 0 approach, 1 pick up, 2 move to, 3 place
  int stage_ = 0;  // sub-stage within the phase
  int wait_ = 0;   // steps spent in the current stage
  int last_skill_ = 0;
  double yaw_target_ = 0;
  double gauss();
};

}  // namespace smodp::sim
