#include "smodp/models/checkpoint.h"

#include <cmath>

#include "smodp/models/config_json.h"
#include "smodp/models/diffusion.h"
#include "smodp/models/tensors.h"

namespace smodp::models {

std::vector<float>& Checkpoint::at(const std::string& name) {
  auto it = tensors.find(name);
  if (it == tensors.end()) throw SafeTensorsError("checkpoint has no tensor '" + name + "'");
  return it->second;
}

const std::vector<float>& Checkpoint::at(const std::string& name) const {
  auto it = tensors.find(name);
  if (it == tensors.end()) throw SafeTensorsError("checkpoint has no tensor '" + name + "'");
  return it->second;
}

Checkpoint checkpoint_from_safetensors(const SafeTensorsFile& f, const std::string& what,
                                       const ModelConfig* config_override) {
  Checkpoint ck;
  ck.metadata = f.metadata();
  auto it = f.metadata().find(kConfigMetadataKey);
  if (it != f.metadata().end()) {
    try {
      ck.config = config_from_json(it->second);
    } catch (const ConfigError& e) {
      throw SafeTensorsError(what + ": stored config is invalid: " + e.what());
    }
    if (config_override && *config_override != ck.config) {
      throw SafeTensorsError(what + ": the given config '" + config_override->name +
                             "' does not match the config stored in the checkpoint ('" +
                             ck.config.name + "'); omit --config to use the stored one");
    }
  } else if (config_override) {
    ck.config = *config_override;
  } else {
    throw SafeTensorsError(what + ": the checkpoint stores no config; pass one with --config");
  }

  const auto specs = tensor_list(ck.config);
  for (const auto& s : specs) {
    const SafeTensor* t = f.find(s.name);
    if (!t)
      throw SafeTensorsError(what + ": tensor '" + std::string(s.name) + "' " + shape_string(s) +
                             " required by config '" + ck.config.name + "' is missing");
    bool same = static_cast<int>(t->shape.size()) == s.rank;
    for (int i = 0; same && i < s.rank; ++i) same = t->shape[i] == s.shape[i];
    if (!same) {
      std::string got = "[";
      for (size_t i = 0; i < t->shape.size(); ++i)
        got += (i ? ", " : "") + std::to_string(t->shape[i]);
      throw SafeTensorsError(what + ": tensor '" + std::string(s.name) + "' has shape " + got +
                             "], config '" + ck.config.name + "' needs " + shape_string(s));
    }
    auto v = f.to_f32(s.name);
    for (size_t i = 0; i < v.size(); ++i)
      if (!std::isfinite(v[i]))
        throw SafeTensorsError(what + ": tensor '" + std::string(s.name) + "' holds a " +
                               (std::isnan(v[i]) ? "NaN" : "non-finite value") + " at index " +
                               std::to_string(i));
    ck.tensors.emplace(s.name, std::move(v));
  }
  for (const auto& t : f.tensors()) {
    bool known = false;
    for (const auto& s : specs) known = known || t.name == s.name;
    if (!known)
      throw SafeTensorsError(what + ": tensor '" + t.name + "' is not part of config '" +
                             ck.config.name + "' (wrong config?)");
  }
  return ck;
}

Checkpoint read_checkpoint(const std::string& path, const ModelConfig* config_override) {
  return checkpoint_from_safetensors(SafeTensorsFile::read(path), path, config_override);
}

void write_checkpoint(const Checkpoint& ck, const std::string& path) {
  SafeTensorsWriter w;
  for (const auto& [k, v] : ck.metadata) w.set_metadata(k, v);
  w.set_metadata(kConfigMetadataKey, config_to_json(ck.config, -1));
  for (const auto& s : tensor_list(ck.config)) {
    const auto& v = ck.at(s.name);
    if (static_cast<int64_t>(v.size()) != s.numel())
      throw SafeTensorsError("tensor '" + std::string(s.name) + "' has the wrong element count");
    w.add_f32(s.name, std::vector<int64_t>(s.shape, s.shape + s.rank), v.data());
  }
  w.write(path);
}

Checkpoint init_checkpoint(const ModelConfig& cfg, uint64_t seed) {
  Checkpoint ck;
  ck.config = cfg;
  uint64_t counter = 0;
  auto uniform = [&]() {  // in [0, 1)
    return static_cast<double>(noise_word(seed, counter++) >> 11) * 0x1p-53;
  };
  auto normal = [&]() {
    const double u1 = 1.0 - uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  };
  int64_t fan_in = 1;  // of the last weight, for its bias
  for_each_tensor(cfg, [&](const TensorSpec& s) {
    std::vector<float> v(static_cast<size_t>(s.numel()));
    const std::string name = s.name;
    if (name.rfind("ctx.film.", 0) == 0) {
      // Zero, and no draw: the goal scaling starts as the identity, and every other tensor
      // gets the values it gets without goal_film, so either start is the same network.
      ck.tensors.emplace(name, std::move(v));
      return;
    }
    switch (s.role) {
      case TensorRole::kLinearWeight:
      case TensorRole::kConvWeight: {
        fan_in = s.numel() / s.shape[0];
        const double b = 1.0 / std::sqrt(static_cast<double>(fan_in));
        for (auto& x : v) x = static_cast<float>((2.0 * uniform() - 1.0) * b);
        break;
      }
      case TensorRole::kBias: {
        const double b = 1.0 / std::sqrt(static_cast<double>(fan_in));
        for (auto& x : v) x = static_cast<float>((2.0 * uniform() - 1.0) * b);
        break;
      }
      case TensorRole::kNormWeight:
        for (auto& x : v) x = 1.0f;
        break;
      case TensorRole::kNormBias:
        for (auto& x : v) x = 0.0f;
        break;
      case TensorRole::kEmbedding:
        for (auto& x : v) x = static_cast<float>(0.02 * normal());
        break;
      case TensorRole::kStatistic: {
        float fill = 0.0f;
        if (name == "norm.image_mean")
          fill = 0.5f;
        else if (name == "norm.image_std")
          fill = 0.25f;
        else if (name == "norm.proprio_std")
          fill = 1.0f;
        else if (name == "norm.action_min")
          fill = -1.0f;
        else if (name == "norm.action_max")
          fill = 1.0f;
        for (auto& x : v) x = fill;
        break;
      }
    }
    ck.tensors.emplace(name, std::move(v));
  });
  ck.metadata["smodp.init_seed"] = std::to_string(seed);
  return ck;
}

}  // namespace smodp::models
