#include "smodp/sdk/policy_runner.h"

#include <cstdlib>

namespace smodp::sdk {

runtime::Status PolicyRunner::load(const std::string& model_path, const RunnerOptions& opts,
                                   std::unique_ptr<PolicyRunner>* out) {
  using runtime::ErrorCode;
  using runtime::Status;
  if (!out) return Status::Error(ErrorCode::kInvalidArgument, "null output");
  out->reset();
  std::unique_ptr<PolicyRunner> r(new PolicyRunner);
  runtime::LoadOptions lo;
  lo.verify_checksums = opts.verify_checksums;
  Status s = runtime::ModelFile::open(model_path.c_str(), &r->model_, lo);
  if (!s.ok()) return s;
  const uint64_t need = r->model_.view().arena_bytes();
  void* arena = opts.arena;
  if (arena) {
    if (opts.arena_bytes < need)
      return Status::Error(
          ErrorCode::kArenaTooSmall, "%s: the caller's arena holds %zu bytes, the model needs %llu",
          model_path.c_str(), opts.arena_bytes, static_cast<unsigned long long>(need));
    r->arena_bytes_ = opts.arena_bytes;
  } else {
    const size_t a = runtime::kArenaAlignment;
    r->arena_bytes_ = static_cast<size_t>(need);
    r->owned_arena_ = std::aligned_alloc(a, (r->arena_bytes_ + a - 1) / a * a);
    if (!r->owned_arena_)
      return Status::Error(ErrorCode::kIo, "%s: cannot allocate the arena (%zu bytes)",
                           model_path.c_str(), r->arena_bytes_);
    arena = r->owned_arena_;
  }
  s = runtime::Policy::create(r->model_.view(), arena, r->arena_bytes_, opts.policy, &r->policy_);
  if (!s.ok())
    return Status::Error(s.code, "%s: %s: %s", model_path.c_str(), runtime::to_string(s.code),
                         s.message);
  *out = std::move(r);
  return Status::Ok();
}

PolicyRunner::~PolicyRunner() {
  std::free(owned_arena_);
}

int PolicyRunner::find_task(const std::string& name) const {
  return model_.view().find_task(name.c_str());
}

}  // namespace smodp::sdk
