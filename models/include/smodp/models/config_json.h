// JSON form of ModelConfig, and the built-in configs (tiny, edge, paper, aloha).
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "smodp/models/config.h"

namespace smodp::models {

struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Parses and validates. Unknown keys, wrong types and inconsistent values throw ConfigError
// with a message naming the key. Keys not given keep ModelConfig's defaults.
ModelConfig config_from_json(const std::string& text);
std::string config_to_json(const ModelConfig& cfg, int indent = 2);

// `name_or_path` is a built-in config name or a path to a JSON file.
ModelConfig load_config(const std::string& name_or_path);
void save_config(const ModelConfig& cfg, const std::string& path);

std::vector<std::string> builtin_config_names();
// The JSON text of a built-in config, or empty if there is none of that name.
std::string builtin_config_json(const std::string& name);

bool operator==(const ModelConfig& a, const ModelConfig& b);
inline bool operator!=(const ModelConfig& a, const ModelConfig& b) {
  return !(a == b);
}
// True if a and b describe the same network: they may differ only in the name, n_exec, the
// training-loss settings (lambda_*, contrastive_temperature, keep_ratio, intra_layers,
// load_balance) and the prediction target (the same weights, read as eps or v), so b's
// training can continue from a's weights.
bool same_network(const ModelConfig& a, const ModelConfig& b);

}  // namespace smodp::models
