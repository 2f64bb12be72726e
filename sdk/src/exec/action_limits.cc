#include "smodp/sdk/action_limits.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace smodp::sdk {
namespace {

bool all_finite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

// "" when `v` is empty or has `n` finite values.
std::string check_vector(const std::vector<float>& v, int n, const char* name) {
  if (v.empty()) return "";
  if (static_cast<int>(v.size()) != n)
    return std::string(name) + " has " + std::to_string(v.size()) + " values, action_dim is " +
           std::to_string(n);
  if (!all_finite(v)) return std::string(name) + " has a NaN or Inf";
  return "";
}

}  // namespace

std::string validate(const LimitsOptions& o) {
  if (o.action_dim <= 0) return "action_dim must be > 0";
  const std::pair<const std::vector<float>*, const char*> vs[] = {
      {&o.min, "min"}, {&o.max, "max"}, {&o.max_step, "max_step"}, {&o.hold.value, "hold value"}};
  for (const auto& [v, name] : vs)
    if (std::string e = check_vector(*v, o.action_dim, name); !e.empty()) return e;
  if (!o.min.empty() && !o.max.empty())
    for (int d = 0; d < o.action_dim; ++d)
      if (o.min[d] > o.max[d])
        return "min[" + std::to_string(d) + "] is above max[" + std::to_string(d) + "]";
  for (int d : o.hold.keep_last)
    if (d < 0 || d >= o.action_dim)
      return "hold keep_last names dimension " + std::to_string(d) + " of " +
             std::to_string(o.action_dim);
  return "";
}

ActionLimits::ActionLimits(const LimitsOptions& o) : opts_(o), dim_(o.action_dim) {
  if (std::string e = validate(o); !e.empty()) throw std::invalid_argument("limits: " + e);
  prev_.assign(dim_, 0.0f);
  hold_ = o.hold.value.empty() ? std::vector<float>(dim_, 0.0f) : o.hold.value;
  keep_last_.assign(dim_, 0);
  for (int d : o.hold.keep_last) keep_last_[d] = 1;
}

LimitResult ActionLimits::apply(const float* in, float* out) {
  stats_.actions++;
  for (int d = 0; d < dim_; ++d)
    if (!std::isfinite(in[d])) {
      stats_.nonfinite++;
      hold(out);
      return LimitResult::kHold;
    }
  bool by_rate = false, by_bounds = false;
  for (int d = 0; d < dim_; ++d) {
    float v = in[d];
    // The rate limit first, then the bounds: the bounds win when both bind.
    if (has_prev_ && !opts_.max_step.empty() && opts_.max_step[d] > 0) {
      const float lo = prev_[d] - opts_.max_step[d], hi = prev_[d] + opts_.max_step[d];
      if (v < lo || v > hi) by_rate = true;
      v = std::min(std::max(v, lo), hi);
    }
    if (!opts_.min.empty() && v < opts_.min[d]) v = opts_.min[d], by_bounds = true;
    if (!opts_.max.empty() && v > opts_.max[d]) v = opts_.max[d], by_bounds = true;
    out[d] = v;
  }
  remember(out);
  if (!by_rate && !by_bounds) return LimitResult::kPassed;
  stats_.clipped++;
  stats_.clipped_rate += by_rate;
  stats_.clipped_bounds += by_bounds;
  return LimitResult::kClipped;
}

void ActionLimits::hold(float* out) {
  stats_.holds++;
  for (int d = 0; d < dim_; ++d) {
    float v = keep_last_[d] && has_prev_ ? prev_[d] : hold_[d];
    if (!opts_.min.empty()) v = std::max(v, opts_.min[d]);
    if (!opts_.max.empty()) v = std::min(v, opts_.max[d]);
    out[d] = v;
  }
  remember(out);
}

void ActionLimits::reset(const float* current) {
  has_prev_ = current != nullptr;
  if (current) std::copy(current, current + dim_, prev_.begin());
}

void ActionLimits::remember(const float* out) {
  std::copy(out, out + dim_, prev_.begin());
  has_prev_ = true;
}

}  // namespace smodp::sdk
