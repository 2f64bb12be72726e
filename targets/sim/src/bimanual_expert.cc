#include "smodp/sim/bimanual_expert.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>

#include "bimanual_geometry.h"
#include "sim_random.h"

namespace smodp::sim {
namespace {

namespace g = bimanual_geometry;
constexpr double kFast = 0.006;  // m per step (0.3 m/s) in free space
constexpr double kSlow = 0.003;  // near and in contact
constexpr double kTurn = 0.05;   // rad per step
constexpr double kAbove = 0.07;  // site above an item before descending onto it
constexpr double kCloseSteps = 15, kOpenSteps = 12;
const double kMeet[3] = {0.0, 0.0, 0.18};          // where the cube changes hands
const double kSocketHeld[3] = {-0.06, 0.0, 0.16};  // where the socket is held for the insertion

double wrap(double a) {
  while (a > M_PI) a -= 2 * M_PI;
  while (a < -M_PI) a += 2 * M_PI;
  return a;
}

// The direction an arm reaches in, towards the other arm: +x for the left arm.
double inward(int arm) {
  return arm == kLeftArm ? 1.0 : -1.0;
}

void quat_of_axes(const double x[3], const double y[3], double quat[4]) {
  const double z[3] = {x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2],
                       x[0] * y[1] - x[1] * y[0]};
  const mjtNum mat[9] = {x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]};
  mju_mat2Quat(quat, mat);
}

// Pointing straight down, the fingers closing along (-sin yaw, cos yaw, 0).
void top_down(double yaw, double quat[4]) {
  const double x[3] = {0, 0, -1}, y[3] = {-std::sin(yaw), std::cos(yaw), 0};
  quat_of_axes(x, y, quat);
}

// Pointing level at the other arm, the fingers closing vertically (to take a cube held from
// above by its sides) or horizontally (to set it down).
void level(int arm, bool vertical_jaw, double quat[4]) {
  const double x[3] = {inward(arm), 0, 0};
  const double y[3] = {0, vertical_jaw ? 0.0 : inward(arm), vertical_jaw ? 1.0 : 0.0};
  quat_of_axes(x, y, quat);
}

double yaw_of(const double mat[9]) {
  return std::atan2(mat[3], mat[0]);
}

// The yaw among base + k * period nearest to `natural`.
double nearest_yaw(double base, double period, double natural) {
  double best = base, err = 1e9;
  for (int k = -8; k <= 8; ++k) {
    const double c = base + k * period;
    if (std::fabs(wrap(c - natural)) < err) err = std::fabs(wrap(c - natural)), best = c;
  }
  return natural + wrap(best - natural);
}

// The yaw a top-down gripper of `arm` has without turning its wrist when reaching `p`.
double natural_yaw(int arm, const double p[3]) {
  const double bx = arm == kLeftArm ? -g::kBaseX : g::kBaseX;
  return std::atan2(p[1], p[0] - bx);
}

// Where the grasp site must go for a held item to reach `item_target` with the gripper at
// orientation `quat`: the item's offset from the site, measured in the gripper's frame now,
// carried along.
void site_for_item(const BimanualEnv& env, int arm, int item, const double item_target[3],
                   const double quat[4], double out[3]) {
  double sp[3], sm[9], ip[3];
  env.grip_pose(arm, sp, sm);
  env.item_pose(item, ip, nullptr);
  const double d[3] = {ip[0] - sp[0], ip[1] - sp[1], ip[2] - sp[2]};
  double local[3], mat[9], world[3];
  for (int k = 0; k < 3; ++k) local[k] = sm[k] * d[0] + sm[3 + k] * d[1] + sm[6 + k] * d[2];
  mju_quat2Mat(mat, quat);
  mju_mulMatVec(world, mat, local, 3, 3);
  for (int k = 0; k < 3; ++k) out[k] = item_target[k] - world[k];
}

// Sends a goal to `p` with the gripper at `grip`, tighter where the gripper touches things.
void aim(BimanualExpert::Goal& g, const double p[3], double grip, double speed) {
  std::copy(p, p + 3, g.pos);
  g.grip = grip;
  g.speed = speed;
  g.tolerance = speed < kFast ? 0.004 : 0.01;
}

}  // namespace

BimanualExpert::BimanualExpert(const BimanualTask& task, uint64_t seed, float noise)
    : task_(task), rng_(seed * 0x9E3779B97F4A7C15ULL + 7), noise_(noise) {}

