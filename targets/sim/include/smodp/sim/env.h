// The simulated robot: a free-flying parallel-jaw gripper over a table (MuJoCo), driven like
// LIBERO's robots by 7-D actions: delta end-effector position and axis-angle rotation in
// [-1, 1] (scaled per step) and a binary gripper command (> 0 closes).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "smodp/sim/tasks.h"

namespace smodp::sim {

inline constexpr double kControlFreq = 20.0;     // actions per second
inline constexpr double kPositionScale = 0.015;  // metres per step at |a| = 1
inline constexpr double kRotationScale = 0.1;    // radians per step at |a| = 1
inline constexpr int kHoldSteps = 5;             // a success predicate must hold this long
inline constexpr double kFingerOpen = 0.045;     // finger joint travel (half the opening)

struct Observation {
  int image_size = 0;
  std::vector<uint8_t> agentview;    // [S][S][3] RGB, top row first
  std::vector<uint8_t> eye_in_hand;  // [S][S][3] RGB, top row first
  float joint_states[7];             // the hand's pose: position (m) and quaternion (w, x, y, z)
  float gripper_states[2];           // finger joint positions (m), 0 = closed
  float ee_states[6];                // position and axis-angle rotation
};

class SimEnv {
 public:
  // `image_size` 0 disables rendering (faster, for tests of physics and the expert).
  SimEnv(const Task& task, int image_size);
  ~SimEnv();
  SimEnv(const SimEnv&) = delete;
  SimEnv& operator=(const SimEnv&) = delete;

  void reset(const InitialState& state);
  // Values outside [-1, 1] are clipped; a NaN is treated as 0.
  void step(const float action[7]);
  void observe(Observation* obs);

  int steps() const { return steps_; }
  // All goals held for kHoldSteps consecutive steps.
  bool success() const { return held_ >= kHoldSteps; }
  bool goal_satisfied(int goal) const;
  // The physics diverged (a NaN or huge acceleration, after which MuJoCo resets its state):
  // the episode is over and counts as a failure.
  bool unstable() const { return unstable_; }
  bool done() const { return unstable_ || success() || steps_ >= task_.max_steps; }

  // Privileged state for the scripted expert and for tests.
  void hand_position(double out[3]) const;
  double hand_yaw() const;
  double finger_opening() const;
  void object_position(int i, double out[3]) const;
  double object_yaw(int i) const;
  void receptacle_position(int i, double out[3]) const;
  bool finger_touches_object(int i) const;
  const Task& task() const { return task_; }

 private:
  struct Impl;
  Task task_;
  std::unique_ptr<Impl> impl_;
  int steps_ = 0;
  int held_ = 0;
  bool unstable_ = false;
};

// The MJCF of a task's scene (also written by `smodp sim scene` for inspection).
std::string scene_xml(const Task& task, int image_size);

}  // namespace smodp::sim
