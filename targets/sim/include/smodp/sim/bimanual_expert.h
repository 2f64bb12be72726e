// The bimanual scripted expert: solves every bimanual task from privileged state, phase by
// phase, moving each gripper along a smooth Cartesian path turned into joint targets by
// damped-least-squares inverse kinematics, and names the skill of every step.
#pragma once

#include <cstdint>

#include "smodp/sim/bimanual_env.h"

namespace smodp::sim {

class BimanualExpert {
 public:
  // `noise` is the standard deviation (rad) of Gaussian noise added to the executed joint
  // targets, for varied demonstrations; the seed makes it reproducible.
  BimanualExpert(const BimanualTask& task, uint64_t seed, float noise = 0.004f);

  // The next 14-D action. `command` is what the expert intends (the label a demonstration
  // records); `executed`, if given, is that command with the motion noise added.
  void act(const BimanualEnv& env, float command[kBimanualDim],
           float executed[kBimanualDim] = nullptr);
  // Index into task.skill_labels() of the skill the last act() executed.
  int skill() const { return phase_ < 4 ? phase_ : 3; }
  bool finished() const { return phase_ >= 4; }

  // One arm's commanded path: where its grasp site is meant to be now, the joint targets that
  // put it there, and the gripper opening.
  struct ArmCommand {
    double pos[3], quat[4];
    double q[kArmJoints];
    double home_pos[3], home_quat[4];
    double grip = 1.0;
  };
  // Where a phase sends an arm's grasp site, how fast, and how close counts as arrived.
  struct Goal {
    double pos[3], quat[4];
    double grip;
    double speed;      // metres per step along the path
    double tolerance;  // how close the real grasp site must come to count as arrived
  };

 private:
  void plan_hand_over(const BimanualEnv& env, Goal goal[2]);
  void go_home(Goal& g, int arm) const;
  void plan_exchange(const BimanualEnv& env, Goal goal[2]);
  void plan_place(const BimanualEnv& env, Goal goal[2]);
  void plan_insert(const BimanualEnv& env, Goal goal[2]);
  bool follow(const BimanualEnv& env, int arm, const Goal& goal);
  void next_stage() { ++stage_, wait_ = 0, reset_reached(); }
  void next_phase() { ++phase_, stage_ = 0, wait_ = 0, reset_reached(); }
  void reset_reached() {
    for (int a = 0; a < 2; ++a) reached_[a] = false, settled_steps_[a] = 0;
  }
  // Arrived on 8 steps of the stage, not necessarily in a row: motion noise makes a gripper
  // flicker across the tolerance, and waiting for 8 in a row stalled the expert at 0.02 rad.
  bool settled(int arm) const { return settled_steps_[arm] >= 8; }
  double gauss();

  const BimanualTask& task_;
  uint64_t rng_;
  float noise_;
  bool started_ = false;
  int phase_ = 0, stage_ = 0, wait_ = 0;
  bool reached_[2] = {false, false};
  int settled_steps_[2] = {0, 0};
  double grasp_yaw_[2] = {0, 0};
  ArmCommand arm_[2];
};

}  // namespace smodp::sim
