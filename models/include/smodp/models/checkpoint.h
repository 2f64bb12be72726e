// A model checkpoint: every tensor of the tensor list as float32, plus the config and free
// metadata. Stored as safetensors with the config JSON under __metadata__["smodp.config"].
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "smodp/models/config.h"
#include "smodp/models/safetensors.h"

namespace smodp::models {

inline constexpr const char* kConfigMetadataKey = "smodp.config";

struct Checkpoint {
  ModelConfig config;
  std::map<std::string, std::vector<float>> tensors;
  std::map<std::string, std::string> metadata;

  std::vector<float>& at(const std::string& name);
  const std::vector<float>& at(const std::string& name) const;
};

// Reads a checkpoint and checks it against the tensor list of its config: every tensor
// present with its shape, no unknown tensor, every value finite. `config_override` (a config
// given on the command line) must agree with the one stored in the file, if any.
// Throws SafeTensorsError naming the file and the tensor.
Checkpoint read_checkpoint(const std::string& path, const ModelConfig* config_override = nullptr);
Checkpoint checkpoint_from_safetensors(const SafeTensorsFile& f, const std::string& what,
                                       const ModelConfig* config_override);
void write_checkpoint(const Checkpoint& ckpt, const std::string& path);

// The initialisation a trainer uses (documented in docs/model.md):
//   linear and conv weights and biases ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)),
//   norm weights 1, norm biases 0, embeddings ~ N(0, 0.02^2),
//   statistics neutral (image mean 0.5 std 0.25, proprio mean 0 std 1, actions [-1, 1]).
// Deterministic for a seed on every platform.
Checkpoint init_checkpoint(const ModelConfig& cfg, uint64_t seed);

}  // namespace smodp::models
