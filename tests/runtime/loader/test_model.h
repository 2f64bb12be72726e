// Builds valid .smodp files straight from the schema, without the converter, so the loader's
// tests (and the fuzzer's seed) also build in the runtime-only configuration.
#pragma once

#include <cstdint>
#include <vector>

#include "smodp/models/config.h"

namespace smodp::testing {

struct TestModelOptions {
  bool int8_experts = true;      // expert linear weights as int8, the rest f32
  bool int8_all_linear = false;  // every linear weight as int8
  bool int4_experts = false;     // expert linear weights as int4 (wins over int8_experts)
  int tasks = 2;
  int skills = 2;
  uint32_t format_version = 0;   // 0: 3 with int4 tensors, else 2 (what the converter writes)
  int64_t plan_arena_delta = 0;  // added to the stored arena_bytes (a plan from elsewhere)
};

// The tiny config (the ModelConfig defaults), named "tiny".
models::ModelConfig tiny_config();

// A complete, valid model file: deterministic values, every checksum filled in. The vector's
// storage (operator new) satisfies the loader's 8-byte base alignment.
std::vector<uint8_t> build_test_model(const models::ModelConfig& cfg,
                                      const TestModelOptions& opts = {});

// Recomputes every tensor's data/scales CRC and the whole-file CRC, so a test can change a
// value and reach the value checks behind the checksums.
void refresh_checksums(std::vector<uint8_t>& file);

}  // namespace smodp::testing
