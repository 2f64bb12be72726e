// Observation and action normalisation (docs/model.md §1). Statistics live in the model as the
// tensors norm.* of the tensor list.
#pragma once

namespace smodp::models {

// Action ranges narrower than this are treated as constant: centred, not scaled.
inline constexpr float kMinActionRange = 1e-4f;
// Proprio standard deviations below this are replaced by 1 (a constant input is centred only).
inline constexpr float kMinProprioStd = 1e-6f;
// The smallest standard deviation statistics computed from demonstrations store for a proprio
// component. A component that barely moves in the demonstrations (the roll and pitch parts of a
// top-down gripper's quaternion vary by ~1e-4) would otherwise turn a deviation the policy
// causes at run time into tens of standard deviations: an input far outside anything trained.
inline constexpr float kProprioStdFloor = 1e-2f;

inline float normalize_pixel(unsigned char v, float mean, float std_dev) {
  return (static_cast<float>(v) * (1.0f / 255.0f) - mean) / std_dev;
}

inline float normalize_proprio(float p, float mean, float std_dev) {
  return (p - mean) / (std_dev < kMinProprioStd ? 1.0f : std_dev);
}
// The same formula in double, for the trainer's finite-difference checks.
inline double normalize_proprio(double p, double mean, double std_dev) {
  return (p - mean) / (std_dev < kMinProprioStd ? 1.0 : std_dev);
}

inline float normalize_action(float a, float lo, float hi) {
  const float range = hi - lo;
  if (range < kMinActionRange) return a - 0.5f * (lo + hi);
  return 2.0f * (a - lo) / range - 1.0f;
}

// A dimension the demonstrations never varied is output as that constant: whatever the model
// predicts there was never supervised by anything but 0, and a residual would drive the robot
// along an axis it never moved on (roll and pitch of a top-down gripper, for example).
inline float denormalize_action(float x, float lo, float hi) {
  const float range = hi - lo;
  if (range < kMinActionRange) return 0.5f * (lo + hi);
  return (x + 1.0f) * 0.5f * range + lo;
}

}  // namespace smodp::models
