// The bimanual robot: two 6-DoF arms of this project's own design (waist, shoulder, elbow,
// forearm roll, wrist pitch, wrist roll, and a parallel two-finger gripper each) facing each
// other across a table, driven as ALOHA's are: 14-D joint-position targets at 50 Hz.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "smodp/sim/bimanual_tasks.h"

namespace smodp::sim {

inline constexpr double kBimanualControlFreq = 50.0;  // actions per second
inline constexpr int kBimanualDim = 14;               // per arm: 6 joints, then the gripper
inline constexpr int kArmJoints = 6;
inline constexpr double kBimanualFingerTravel = 0.035;  // each finger's travel (m)
inline constexpr int kBimanualHoldSteps = 10;           // success must hold this long

// The cameras in the view order a policy is fed (the trainer's default ALOHA order).
inline constexpr const char* kBimanualCameras[4] = {"cam_high", "cam_low", "cam_left_wrist",
                                                    "cam_right_wrist"};

struct BimanualObservation {
  int image_size = 0;
  std::vector<uint8_t> images[4];  // [S][S][3] RGB, top row first, in kBimanualCameras order
  float qpos[kBimanualDim];        // per arm: 6 joint angles (rad), gripper opening in [0, 1]
  float qvel[kBimanualDim];        // their rates (rad/s, opening per second)
};

class BimanualEnv {
 public:
  // `image_size` 0 disables rendering (faster, for tests of physics and the expert).
  BimanualEnv(const BimanualTask& task, int image_size);
  ~BimanualEnv();
  BimanualEnv(const BimanualEnv&) = delete;
  BimanualEnv& operator=(const BimanualEnv&) = delete;

  void reset(const BimanualState& state);
  // 14 targets: per arm (left first) 6 joint angles, clamped to the joints' ranges, and the
  // gripper opening, clamped to [0, 1] (1 = open). A NaN keeps that target's previous value.
  void step(const float action[kBimanualDim]);
  void observe(BimanualObservation* obs);

  int steps() const { return steps_; }
  bool success() const { return held_ >= kBimanualHoldSteps; }
  // The task's predicate on the current state (success() asks it to hold a while).
  bool goal_satisfied() const;
  bool unstable() const { return unstable_; }
  bool done() const { return unstable_ || success() || steps_ >= task_.max_steps; }
  const BimanualTask& task() const { return task_; }

  // Privileged state for the scripted expert and for tests. A pose is a position and a
  // rotation matrix (row-major, columns the frame's axes in world coordinates).
  void item_pose(int item, double pos[3], double mat[9]) const;
  // The gripper's grasp site (between the fingers, near their tips): its x axis points out of
  // the gripper, its y axis is the direction the fingers close along.
  void grip_pose(int arm, double pos[3], double mat[9]) const;
  void arm_joints(int arm, double q[kArmJoints]) const;
  bool finger_touches(int arm, int item) const;
  // Damped-least-squares inverse kinematics of the grasp site on a scratch copy of the model
  // (the simulation is not touched): joint angles from `q_start` that put the site at `pos`
  // with orientation `mat`; returns the remaining position error (m).
  double solve_ik(int arm, const double pos[3], const double mat[9],
                  const double q_start[kArmJoints], double q_out[kArmJoints]) const;
  // The joint angles of an arm's resting pose (gripper down, in front of its base).
  static void home_joints(double q[kArmJoints]);

 private:
  struct Impl;
  BimanualTask task_;
  std::unique_ptr<Impl> impl_;
  int steps_ = 0;
  int held_ = 0;
  bool unstable_ = false;
};

// The MJCF of a bimanual task's scene: the table, both arms, the four cameras, the items.
std::string bimanual_scene_xml(const BimanualTask& task, int image_size);

}  // namespace smodp::sim
