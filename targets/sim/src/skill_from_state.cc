#include "smodp/sim/skill_from_state.h"

#include <algorithm>
#include <cmath>

#include "expert_geometry.h"

namespace smodp::sim {
namespace {

constexpr double kLifted = 0.02;      // object centre above its resting height: in the hand
constexpr double kOverObject = 0.02;  // hand-object distance in x, y that starts a grasp
constexpr double kOverTarget = 0.03;  // hand-receptacle distance in x, y that starts a place

}  // namespace

SkillFromState::SkillFromState(const Task& task, const SimEnv& env) : task_(task) {
  for (size_t i = 0; i < task.objects.size(); ++i) {
    double p[3];
    env.object_position(static_cast<int>(i), p);
    rest_.push_back({p[0], p[1], p[2]});
  }
}

// The hand still low over a goal's receptacle, rising after the release: the end of its place.
bool SkillFromState::retreating_from(const SimEnv& env, int g) const {
  double hand[3], rec[3];
  env.hand_position(hand);
  env.receptacle_position(task_.goals[g].receptacle, rec);
  return std::hypot(hand[0] - rec[0], hand[1] - rec[1]) < kOverTarget &&
         hand[2] < geometry::kCarryHeight - 0.02;
}

int SkillFromState::skill(const SimEnv& env) const {
  const int n_goals = static_cast<int>(task_.goals.size());
  int g = 0;
  while (g < n_goals && env.goal_satisfied(g)) ++g;
  if (g == n_goals) return 4 * n_goals - 1;  // done: still the last place (release, retreat)
  if (g > 0 && retreating_from(env, g - 1)) return 4 * g - 1;
  const Goal& goal = task_.goals[g];
  const ObjectSpec& o = task_.objects[goal.object];
  const ReceptacleSpec& r = task_.receptacles[goal.receptacle];
  double hand[3], obj[3], rec[3];
  env.hand_position(hand);
  env.object_position(goal.object, obj);
  env.receptacle_position(goal.receptacle, rec);
  const double hand_to_rec = std::hypot(hand[0] - rec[0], hand[1] - rec[1]);
  const double obj_to_rec = std::hypot(obj[0] - rec[0], obj[1] - rec[1]);
  const double inner = r.kind == ReceptacleKind::kTray || r.kind == ReceptacleKind::kBasket
                           ? std::min(r.half[0], r.half[1])
                           : r.half[0];
  const auto& rest = rest_[goal.object];
  const bool lifted = obj[2] > rest[2] + kLifted;
  // Over the receptacle: lowering and releasing it, or resting there not yet counted.
  if ((lifted && hand_to_rec < kOverTarget) || (!lifted && obj_to_rec < inner)) return 4 * g + 3;
  // Lifted but still rising above where it rested: the end of the grasp.
  const bool above_rest = std::hypot(hand[0] - rest[0], hand[1] - rest[1]) < kOverObject;
  if (lifted) return above_rest && hand[2] < geometry::kCarryHeight - 0.01 ? 4 * g + 1 : 4 * g + 2;
  // Above the object and below the approach height, or touching it: grasping.
  const double hover = obj[2] + o.half[2] + geometry::kAboveObject;
  const bool over = std::hypot(hand[0] - obj[0], hand[1] - obj[1]) < kOverObject;
  if ((over && hand[2] < hover - 2 * geometry::kTolerance) ||
      env.finger_touches_object(goal.object))
    return 4 * g + 1;
  return 4 * g;
}

}  // namespace smodp::sim