double BimanualExpert::gauss() {
  // The experts keep the generator's state in their public type; Rng is internal.
  Rng r(rng_);
  const double g = r.gauss();
  rng_ = r.state();
  return g;
}

// Moves the arm's commanded site one step along the straight line (and the shortest turn)
// to the goal and solves for its joint targets. True once the path has arrived and the real
// gripper is within a centimetre of it.
bool BimanualExpert::follow(const BimanualEnv& env, int arm, const Goal& goal) {
  ArmCommand& c = arm_[arm];
  double d[3], dist = 0;
  for (int k = 0; k < 3; ++k) d[k] = goal.pos[k] - c.pos[k], dist += d[k] * d[k];
  dist = std::sqrt(dist);
  const double s = dist > goal.speed ? goal.speed / dist : 1.0;
  for (int k = 0; k < 3; ++k) c.pos[k] += s * d[k];
  mjtNum inv[4], diff[4], vel[3];
  mju_negQuat(inv, c.quat);
  mju_mulQuat(diff, goal.quat, inv);
  if (diff[0] < 0)
    for (double& v : diff) v = -v;
  mju_quat2Vel(vel, diff, 1.0);
  const double angle = mju_norm3(vel);
  if (angle > 1e-9) {
    const double step = std::min(angle, kTurn);
    mjtNum axis[3] = {vel[0] / angle, vel[1] / angle, vel[2] / angle}, dq[4], nq[4];
    mju_axisAngle2Quat(dq, axis, step);
    mju_mulQuat(nq, dq, c.quat);
    mju_normalize4(nq);
    std::copy(nq, nq + 4, c.quat);
  }
  double mat[9];
  mju_quat2Mat(mat, c.quat);
  env.solve_ik(arm, c.pos, mat, c.q, c.q);
  c.grip = goal.grip;
  double real[3];
  env.grip_pose(arm, real, nullptr);
  const double err =
      std::hypot(real[0] - goal.pos[0], real[1] - goal.pos[1], real[2] - goal.pos[2]);
  reached_[arm] = dist <= goal.speed && angle <= kTurn && err < goal.tolerance;
  settled_steps_[arm] += reached_[arm] ? 1 : 0;
  return reached_[arm];
}

void BimanualExpert::act(const BimanualEnv& env, float command[kBimanualDim],
                         float executed[kBimanualDim]) {
  if (!started_) {
    for (int a = 0; a < 2; ++a) {
      double m[9];
      env.grip_pose(a, arm_[a].pos, m);
      mju_mat2Quat(arm_[a].quat, m);
      std::copy(arm_[a].pos, arm_[a].pos + 3, arm_[a].home_pos);
      std::copy(arm_[a].quat, arm_[a].quat + 4, arm_[a].home_quat);
      env.arm_joints(a, arm_[a].q);
    }
    started_ = true;
  }
  Goal goal[2];
  for (int a = 0; a < 2; ++a) {  // by default an arm holds its commanded pose
    std::copy(arm_[a].pos, arm_[a].pos + 3, goal[a].pos);
    std::copy(arm_[a].quat, arm_[a].quat + 4, goal[a].quat);
    goal[a].grip = arm_[a].grip;
    goal[a].speed = kFast;
    goal[a].tolerance = 0.01;
  }
  if (!finished()) {
    if (task_.kind == BimanualTaskKind::kHandOver)
      plan_hand_over(env, goal);
    else
      plan_insert(env, goal);
  }
  for (int a = 0; a < 2; ++a) {
    if (!finished()) follow(env, a, goal[a]);
    for (int j = 0; j < kArmJoints; ++j) command[7 * a + j] = static_cast<float>(arm_[a].q[j]);
    command[7 * a + 6] = static_cast<float>(arm_[a].grip);
  }
  if (executed) {
    std::copy(command, command + kBimanualDim, executed);
    for (int k = 0; k < kBimanualDim; ++k)
      if (k % 7 != 6) executed[k] += static_cast<float>(noise_ * gauss());
  }
}

void BimanualExpert::go_home(Goal& g, int arm) const {
  aim(g, arm_[arm].home_pos, arm_[arm].grip, kFast);
  std::copy(arm_[arm].home_quat, arm_[arm].home_quat + 4, g.quat);
}

