// Safety limits applied to every action after the policy and the scheduler, just before it is
// sent to the robot: per-dimension bounds, a maximum change per control step, and HOLD instead
// of any NaN or Inf. Every limited action is counted. No DDS, no allocation after construction.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace smodp::sdk {

// What the robot is commanded when there is no usable action. For delta actions (the
// simulator's) zero motion: `value` zeros; dimensions listed in `keep_last` (a gripper's
// open/close command) keep their last commanded value instead, so holding never opens a closed
// gripper. For absolute position actions list every dimension in keep_last.
struct HoldRule {
  std::vector<float> value;    // action_dim values; empty: zeros
  std::vector<int> keep_last;  // dimensions that keep their last commanded value
};

struct LimitsOptions {
  int action_dim = 0;
  std::vector<float> min, max;  // action_dim each, or empty for no bound
  // Largest |a_t - a_{t-1}| per dimension; empty or a value <= 0: no rate limit there.
  std::vector<float> max_step;
  HoldRule hold;
};

// Checks options (sizes, min <= max, finite values); "" when they are usable, otherwise the
// first problem, naming the field.
std::string validate(const LimitsOptions& o);

enum class LimitResult : uint8_t {
  kPassed = 0,   // unchanged
  kClipped = 1,  // at least one dimension was bounded or rate-limited
  kHold = 2,     // the input had a NaN or Inf: `out` is the hold action
};

struct LimitStats {
  uint64_t actions = 0;
  uint64_t clipped = 0;         // actions with at least one dimension limited
  uint64_t clipped_bounds = 0;  // ... by min/max
  uint64_t clipped_rate = 0;    // ... by max_step
  uint64_t nonfinite = 0;       // inputs with a NaN/Inf, replaced by the hold action
  uint64_t holds = 0;           // hold actions produced (nonfinite + hold() calls)
};

class ActionLimits {
 public:
  // Throws std::invalid_argument with validate()'s message for bad options.
  explicit ActionLimits(const LimitsOptions& o);

  // Limits `in` (action_dim floats) into `out` (may alias `in`).
  LimitResult apply(const float* in, float* out);
  // The hold action (no usable input this step), through the bounds; counted in `holds`.
  void hold(float* out);
  // Forgets the previous action: the next apply() is not rate-limited (a new episode), or is
  // rate-limited against `current` when it is not null (the robot's present command).
  void reset(const float* current = nullptr);

  const LimitStats& stats() const { return stats_; }
  int action_dim() const { return dim_; }
  const LimitsOptions& options() const { return opts_; }

 private:
  void remember(const float* out);

  LimitsOptions opts_;
  int dim_ = 0;
  std::vector<float> prev_, hold_;
  std::vector<uint8_t> keep_last_;
  bool has_prev_ = false;
  LimitStats stats_;
};

}  // namespace smodp::sdk
