// Internal helpers of the loader: the stored config and plan against the runtime's own view.
#pragma once

#include "smodp/fb/smodp_model_generated.h"
#include "smodp/models/config.h"
#include "smodp/runtime/memory_plan.h"
#include "smodp/runtime/status.h"

namespace smodp::runtime::detail {

// fb::Config -> ModelConfig, then models::validate. kCorruptModel on any failure.
Status read_config(const fb::Config* in, models::ModelConfig* out);

// The stored plan must equal plan_memory(cfg) field by field; `expected` receives the
// runtime's plan. A differing plan is kUnsupportedModel (the file came from another planner).
Status check_plan(const fb::MemoryPlan* stored, const models::ModelConfig& cfg,
                  MemoryPlan* expected);

}  // namespace smodp::runtime::detail
