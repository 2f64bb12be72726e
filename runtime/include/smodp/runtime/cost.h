// What one action chunk costs at least, from the config and the tensors' storage: the weight
// bytes it must read and the multiply-accumulates it performs. With the machine's read
// bandwidth and MAC rate these give a latency floor: max(bytes / bandwidth, macs / rate).
#pragma once

#include <cstdint>

#include "smodp/runtime/model.h"
#include "smodp/runtime/policy.h"

namespace smodp::runtime {

struct ChunkCost {
  uint64_t weight_bytes = 0;  // weights read, each tensor counted once per phase that uses it
  uint64_t macs = 0;          // multiply-accumulates of linears, convolutions and attention
  uint64_t context_bytes = 0, step_bytes = 0;  // the once-per-chunk part and each step's
};

// `dense_experts`: every expert runs on every token (PolicyOptions::dense_experts). Context
// tokens route on their own, so the experts they use are bounded by min(E, T_ctx * k).
ChunkCost chunk_cost(const PolicyWeights& weights, bool dense_experts);
ChunkCost chunk_cost(const ModelView& view, bool dense_experts);

}  // namespace smodp::runtime
