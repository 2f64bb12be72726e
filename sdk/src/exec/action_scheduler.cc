#include "smodp/sdk/action_scheduler.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace smodp::sdk {
namespace {

// Weight of the smoothed latency's newest sample: a few chunks follow a change in load.
constexpr double kLatencyAlpha = 0.25;

}  // namespace

const char* to_string(MergePolicy m) {
  switch (m) {
    case MergePolicy::kReplace:
      return "replace";
    case MergePolicy::kTemporalEnsemble:
      return "temporal_ensemble";
    case MergePolicy::kBlend:
      return "blend";
  }
  return "?";
}

bool parse_merge_policy(const std::string& s, MergePolicy* out) {
  for (MergePolicy m : {MergePolicy::kReplace, MergePolicy::kTemporalEnsemble, MergePolicy::kBlend})
    if (s == to_string(m)) {
      *out = m;
      return true;
    }
  return false;
}

std::string validate(const SchedulerOptions& o) {
  if (o.action_dim <= 0) return "action_dim must be > 0";
  if (o.max_horizon <= 0) return "max_horizon must be > 0";
  if (!(o.dt > 0) || !std::isfinite(o.dt)) return "dt must be > 0";
  if (o.threshold_actions < 0 || !(o.threshold_seconds >= 0))
    return "the request threshold must be >= 0";
  if (!std::isfinite(o.ensemble_k)) return "ensemble_k must be finite";
  if (o.blend_steps < 1) return "blend_steps must be >= 1";
  LimitsOptions hold_only;
  hold_only.action_dim = o.action_dim;
  hold_only.hold = o.hold;
  return validate(hold_only);
}

ActionScheduler::ActionScheduler(const SchedulerOptions& o) : opts_(o) {
  if (std::string e = validate(o); !e.empty()) throw std::invalid_argument("scheduler: " + e);
  dim_ = o.action_dim;
  // Room for a chunk stamped up to a horizon ahead of the robot's clock after a full plan.
  cap_ = 2 * o.max_horizon;
  dt_ns_ = static_cast<int64_t>(std::llround(o.dt * 1e9));
  if (opts_.request_timeout <= 0) opts_.request_timeout = 4.0 * o.max_horizon * o.dt;
  acc_.assign(static_cast<size_t>(cap_) * dim_, 0.0f);
  wsum_.assign(cap_, 0.0);
  npred_.assign(cap_, 0);
  last_.assign(dim_, 0.0f);
  hold_ = o.hold.value.empty() ? std::vector<float>(dim_, 0.0f) : o.hold.value;
  keep_last_.assign(dim_, 0);
  for (int d : o.hold.keep_last) keep_last_[d] = 1;
}

void ActionScheduler::reset(int64_t now_ns) {
  epoch_ns_ = now_ns;
  next_tick_ = 0;
  count_ = 0;
  in_flight_ = false;
  has_last_ = false;
}

int64_t ActionScheduler::tick_of(int64_t t_ns) const {
  // Nearest tick: an observation taken a little after its tick still belongs to it.
  const int64_t rel = t_ns - epoch_ns_ + dt_ns_ / 2;
  return rel >= 0 ? rel / dt_ns_ : -((-rel + dt_ns_ - 1) / dt_ns_);
}

void ActionScheduler::advance_to(int64_t tick) {
  if (tick <= next_tick_) return;
  const int64_t shift = std::min<int64_t>(tick - next_tick_, count_);
  const int s = static_cast<int>(shift), keep = count_ - s;
  if (s > 0 && keep > 0) {
    std::memmove(acc_.data(), acc_.data() + static_cast<size_t>(s) * dim_,
                 sizeof(float) * static_cast<size_t>(keep) * dim_);
    std::memmove(wsum_.data(), wsum_.data() + s, sizeof(double) * keep);
    std::memmove(npred_.data(), npred_.data() + s, sizeof(int) * keep);
  }
  count_ = keep;
  next_tick_ = tick;
}

int ActionScheduler::threshold() const {
  int t = std::max(opts_.threshold_actions,
                   static_cast<int>(std::ceil(opts_.threshold_seconds / opts_.dt - 1e-9)));
  if (opts_.latency_aware)
    t += static_cast<int>(std::ceil(stats_.latency_ms_smoothed * 1e-3 / opts_.dt - 1e-9));
  return t;
}

bool ActionScheduler::should_request(int64_t now_ns) {
  if (in_flight_) {
    if (now_ns - request_stamp_ <= static_cast<int64_t>(opts_.request_timeout * 1e9)) return false;
    in_flight_ = false;  // stalled or restarted policy: ask again
    stats_.request_timeouts++;
  }
  return count_ <= threshold();
}

void ActionScheduler::on_request(int64_t observation_stamp_ns) {
  in_flight_ = true;
  request_stamp_ = observation_stamp_ns;
  stats_.requests++;
}