// Hand-over: the giver picks the cube up and holds it at the meeting point; the receiver
// takes it from the side, the giver lets go and withdraws, the receiver turns it level and
// sets it down on the pad.
void BimanualExpert::plan_hand_over(const BimanualEnv& env, Goal goal[2]) {
  const int P = task_.giver, R = 1 - task_.giver;
  double cube[3], cube_mat[9];
  env.item_pose(task_.object, cube, cube_mat);
  auto set = [&](int a, const double p[3], double grip, double speed) {
    aim(goal[a], p, grip, speed);
  };
  ++wait_;
  switch (phase_) {
    case 0: {  // approach: above the cube, turned to close across two of its faces
      grasp_yaw_[P] = nearest_yaw(yaw_of(cube_mat), M_PI / 2, natural_yaw(P, cube));
      const double above[3] = {cube[0], cube[1], cube[2] + kAbove};
      set(P, above, 1.0, kFast);
      top_down(grasp_yaw_[P], goal[P].quat);
      go_home(goal[R], R);
      if (reached_[P]) next_phase();
      break;
    }
    case 1: {  // pick up: descend, close, lift
      top_down(grasp_yaw_[P], goal[P].quat);
      go_home(goal[R], R);
      if (stage_ == 0) {
        const double at[3] = {cube[0], cube[1], std::max(cube[2], g::kTipBeyondSite + 0.004)};
        set(P, at, 1.0, kSlow);
        if (settled(P)) next_stage();
      } else if (stage_ == 1) {
        goal[P].grip = 0.0;
        if (wait_ > kCloseSteps) next_stage();
      } else {
        const double up[3] = {arm_[P].pos[0], arm_[P].pos[1], 0.12};
        set(P, up, 0.0, kFast);
        if (reached_[P]) next_phase();
      }
      break;
    }
    case 2:
      plan_exchange(env, goal);
      break;
    case 3:
      plan_place(env, goal);
      break;
  }
}

// The giver holds the cube at the meeting point; the receiver comes level from its side and
// closes across the cube's top and bottom; the giver lets go and withdraws.
void BimanualExpert::plan_exchange(const BimanualEnv& env, Goal goal[2]) {
  const int P = task_.giver, R = 1 - task_.giver;
  double cube[3];
  env.item_pose(task_.object, cube, nullptr);
  auto set = [&](int a, const double p[3], double grip, double speed) {
    aim(goal[a], p, grip, speed);
  };
  top_down(natural_yaw(P, kMeet), goal[P].quat);
  level(R, true, goal[R].quat);
  double site[3];
  site_for_item(env, P, task_.object, kMeet, goal[P].quat, site);
  if (stage_ <= 3) set(P, site, stage_ == 3 ? 1.0 : 0.0, kFast);
  const double pre[3] = {cube[0] + inward(P) * 0.12, cube[1], cube[2]};
  const double in[3] = {cube[0] + inward(P) * 0.002, cube[1], cube[2]};
  if (stage_ == 0) {  // both to the meeting point, the receiver a hand's length away
    set(R, pre, 0.8, kFast);
    if (settled(P) && settled(R)) next_stage();
  } else if (stage_ == 1) {  // the receiver's fingers around the cube's top and bottom
    set(R, in, 0.8, kSlow);
    if (settled(R)) next_stage();
  } else if (stage_ == 2) {
    set(R, in, 0.0, kSlow);
    if (wait_ > kCloseSteps) next_stage();
  } else if (stage_ == 3) {  // the giver lets go
    set(R, arm_[R].pos, 0.0, kSlow);
    if (wait_ > kOpenSteps) next_stage();
  } else {  // and withdraws upwards
    const double away[3] = {kMeet[0] - inward(P) * 0.06, kMeet[1], kMeet[2] + 0.08};
    set(P, away, 1.0, kFast);
    set(R, arm_[R].pos, 0.0, kSlow);
    if (reached_[P]) next_phase();
  }
}

