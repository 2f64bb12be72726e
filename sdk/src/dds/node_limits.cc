// The node's safety limits (node.json action_min, action_max, action_max_step) on every
// action it publishes, and the emulated inference delay (added_delay_ms).
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

#include "node_impl.h"

namespace smodp::dds {

void PolicyNode::Impl::init_limits() {
  sdk::LimitsOptions o;
  o.action_dim = mc.action_dim;
  o.min = cfg.action_min;
  o.max = cfg.action_max;
  o.max_step = cfg.action_max_step;
  const std::pair<const std::vector<float>*, const char*> keys[] = {
      {&o.min, "action_min"}, {&o.max, "action_max"}, {&o.max_step, "action_max_step"}};
  for (const auto& [v, key] : keys)
    if (!v->empty() && static_cast<int>(v->size()) != mc.action_dim)
      throw std::runtime_error(std::string("node config: ") + key + " has " +
                               std::to_string(v->size()) + " values, the model's action_dim is " +
                               std::to_string(mc.action_dim));
  if (std::string e = sdk::validate(o); !e.empty())
    throw std::runtime_error("node config: action limits: " + e);
  limits = std::make_unique<sdk::ActionLimits>(o);
  limited.assign(static_cast<size_t>(mc.horizon) * mc.action_dim, 0.0f);
  prev_limited = limited;
}

bool PolicyNode::Impl::limit_chunk(runtime::ActResult* r, int64_t stamp_ns) {
  const int A = r->action_dim, H = r->horizon;
  // The first action may change by max_step from what the robot executes at this stamp: the
  // previous chunk's action for that tick, if it reaches that far.
  const int64_t dt_ns = static_cast<int64_t>(std::llround(cfg.dt * 1e9));
  const int64_t j = prev_limited_stamp ? (stamp_ns - prev_limited_stamp + dt_ns / 2) / dt_ns : -1;
  limits->reset(j >= 0 && j < H ? prev_limited.data() + j * A : nullptr);
  const uint64_t clipped_before = limits->stats().clipped;
  for (int i = 0; i < H; ++i)
    if (limits->apply(r->actions + static_cast<size_t>(i) * A,
                      limited.data() + static_cast<size_t>(i) * A) == sdk::LimitResult::kHold) {
      stats.nonfinite_chunks++;
      std::lock_guard<std::mutex> lk(mu);
      last_rejection = "policy: a chunk with a NaN or Inf action was not published";
      state_dirty = true;
      return false;
    }
  stats.clipped_actions += limits->stats().clipped - clipped_before;
  prev_limited.swap(limited);  // both sized at start: no allocation
  prev_limited_stamp = stamp_ns;
  r->actions = prev_limited.data();
  return true;
}

void PolicyNode::Impl::emulate_delay() const {
  if (cfg.added_delay_ms > 0)
    std::this_thread::sleep_for(std::chrono::microseconds(std::llround(cfg.added_delay_ms * 1e3)));
}

}  // namespace smodp::dds
