// The skill a simulated state calls for, read from the world alone: which goal is next, whether
// its object is lifted, where the hand is. Closed-loop profiling labels a policy's chunks with
// it. The scripted expert's own phase cannot serve: it advances only when the arm reaches the
// expert's own waypoints (within millimetres and a few hundredths of a radian), so when a policy
// drives the arm it stays at "approach" for the whole episode.
#pragma once

#include <array>
#include <vector>

#include "smodp/sim/env.h"

namespace smodp::sim {

class SkillFromState {
 public:
  // Remembers every object's resting position; construct right after env.reset().
  SkillFromState(const Task& task, const SimEnv& env);
  // Index into task.skill_labels(): 4 * goal + (0 approach, 1 pick up, 2 move to, 3 place).
  int skill(const SimEnv& env) const;

 private:
  bool retreating_from(const SimEnv& env, int goal) const;

  const Task& task_;
  std::vector<std::array<double, 3>> rest_;  // every object's resting position
};

}  // namespace smodp::sim