// The receiver turns the cube level above the pad, lowers it, lets go and withdraws; the
// giver goes home.
void BimanualExpert::plan_place(const BimanualEnv& env, Goal goal[2]) {
  const int P = task_.giver, R = 1 - task_.giver;
  double cube[3], pad[3];
  env.item_pose(task_.object, cube, nullptr);
  env.item_pose(task_.pad, pad, nullptr);
  auto set = [&](int a, const double p[3], double grip, double speed) {
    aim(goal[a], p, grip, speed);
  };
  go_home(goal[P], P);
  level(R, false, goal[R].quat);
  const double z = stage_ == 0 ? pad[2] + 0.08 : g::kPadThickness + g::kCubeHalf + 0.004;
  const double target[3] = {pad[0], pad[1], z};
  double site[3];
  site_for_item(env, R, task_.object, target, goal[R].quat, site);
  if (stage_ == 0) {
    set(R, site, 0.0, kFast);
    if (reached_[R]) next_stage();
  } else if (stage_ == 1) {
    set(R, site, 0.0, kSlow);
    if (settled(R)) next_stage();
  } else if (stage_ == 2) {
    set(R, arm_[R].pos, 1.0, kSlow);
    if (wait_ > kOpenSteps) next_stage();
  } else {
    const double back[3] = {arm_[R].home_pos[0], pad[1], 0.10};
    set(R, back, 1.0, kSlow);
    if (reached_[R]) next_phase();
  }
}

// Insertion: each arm picks its part up (the left the socket, the right the peg), the socket
// is held level in front of the left arm, the peg is lined up with its opening and pushed in.
void BimanualExpert::plan_insert(const BimanualEnv& env, Goal goal[2]) {
  const int L = kLeftArm, R = kRightArm;
  double sp[3], sm[9], pp[3], pm[9];
  env.item_pose(task_.socket, sp, sm);
  env.item_pose(task_.peg, pp, pm);
  // The peg is held 2 cm off its centre towards the right arm, so the other end leads.
  const double axis_sign = pm[0] >= 0 ? 1.0 : -1.0;
  const double hold[3] = {pp[0] + axis_sign * 0.02 * pm[0], pp[1] + axis_sign * 0.02 * pm[3],
                          pp[2] + axis_sign * 0.02 * pm[6]};
  auto set = [&](int a, const double p[3], double grip, double speed) {
    aim(goal[a], p, grip, speed);
  };
  ++wait_;
  switch (phase_) {
    case 0: {
      grasp_yaw_[L] = nearest_yaw(yaw_of(sm), M_PI, natural_yaw(L, sp));
      grasp_yaw_[R] = nearest_yaw(yaw_of(pm), M_PI, natural_yaw(R, hold));
      const double a[3] = {sp[0], sp[1], sp[2] + kAbove}, b[3] = {hold[0], hold[1], pp[2] + kAbove};
      set(L, a, 1.0, kFast);
      set(R, b, 1.0, kFast);
      top_down(grasp_yaw_[L], goal[L].quat);
      top_down(grasp_yaw_[R], goal[R].quat);
      if (reached_[L] && reached_[R]) next_phase();
      break;
    }
    case 1: {
      top_down(grasp_yaw_[L], goal[L].quat);
      top_down(grasp_yaw_[R], goal[R].quat);
      const double low = g::kTipBeyondSite + 0.004;
      if (stage_ == 0) {
        const double a[3] = {sp[0], sp[1], std::max(sp[2], low)};
        const double b[3] = {hold[0], hold[1], std::max(pp[2], low)};
        set(L, a, 1.0, kSlow);
        set(R, b, 1.0, kSlow);
        if (settled(L) && settled(R)) next_stage();
      } else if (stage_ == 1) {
        goal[L].grip = goal[R].grip = 0.0;
        if (wait_ > kCloseSteps) next_stage();
      } else {
        const double a[3] = {arm_[L].pos[0], arm_[L].pos[1], 0.12};
        const double b[3] = {arm_[R].pos[0], arm_[R].pos[1], 0.12};
        set(L, a, 0.0, kFast);
        set(R, b, 0.0, kFast);
        if (reached_[L] && reached_[R]) next_phase();
      }
      break;
    }
    default: {  // align, then insert: the peg's centre relative to the socket as held now
      top_down(natural_yaw(L, kSocketHeld), goal[L].quat);
      top_down(natural_yaw(R, kSocketHeld), goal[R].quat);
      double site[3];
      site_for_item(env, L, task_.socket, kSocketHeld, goal[L].quat, site);
      set(L, site, 0.0, kFast);
      const double depth = phase_ == 2 ? -0.03 : g::kSocketHalfLength;
      const double peg_at[3] = {sp[0] + g::kSocketHalfLength - depth + g::kPegHalfLength, sp[1],
                                sp[2]};
      site_for_item(env, R, task_.peg, peg_at, goal[R].quat, site);
      set(R, site, 0.0, phase_ == 2 ? kFast : 0.002);
      if (settled(L) && settled(R)) next_phase();
      break;
    }
  }
}

}  // namespace smodp::sim
