#include "smodp/runtime/profiler.h"

#include <chrono>
#include <cstring>

namespace smodp::runtime {
namespace {

constexpr size_t align8(size_t n) {
  return (n + 7) / 8 * 8;
}

}  // namespace

const char* to_string(ProfOp op) {
  switch (op) {
    case ProfOp::kVision:
      return "vision";
    case ProfOp::kContext:
      return "context";
    case ProfOp::kSkill:
      return "skill_predictor";
    case ProfOp::kStepEmbed:
      return "step_embedding";
    case ProfOp::kActionIn:
      return "action_in";
    case ProfOp::kAttention:
      return "attention";
    case ProfOp::kRouter:
      return "router";
    case ProfOp::kMoeNorm:
      return "moe_norm";
    case ProfOp::kExpert:
      return "expert";
    case ProfOp::kDenseFfn:
      return "dense_ffn";
    case ProfOp::kHead:
      return "head";
    case ProfOp::kSampler:
      return "sampler";
    case ProfOp::kOutput:
      return "output";
    case ProfOp::kStep:
      return "step";
    case ProfOp::kChunk:
      return "chunk";
    case ProfOp::kCount:
      break;
  }
  return "?";
}

size_t Profiler::events_per_chunk(const models::ModelConfig& c) {
  const size_t L = c.n_layers, S = c.infer_steps;
  const size_t E = c.has_moe() ? c.n_experts : 1;
  // At most 1 + S passes through the layers (the context pass and one per step), each with
  // attention, LN2, the context rows' router and up to E experts (or the dense FFN) per layer;
  // the chunk row's router once per layer, or per layer and step with noise routing; five
  // events per step (tau, action tokens, head, sampler, the step's span) and six per chunk
  // (vision, context, skill, initial noise, output, the chunk's span).
  return L * (1 + S) * (3 + E) + L * (1 + S) + 5 * S + 6;
}

size_t Profiler::required_bytes(const models::ModelConfig& c, int max_chunks) {
  if (max_chunks < 1 || !models::validate(c, nullptr, 0)) return 0;
  const size_t experts = static_cast<size_t>(c.n_layers) * c.n_experts;
  return align8(experts * sizeof(ProfExpertStats)) +
         events_per_chunk(c) * static_cast<size_t>(max_chunks) * sizeof(ProfEvent);
}

Status Profiler::init(const models::ModelConfig& c, int max_chunks, void* memory, size_t bytes) {
  events_ = nullptr;
  const size_t need = required_bytes(c, max_chunks);
  if (need == 0)
    return Status::Error(ErrorCode::kInvalidArgument, "profiler: bad config or max_chunks %d",
                         max_chunks);
  if (!memory || reinterpret_cast<uintptr_t>(memory) % 8 != 0)
    return Status::Error(ErrorCode::kInvalidArgument,
                         "profiler: memory null or not 8-byte aligned");
  if (bytes < need)
    return Status::Error(ErrorCode::kInvalidArgument, "profiler: %zu bytes given, %zu needed",
                         bytes, need);
  cfg_ = c;
  uint8_t* m = static_cast<uint8_t*>(memory);
  experts_ = reinterpret_cast<ProfExpertStats*>(m);
  events_ = reinterpret_cast<ProfEvent*>(
      m + align8(static_cast<size_t>(c.n_layers) * c.n_experts * sizeof(ProfExpertStats)));
  capacity_ = events_per_chunk(c) * static_cast<size_t>(max_chunks);
  clear();
  return Status::Ok();
}

void Profiler::clear() {
  if (!events_) return;
  for (auto& o : ops_) o = ProfOpStats();
  const int n = cfg_.n_layers * cfg_.n_experts;
  for (int i = 0; i < n; ++i) experts_[i] = ProfExpertStats();
  count_ = 0;
  dropped_ = 0;
  chunks_ = 0;
}

uint64_t Profiler::now() {
  return static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                   std::chrono::steady_clock::now().time_since_epoch())
                                   .count());
}

}  // namespace smodp::runtime
