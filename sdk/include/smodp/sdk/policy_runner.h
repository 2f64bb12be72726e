// The SDK's C++ entry point: a model file mapped read-only, its arena, and a runtime policy,
// owned together. Everything is set up in load(); act() forwards to the allocation-free
// runtime.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "smodp/runtime/model.h"
#include "smodp/runtime/model_file.h"
#include "smodp/runtime/policy.h"

namespace smodp::sdk {

struct RunnerOptions {
  runtime::PolicyOptions policy;
  bool verify_checksums = true;
  // A caller-provided arena (64-byte aligned, at least the model's arena_bytes, outliving the
  // runner), e.g. a static buffer on a robot that allocates nothing after start-up. Null: the
  // runner allocates the arena the file's plan asks for.
  void* arena = nullptr;
  size_t arena_bytes = 0;
};

class PolicyRunner {
 public:
  // Maps `model_path`, verifies it, sets up the arena and creates the policy. On failure
  // returns the runtime's status (kIo when the file cannot be read, kArenaTooSmall for a
  // caller arena that does not fit, ...) with a message naming the file, and leaves `out` null.
  static runtime::Status load(const std::string& model_path, const RunnerOptions& opts,
                              std::unique_ptr<PolicyRunner>* out);
  ~PolicyRunner();
  PolicyRunner(const PolicyRunner&) = delete;
  PolicyRunner& operator=(const PolicyRunner&) = delete;

  const models::ModelConfig& config() const { return model_.view().config(); }
  const runtime::ModelView& view() const { return model_.view(); }
  runtime::Policy& policy() { return policy_; }
  size_t arena_bytes() const { return arena_bytes_; }
  bool owns_arena() const { return owned_arena_ != nullptr; }

  // A task of the model's task table by name or instruction; -1 if none.
  int find_task(const std::string& name_or_instruction) const;

  runtime::Status act(const runtime::Observation& obs, const runtime::Goal& goal, uint64_t seed,
                      runtime::ActResult* out) {
    return policy_.act(obs, goal, seed, out);
  }
  void reset() { policy_.reset(); }

 private:
  PolicyRunner() = default;
  runtime::ModelFile model_;
  runtime::Policy policy_;
  void* owned_arena_ = nullptr;
  size_t arena_bytes_ = 0;
};

}  // namespace smodp::sdk