void ActionScheduler::merge_row(int slot, const float* a, int overlap_index) {
  float* acc = acc_.data() + static_cast<size_t>(slot) * dim_;
  const bool overlap = slot < count_ && npred_[slot] > 0;
  if (!overlap || opts_.merge == MergePolicy::kReplace ||
      (opts_.merge == MergePolicy::kBlend && overlap_index >= opts_.blend_steps)) {
    std::copy(a, a + dim_, acc);
    wsum_[slot] = 1.0;
    npred_[slot] = 1;
    return;
  }
  if (opts_.merge == MergePolicy::kTemporalEnsemble) {
    // ACT: the i-th prediction for a tick (0 the oldest) weighs exp(-k * i).
    const double w = std::exp(-opts_.ensemble_k * npred_[slot]);
    for (int d = 0; d < dim_; ++d) acc[d] = static_cast<float>(acc[d] + w * a[d]);
    wsum_[slot] += w;
    npred_[slot]++;
    return;
  }
  // kBlend: the new chunk's share grows linearly over the first blend_steps overlapping ticks.
  const double alpha = static_cast<double>(overlap_index + 1) / (opts_.blend_steps + 1);
  for (int d = 0; d < dim_; ++d) {
    const double old = acc[d] / wsum_[slot];
    acc[d] = static_cast<float>((1.0 - alpha) * old + alpha * a[d]);
  }
  wsum_[slot] = 1.0;
  npred_[slot] = 1;
}

ChunkResult ActionScheduler::add_chunk(const float* actions, int horizon,
                                       int64_t observation_stamp_ns, int64_t now_ns) {
  if (in_flight_ && observation_stamp_ns == request_stamp_) in_flight_ = false;
  bool finite = horizon > 0 && horizon <= opts_.max_horizon && actions;
  for (int i = 0; finite && i < horizon * dim_; ++i) finite = std::isfinite(actions[i]);
  if (!finite) {
    stats_.rejected_chunks++;
    return ChunkResult::kRejected;
  }
  const double latency_ms = (now_ns - observation_stamp_ns) * 1e-6;
  stats_.latency_ms_last = latency_ms;
  stats_.latency_ms_smoothed =
      stats_.chunks + stats_.stale_chunks == 0
          ? latency_ms
          : (1 - kLatencyAlpha) * stats_.latency_ms_smoothed + kLatencyAlpha * latency_ms;
  const int64_t first_tick = tick_of(observation_stamp_ns);
  // Rows meant for ticks already executed are stale: the robot is past them.
  const int64_t stale = std::max<int64_t>(0, next_tick_ - first_tick);
  if (stale >= horizon) {
    stats_.stale_chunks++;
    return ChunkResult::kAllStale;
  }
  stats_.stale_actions += static_cast<uint64_t>(stale);
  const int i0 = static_cast<int>(stale);
  const int64_t slot0 = first_tick + i0 - next_tick_;  // >= 0
  if (slot0 >= cap_) {
    stats_.rejected_chunks++;  // stamped further ahead of this clock than the plan can hold
    return ChunkResult::kRejected;
  }
  // A chunk stamped ahead of the plan's end leaves a gap: those ticks hold.
  for (int s = count_; s < slot0; ++s) {
    hold_action(acc_.data() + static_cast<size_t>(s) * dim_);
    wsum_[s] = 1.0;
    npred_[s] = 0;
  }
  const int end = static_cast<int>(std::min<int64_t>(cap_, slot0 + (horizon - i0)));
  for (int s = static_cast<int>(slot0); s < end; ++s)
    merge_row(s, actions + static_cast<size_t>(i0 + s - slot0) * dim_, s - static_cast<int>(slot0));
  // Replace and blend end where the new chunk ends; the ensemble keeps longer old rows.
  count_ = opts_.merge == MergePolicy::kTemporalEnsemble ? std::max(count_, end) : end;
  stats_.chunks++;
  return ChunkResult::kMerged;
}

void ActionScheduler::hold_action(float* out) const {
  for (int d = 0; d < dim_; ++d) out[d] = keep_last_[d] && has_last_ ? last_[d] : hold_[d];
}

TickResult ActionScheduler::tick(int64_t now_ns, float* out) {
  advance_to(std::max(tick_of(now_ns), next_tick_));
  stats_.ticks++;
  TickResult r = TickResult::kAction;
  if (count_ > 0 && npred_[0] > 0) {
    for (int d = 0; d < dim_; ++d) out[d] = static_cast<float>(acc_[d] / wsum_[0]);
  } else {
    hold_action(out);  // never the last motion again, never a guess beyond the plan
    stats_.holds++;
    r = TickResult::kHold;
  }
  std::copy(out, out + dim_, last_.begin());
  has_last_ = true;
  advance_to(next_tick_ + 1);
  return r;
}

}  // namespace smodp::sdk
