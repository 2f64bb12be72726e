#include "smodp/sim/expert.h"

#include <algorithm>
#include <cmath>

#include "expert_geometry.h"
#include "sim_random.h"

namespace smodp::sim {
namespace {

using geometry::kAboveObject;
using geometry::kCarryHeight;
using geometry::kGraspOffset;
using geometry::kTolerance;
constexpr int kCloseSteps = 8;
constexpr int kOpenSteps = 6;
constexpr double kPositionGain = 0.5;

double wrap(double a) {
  while (a > M_PI) a -= 2 * M_PI;
  while (a < -M_PI) a += 2 * M_PI;
  return a;
}

// The hand yaw that grasps an object across its narrow side, nearest to the current yaw.
double grasp_yaw(const ObjectSpec& o, double object_yaw, double hand_yaw) {
  if (o.shape == Shape::kCan) return hand_yaw;
  const double period = o.shape == Shape::kCube ? M_PI / 2 : M_PI;
  double best = object_yaw, err = 1e9;
  for (int k = -4; k <= 4; ++k) {
    const double c = object_yaw + k * period;
    if (std::fabs(wrap(c - hand_yaw)) < err) err = std::fabs(wrap(c - hand_yaw)), best = c;
  }
  return hand_yaw + wrap(best - hand_yaw);
}

}  // namespace

ScriptedExpert::ScriptedExpert(const Task& task, uint64_t seed, float noise)
    : task_(task), rng_(seed * 0x9E3779B97F4A7C15ULL + 1), noise_(noise) {}

double ScriptedExpert::gauss() {
  // The experts keep the generator's state in their public type; Rng is internal.
  Rng r(rng_);
  const double g = r.gauss();
  rng_ = r.state();
  return g;
}

void ScriptedExpert::act(const SimEnv& env, float action[7], float executed[7]) {
  std::fill(action, action + 7, 0.0f);
  if (finished()) {
    action[6] = -1.0f;
    if (executed) std::copy(action, action + 7, executed);
    return;
  }
  last_skill_ = goal_ * 4 + phase_;
  const Goal& g = task_.goals[goal_];
  const ObjectSpec& o = task_.objects[g.object];
  const ReceptacleSpec& r = task_.receptacles[g.receptacle];
  double hand[3], obj[3], rec[3];
  env.hand_position(hand);
  env.object_position(g.object, obj);
  env.receptacle_position(g.receptacle, rec);
  const double hand_yaw = env.hand_yaw();

  double target[3] = {hand[0], hand[1], hand[2]};
  bool close = phase_ == 1 || phase_ == 2 || (phase_ == 3 && stage_ == 0);
  bool reached = false;
  auto go = [&](double x, double y, double z) {
    target[0] = x, target[1] = y, target[2] = z;
    reached =
        std::hypot(hand[0] - x, hand[1] - y) < kTolerance && std::fabs(hand[2] - z) < kTolerance;
  };
  auto advance_stage = [&]() { ++stage_, wait_ = 0; };
  auto advance_phase = [&]() {
    stage_ = 0, wait_ = 0;
    if (++phase_ == 4) phase_ = 0, ++goal_;
  };
  const double top = obj[2] + o.half[2];
  switch (phase_) {
    case 0:  // approach: above the object, yawed to grasp it
      yaw_target_ = grasp_yaw(o, env.object_yaw(g.object), hand_yaw);
      go(obj[0], obj[1], top + kAboveObject);
      close = false;
      if (reached && std::fabs(wrap(hand_yaw - yaw_target_)) < 0.05) advance_phase();
      break;
    case 1:  // pick up: descend, close, lift
      if (stage_ == 0) {
        go(obj[0], obj[1], obj[2] + kGraspOffset);
        close = false;
        if (reached) advance_stage();
      } else if (stage_ == 1) {
        go(hand[0], hand[1], hand[2]);
        if (++wait_ >= kCloseSteps) advance_stage();
      } else {
        go(hand[0], hand[1], kCarryHeight);
        if (hand[2] > kCarryHeight - 0.01) advance_phase();
      }
      break;
    case 2:  // move to the receptacle
      go(rec[0], rec[1], kCarryHeight);
      if (std::hypot(hand[0] - rec[0], hand[1] - rec[1]) < 0.008) advance_phase();
      break;
    case 3: {  // place: descend, open, retreat
      const double surface = r.kind == ReceptacleKind::kPad ? 0.004 : 0.008;
      const double release = surface + o.half[2] + kGraspOffset + 0.012;
      if (stage_ == 0) {
        go(rec[0], rec[1], release);
        if (reached) advance_stage();
      } else if (stage_ == 1) {
        go(hand[0], hand[1], hand[2]);
        close = false;
        if (++wait_ >= kOpenSteps) advance_stage();
      } else {
        go(hand[0], hand[1], kCarryHeight);
        close = false;
        if (hand[2] > kCarryHeight - 0.02) advance_phase();
      }
      break;
    }
  }
  // A proportional controller on position and yaw, saturated at the action bounds. Half the
  // remaining distance per step near a target: the command then falls off over a few steps,
  // which an imitating policy can read from the images, instead of dropping from full speed to
  // zero in one step.
  for (int i = 0; i < 3; ++i) {
    const double a = kPositionGain * (target[i] - hand[i]) / kPositionScale;
    action[i] = static_cast<float>(std::clamp(a, -1.0, 1.0));
  }
  action[5] =
      static_cast<float>(std::clamp(wrap(yaw_target_ - hand_yaw) / kRotationScale, -1.0, 1.0));
  action[6] = close ? 1.0f : -1.0f;
  if (executed) {
    std::copy(action, action + 7, executed);
    for (int i = 0; i < 3; ++i)
      executed[i] = static_cast<float>(std::clamp(action[i] + noise_ * gauss(), -1.0, 1.0));
  }
}

}  // namespace smodp::sim
