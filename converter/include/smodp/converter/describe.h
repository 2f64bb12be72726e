// The report of `smodp inspect`: everything a deployment engineer asks about a model file,
// as JSON (for tools and tests) and as text.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "smodp/runtime/model.h"

namespace smodp::converter {

struct DescribeOptions {
  bool tensors = false;                // include the per-tensor table
  std::string checksums = "verified";  // what to report about the checksums
};

// Keys: file_bytes, format_version, config, parameters, tensor_count, weight_bytes, modules[],
// experts[] (per layer and expert), arena_bytes, plan, tasks[], skills[], provenance,
// quantization, checksums, and tensors[] when asked. Byte counts split int8 data, scales and
// float32 data so per-expert numbers add up to the module and the module totals to
// weight_bytes.
nlohmann::json describe_model(const runtime::ModelView& model, const DescribeOptions& opts = {});

// Human-readable rendering of describe_model()'s JSON.
std::string describe_text(const nlohmann::json& report);

}  // namespace smodp::converter
