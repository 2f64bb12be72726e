// Per-op and per-(layer, expert) profiling of Policy::act(). The profiler's memory is the
// caller's, sized once from the config (required_bytes); recording never allocates, locks or
// makes a system call (the clock is std::chrono::steady_clock, which Linux serves from the
// vDSO). Pass it in PolicyOptions::profiler; left null, every hook is one pointer test and no
// clock is read.
//
// What is recorded:
//  - aggregates that never overflow: per op (calls, time) and per (layer, expert) (calls,
//    context and action tokens routed, tokens computed, time, weight bytes read);
//  - an event log (op, layer, expert, step, start, duration, tokens) of `max_chunks` chunks,
//    for latency percentiles and the timeline; later events are counted as dropped.
#pragma once

#include <cstddef>
#include <cstdint>

#include "smodp/models/config.h"
#include "smodp/runtime/status.h"

namespace smodp::runtime {

// The ops of one chunk. Every instant of act() after the argument checks falls in exactly one
// of the ops below kStep; kStep and kChunk are spans that contain them (the timeline).
enum class ProfOp : uint8_t {
  kVision = 0,  // vision encoder of every view and frame
  kContext,     // proprio and goal tokens, positions
  kSkill,       // skill predictor and conditioning (z_hat, c, h_skill)
  kStepEmbed,   // tau(s)
  kActionIn,    // action tokens: act.in(x_s) + positions + tau(s)
  kAttention,   // LN1, q/k/v, masked attention, output projection, residual
  kRouter,      // router MLP and top-k (context rows per layer, the chunk row per layer)
  kMoeNorm,     // LN2 and the residual copy before the experts add into it
  kExpert,      // one expert on its tokens: gather, fc1, GELU, fc2, gated scatter-add
  kDenseFfn,    // the FFN of `routing: dense` models
  kHead,        // LN_f and the output projection
  kSampler,     // the DDIM update
  kOutput,      // de-normalisation and the skill read-out
  kStep,        // span: one denoising step
  kChunk,       // span: one act() call
  kCount
};
inline constexpr int kProfOpCount = static_cast<int>(ProfOp::kCount);
const char* to_string(ProfOp op);

struct ProfEvent {
  uint64_t start_ns;  // steady_clock, nanoseconds
  uint64_t dur_ns;
  uint32_t chunk;  // index of the chunk since init() or clear()
  int16_t step;    // denoising step, -1 for the once-per-chunk part
  int16_t layer;   // -1 outside the layers
  int16_t expert;  // kExpert only, else -1
  ProfOp op;
  uint8_t pad = 0;
  uint32_t tokens;  // kExpert: tokens computed; kRouter, kAttention: rows
};

struct ProfOpStats {
  uint64_t calls = 0;
  uint64_t ns = 0;
};

struct ProfExpertStats {
  uint64_t calls = 0;            // times the expert ran
  uint64_t context_tokens = 0;   // context tokens routed to it (over all its calls)
  uint64_t action_tokens = 0;    // action tokens routed to it
  uint64_t computed_tokens = 0;  // tokens it ran on (all of them with dense_experts)
  uint64_t ns = 0;
  uint64_t weight_bytes = 0;  // fc1 and fc2 weights, scales and biases, once per call
};

struct Profiler {
 public:
  // Bytes of profiler memory for `max_chunks` chunks of the event log; 0 if the config is
  // invalid or max_chunks < 1.
  static size_t required_bytes(const models::ModelConfig& cfg, int max_chunks);
  // Events one chunk of `cfg` records, at most (the log's capacity per chunk).
  static size_t events_per_chunk(const models::ModelConfig& cfg);

  // `memory` must hold required_bytes(cfg, max_chunks) bytes, 8-byte aligned, and outlive
  // the profiler. A profiler serves policies of this config only (Policy::create checks).
  Status init(const models::ModelConfig& cfg, int max_chunks, void* memory, size_t bytes);
  // Forgets everything recorded; the capacity stays.
  void clear();
  bool ready() const { return events_ != nullptr; }

  const models::ModelConfig& config() const { return cfg_; }
  uint32_t chunks() const { return chunks_; }  // act() calls recorded
  const ProfOpStats& op(ProfOp o) const { return ops_[static_cast<int>(o)]; }
  const ProfExpertStats& expert(int layer, int e) const {
    return experts_[layer * cfg_.n_experts + e];
  }
  const ProfEvent* events() const { return events_; }
  size_t event_count() const { return count_; }
  size_t event_capacity() const { return capacity_; }
  uint64_t dropped_events() const { return dropped_; }

  // The hooks, called by the runtime.
  static uint64_t now();
  void begin_chunk() {}
  void end_chunk(uint64_t t0) {
    record(ProfOp::kChunk, -1, -1, -1, 0, t0, now());
    ++chunks_;
  }
  // An op that ran from t0 to t1.
  void record(ProfOp o, int step, int layer, int expert, uint32_t tokens, uint64_t t0,
              uint64_t t1) {
    ProfOpStats& s = ops_[static_cast<int>(o)];
    ++s.calls;
    s.ns += t1 - t0;
    if (count_ < capacity_) {
      ProfEvent& e = events_[count_++];
      e.start_ns = t0;
      e.dur_ns = t1 - t0;
      e.chunk = chunks_;
      e.step = static_cast<int16_t>(step);
      e.layer = static_cast<int16_t>(layer);
      e.expert = static_cast<int16_t>(expert);
      e.op = o;
      e.tokens = tokens;
    } else {
      ++dropped_;
    }
  }
  void record_expert(int step, int layer, int e, uint32_t context_tokens, uint32_t action_tokens,
                     uint32_t computed, uint64_t weight_bytes, uint64_t t0, uint64_t t1) {
    ProfExpertStats& s = experts_[layer * cfg_.n_experts + e];
    ++s.calls;
    s.context_tokens += context_tokens;
    s.action_tokens += action_tokens;
    s.computed_tokens += computed;
    s.ns += t1 - t0;
    s.weight_bytes += weight_bytes;
    record(ProfOp::kExpert, step, layer, e, computed, t0, t1);
  }

 private:
  models::ModelConfig cfg_;
  ProfOpStats ops_[kProfOpCount];
  ProfExpertStats* experts_ = nullptr;  // n_layers x n_experts
  ProfEvent* events_ = nullptr;
  size_t capacity_ = 0, count_ = 0;
  uint64_t dropped_ = 0;
  uint32_t chunks_ = 0;
};

}  // namespace smodp::runtime
