// Executes action chunks on a robot whose controller runs at a fixed rate while the next chunk
// is computed: owns the planned actions, hands out the one for each control tick, says when to
// start the next inference, drops the actions that became stale while a chunk was computed and
// merges overlapping chunks. Time is the caller's clock in nanoseconds (the observation stamps'
// clock); action i of a chunk is meant for the control tick nearest stamp + i * dt. No DDS; no
// allocation after construction.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "smodp/sdk/action_limits.h"

namespace smodp::sdk {

enum class MergePolicy : uint8_t {
  kReplace = 0,           // the new chunk's actions replace the old from its first fresh one
  kTemporalEnsemble = 1,  // ACT: every prediction for a tick, weighted exp(-k * i), i = 0 oldest
  kBlend = 2,             // linear cross-fade from the old to the new over blend_steps ticks
};
const char* to_string(MergePolicy m);
bool parse_merge_policy(const std::string& s,
                        MergePolicy* out);  // replace, temporal_ensemble, blend

struct SchedulerOptions {
  int action_dim = 0;
  int max_horizon = 0;  // longest chunk accepted; storage is sized for it
  double dt = 0.05;     // control period, s
  // Start the next inference when at most this many planned actions remain (after the current
  // tick). The larger of the two forms applies.
  int threshold_actions = 0;
  double threshold_seconds = 0;
  // Add the measured inference latency (observation stamp to chunk arrival, smoothed) to the
  // threshold, so the next chunk arrives before the plan runs out rather than after.
  bool latency_aware = true;
  // A request with no chunk after this long is given up and may be made again (a node that
  // stalled or restarted). <= 0: 4 * horizon * dt.
  double request_timeout = 0;
  MergePolicy merge = MergePolicy::kReplace;
  double ensemble_k = 0.01;  // ACT's m: larger favours the older predictions more
  int blend_steps = 3;       // ticks over which kBlend fades to the new chunk
  HoldRule hold;
};

std::string validate(const SchedulerOptions& o);  // "" or the first problem

enum class ChunkResult : uint8_t {
  kMerged = 0,    // some actions were fresh and are planned
  kAllStale = 1,  // every action was meant for a tick already executed: dropped, counted
  kRejected = 2,  // a NaN/Inf, a horizon of 0 or above max_horizon: dropped, counted
};

enum class TickResult : uint8_t {
  kAction = 0,  // `out` is the planned action for this tick
  kHold = 1,    // nothing planned for this tick: `out` is the hold action
};

struct SchedulerStats {
  uint64_t ticks = 0;
  uint64_t holds = 0;     // ticks with no planned action
  uint64_t requests = 0;  // inferences asked for
  uint64_t request_timeouts = 0;
  uint64_t chunks = 0;        // merged
  uint64_t stale_chunks = 0;  // dropped: every action stale
  uint64_t rejected_chunks = 0;
  uint64_t stale_actions = 0;  // leading actions skipped in merged chunks
  double latency_ms_last = 0;  // observation stamp -> add_chunk, of the last chunk
  double latency_ms_smoothed = 0;
};

class ActionScheduler {
 public:
  // Throws std::invalid_argument with validate()'s message for bad options.
  explicit ActionScheduler(const SchedulerOptions& o);

  // Forgets the plan and any request (a new episode); tick numbering starts at `now_ns`.
  void reset(int64_t now_ns);

  // True when an inference should start now: the plan is short, no request is in flight (or
  // the last one timed out). The caller then captures an observation and calls on_request.
  bool should_request(int64_t now_ns);
  void on_request(int64_t observation_stamp_ns);

  // A chunk of `horizon` rows of action_dim floats answering the observation stamped
  // `observation_stamp_ns`, arriving at `now_ns`.
  ChunkResult add_chunk(const float* actions, int horizon, int64_t observation_stamp_ns,
                        int64_t now_ns);

  // The action for the control tick nearest `now_ns` (each tick once: a second call within the
  // same tick moves on to the next one). Ticks the caller skipped are dropped from the plan.
  TickResult tick(int64_t now_ns, float* out);

  // Planned actions from the next tick on.
  int remaining() const { return count_; }
  bool request_in_flight() const { return in_flight_; }
  int threshold() const;  // in actions, latency included
  const SchedulerStats& stats() const { return stats_; }
  const SchedulerOptions& options() const { return opts_; }

 private:
  int64_t tick_of(int64_t t_ns) const;
  void advance_to(int64_t tick);
  void merge_row(int slot, const float* a, int overlap_index);
  void hold_action(float* out) const;

  SchedulerOptions opts_;
  int dim_ = 0, cap_ = 0;
  int64_t dt_ns_ = 0, epoch_ns_ = 0;
  int64_t next_tick_ = 0;  // first tick not executed yet; plan slot 0 is this tick
  int count_ = 0;          // planned slots from next_tick_
  // Per slot: weighted sum of predictions, sum of weights, number of predictions.
  std::vector<float> acc_;
  std::vector<double> wsum_;
  std::vector<int> npred_;
  std::vector<float> last_, hold_;
  std::vector<uint8_t> keep_last_;
  bool has_last_ = false;
  bool in_flight_ = false;
  int64_t request_stamp_ = 0;
  SchedulerStats stats_;
};

}  // namespace smodp::sdk
