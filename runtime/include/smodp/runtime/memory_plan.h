// The arena plan: every buffer the executor uses, at a fixed offset. Computed from the config
// alone by plan_memory(); the converter stores its result in the model file and the loader
// requires the stored plan to equal the runtime's own, so the two cannot disagree.
#pragma once

#include <cstdint>

#include "smodp/models/config.h"
#include "smodp/runtime/status.h"

namespace smodp::runtime {

inline constexpr uint32_t kPlannerVersion = 2;
inline constexpr uint32_t kArenaAlignment = 64;
inline constexpr int kMaxPlanBuffers = 64;

struct PlanBuffer {
  char name[32];
  uint64_t offset;
  uint64_t size;
};

struct MemoryPlan {
  uint32_t planner_version = kPlannerVersion;
  uint64_t arena_bytes = 0;
  uint32_t alignment = kArenaAlignment;
  int count = 0;
  PlanBuffer buffers[kMaxPlanBuffers];

  const PlanBuffer* find(const char* name) const;
};

// Deterministic: the same config always gives the same plan, on every platform.
Status plan_memory(const models::ModelConfig& cfg, MemoryPlan* out);

}  // namespace smodp::runtime
