// libFuzzer target: any byte string given to the safetensors reader must either parse into
// tensors whose bytes lie inside the buffer (every one converts to float32) or throw
// SafeTensorsError; never crash, leak or read out of bounds.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "smodp/models/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const auto f = smodp::models::SafeTensorsFile::parse(std::vector<uint8_t>(data, data + size));
    volatile float sink = 0;
    for (const auto& t : f.tensors()) {
      const std::vector<float> v = f.to_f32(t.name);
      if (static_cast<int64_t>(v.size()) != t.numel()) __builtin_trap();
      if (!v.empty()) sink = sink + v.front() + v.back();
    }
    (void)f.metadata().size();
  } catch (const smodp::models::SafeTensorsError&) {
  }
  return 0;
}
