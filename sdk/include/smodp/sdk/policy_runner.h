// The SDK's C++ entry point: a model file mapped read-only, its arena, and a runtime policy,
// owned together. Everything is set up in load(); act() forwards to the allocation-free
// runtime.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "smodp/runtime/model.h"
#include "smodp/runtime/policy.h"

namespace smodp::sdk {

// A read-only mapping of a file, unmapped on destruction.
class MappedFile {
 public:
  static std::unique_ptr<MappedFile> open(const std::string& path, std::string* error);
  ~MappedFile();
  const uint8_t* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  MappedFile() = default;
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
};

struct RunnerOptions {
  runtime::PolicyOptions policy;
  bool verify_checksums = true;
};

class PolicyRunner {
 public:
  // Maps `model_path`, verifies it, allocates the arena the file's plan asks for and creates
  // the policy. Returns null with a message in `error` on any failure.
  static std::unique_ptr<PolicyRunner> load(const std::string& model_path,
                                            const RunnerOptions& opts, std::string* error);
  ~PolicyRunner();

  const models::ModelConfig& config() const { return view_.config(); }
  const runtime::ModelView& view() const { return view_; }
  runtime::Policy& policy() { return policy_; }
  size_t arena_bytes() const { return arena_bytes_; }

  // A task of the model's task table by name or instruction; -1 if none.
  int find_task(const std::string& name_or_instruction) const;

  runtime::Status act(const runtime::Observation& obs, const runtime::Goal& goal, uint64_t seed,
                      runtime::ActResult* out) {
    return policy_.act(obs, goal, seed, out);
  }

 private:
  PolicyRunner() = default;
  std::unique_ptr<MappedFile> file_;
  runtime::ModelView view_;
  runtime::Policy policy_;
  void* arena_ = nullptr;
  size_t arena_bytes_ = 0;
};

}  // namespace smodp::sdk
