// libFuzzer target: any text given to config_from_json either yields a config that survives
// a round trip through JSON unchanged, or throws ConfigError; nothing else.
#include <cstddef>
#include <cstdint>
#include <string>

#include "smodp/models/config_json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const auto cfg = smodp::models::config_from_json(text);
    if (smodp::models::config_from_json(smodp::models::config_to_json(cfg)) != cfg)
      __builtin_trap();  // what the reader accepted, the writer must reproduce
  } catch (const smodp::models::ConfigError&) {
  }
  return 0;
}
