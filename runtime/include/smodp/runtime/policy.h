// The SMoDP policy: one action chunk per act() call, executed from a verified model view in a
// caller-provided arena. act() performs no heap allocation, takes no lock and makes no system
// call; every buffer lives at the offset the memory plan gives it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

#include "smodp/models/config.h"
#include "smodp/runtime/kernels.h"
#include "smodp/runtime/model.h"
#include "smodp/runtime/status.h"
#include "smodp/runtime/trace.h"

namespace smodp::runtime {

// Per-op and per-(layer, expert) profiling (profiler.h). Left null, a hook costs one pointer
// test and reads no clock.
struct Profiler;

namespace exec {
class ThreadPool;
struct TensorIndex;
}  // namespace exec

struct PolicyOptions {
  KernelPath kernel = KernelPath::kAuto;
  // Require every linear of the model to be stored as float32 (a `--quantize none`
  // conversion), so the whole forward runs in float32: the executor's verification path.
  // int8-stored tensors are never dequantised into copies.
  bool fp32 = false;
  // Run every expert on every token with the gates of unchosen experts zeroed, instead of
  // only the chosen experts on their tokens: how dense MoE exports run, for comparison.
  // The result is bit-identical to sparse dispatch.
  bool dense_experts = false;
  const TraceSink* trace = nullptr;  // callbacks receive the chunk's intermediate values
  Profiler* profiler = nullptr;
  // Threads act() computes on, the calling thread included: threads - 1 workers are started
  // by create() and kept until the policy is destroyed. Large linears and convolutions are
  // split by output channel, so the chunk is bit-identical for any thread count. Workers
  // spin during act() and sleep between calls.
  int threads = 1;
};

// One observation: images[v * n_frames + f] for view v and frame f (oldest first), each
// uint8 HWC RGB of image_size x image_size; proprio[proprio_dim] for the current frame.
struct Observation {
  const uint8_t* const* images = nullptr;
  int image_count = 0;
  int image_width = 0;
  int image_height = 0;
  const float* proprio = nullptr;
  int proprio_dim = 0;
};

// The goal: a task of the model's task table, or a raw goal embedding of text_dim values.
struct Goal {
  int task_index = -1;
  const float* embedding = nullptr;
  int embedding_dim = 0;

  static Goal task(int index) {
    Goal g;
    g.task_index = index;
    return g;
  }
  static Goal raw(const float* values, int dim) {
    Goal g;
    g.embedding = values;
    g.embedding_dim = dim;
    return g;
  }
};

// What act() returns. Every pointer points into the arena and stays valid until the next
// act() or reset().
struct ActResult {
  const float* actions = nullptr;  // horizon x action_dim, de-normalised, row-major
  int horizon = 0;
  int action_dim = 0;
  const float* z_hat = nullptr;  // text_dim values: the predicted skill embedding
  int text_dim = 0;
  // The skill-table entry nearest to z_hat by cosine; -1 and null if the table is empty.
  int skill_index = -1;
  const char* skill_label = nullptr;
  float skill_cosine = 0.0f;
  // Experts of the action chunk per layer, ascending: n_layers x top_k. With noise routing
  // they change per denoising step; these are the last step's. Zero-sized with dense routing.
  const int32_t* experts = nullptr;
  const float* gates = nullptr;  // the gate of each of those experts
  int n_layers = 0;
  int top_k = 0;
};

// The weights of a policy without a model file: tensor refs in tensor-list order
// (models::for_each_tensor), e.g. a trainer's float32 checkpoint. Must outlive the policy.
struct PolicyWeights {
  models::ModelConfig config;
  const TensorRef* tensors = nullptr;  // tensor_count(config) entries
  int tensor_count = 0;
  const TaskRef* tasks = nullptr;
  int task_count = 0;
  const SkillRef* skills = nullptr;
  int skill_count = 0;
};

class Policy {
 public:
  Policy();
  ~Policy();
  Policy(const Policy&) = delete;
  Policy& operator=(const Policy&) = delete;

  // The arena must hold view.arena_bytes() bytes, 64-byte aligned; the view, its bytes and
  // the arena must outlive the policy.
  static Status create(const ModelView& view, void* arena, size_t arena_bytes,
                       const PolicyOptions& opts, Policy* out);
  // The same from in-memory weights; the arena must hold plan_memory(config).arena_bytes.
  static Status create(const PolicyWeights& weights, void* arena, size_t arena_bytes,
                       const PolicyOptions& opts, Policy* out);

  // Samples one action chunk. A bad observation or goal returns an error and leaves the
  // policy as it was. The same inputs and seed give the same chunk bit for bit.
  Status act(const Observation& obs, const Goal& goal, uint64_t seed, ActResult* out);

  // Forgets the last result (the arena's outputs are zeroed); the policy stays usable.
  void reset();

  bool ready() const { return ready_; }
  const models::ModelConfig& config() const { return cfg_; }
  KernelPath kernel_path() const { return path_; }
  const PolicyOptions& options() const { return opts_; }
  uint64_t chunks() const { return chunks_; }
  int threads() const;

 private:
  Status init(const PolicyWeights& w, void* arena, size_t arena_bytes, const PolicyOptions& o);

  bool ready_ = false;
  models::ModelConfig cfg_;
  MemoryPlan plan_;
  PolicyOptions opts_;
  KernelPath path_ = KernelPath::kScalar;
  uint8_t* arena_ = nullptr;
  const TensorRef* refs_ = nullptr;
  const TaskRef* tasks_ = nullptr;
  int task_count_ = 0;
  const SkillRef* skills_ = nullptr;
  int skill_count_ = 0;
  const ModelView* view_ = nullptr;
  uint64_t chunks_ = 0;
  std::unique_ptr<exec::ThreadPool> pool_;
  std::unique_ptr<exec::TensorIndex> tensors_;  // built once by create(), read by act()
};

}  // namespace smodp::runtime
