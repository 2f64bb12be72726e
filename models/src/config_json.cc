#include "smodp/models/config_json.h"

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "builtin_configs.h"
#include "smodp/models/atomic_file.h"

namespace smodp::models {
namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& key, const std::string& why) {
  throw ConfigError("config key '" + key + "': " + why);
}

int get_int(const json& v, const std::string& key) {
  if (!v.is_number_integer()) bad(key, "must be an integer");
  const auto x = v.get<int64_t>();
  if (x < -(1LL << 30) || x > (1LL << 30)) bad(key, "out of range");
  return static_cast<int>(x);
}

float get_float(const json& v, const std::string& key) {
  if (!v.is_number()) bad(key, "must be a number");
  return v.get<float>();
}

bool get_bool(const json& v, const std::string& key) {
  if (!v.is_boolean()) bad(key, "must be true or false");
  return v.get<bool>();
}

std::string get_string(const json& v, const std::string& key) {
  if (!v.is_string()) bad(key, "must be a string");
  return v.get<std::string>();
}

}  // namespace

ModelConfig config_from_json(const std::string& text) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number beyond double
    throw ConfigError(std::string("config is not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw ConfigError("config must be a JSON object");

  ModelConfig c;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& k = it.key();
    const json& v = it.value();
    if (k == "name") {
      const auto s = get_string(v, k);
      if (s.empty() || s.size() >= kNameLen) bad(k, "must have 1 to 31 characters");
      std::snprintf(c.name, sizeof(c.name), "%s", s.c_str());
    } else if (k == "d_model")
      c.d_model = get_int(v, k);
    else if (k == "n_layers")
      c.n_layers = get_int(v, k);
    else if (k == "n_heads")
      c.n_heads = get_int(v, k);
    else if (k == "n_experts")
      c.n_experts = get_int(v, k);
    else if (k == "top_k")
      c.top_k = get_int(v, k);
    else if (k == "expert_hidden")
      c.expert_hidden = get_int(v, k);
    else if (k == "router_hidden")
      c.router_hidden = get_int(v, k);
    else if (k == "router_temperature")
      c.router_temperature = get_float(v, k);
    else if (k == "renormalize_gates")
      c.renormalize_gates = get_bool(v, k);
    else if (k == "attention") {
      if (!parse_attention(get_string(v, k).c_str(), &c.attention))
        bad(k, "must be one of block, causal, full");
    } else if (k == "routing") {
      if (!parse_routing(get_string(v, k).c_str(), &c.routing))
        bad(k, "must be one of skill, noise, dense");
    } else if (k == "horizon")
      c.horizon = get_int(v, k);
    else if (k == "action_dim")
      c.action_dim = get_int(v, k);
    else if (k == "proprio_dim")
      c.proprio_dim = get_int(v, k);
    else if (k == "n_exec")
      c.n_exec = get_int(v, k);
    else if (k == "n_views")
      c.n_views = get_int(v, k);
    else if (k == "n_frames")
      c.n_frames = get_int(v, k);
    else if (k == "image_size")
      c.image_size = get_int(v, k);
    else if (k == "tokens_per_view")
      c.tokens_per_view = get_int(v, k);
    else if (k == "pool_cells")
      c.pool_cells = get_int(v, k);
    else if (k == "goal_film")
      c.goal_film = get_bool(v, k);
    else if (k == "cnn_channels") {
      if (!v.is_array() || v.empty() || v.size() > kMaxCnnStages)
        bad(k, "must be a list of 1 to 6 channel counts");
      c.cnn_stages = static_cast<int>(v.size());
      for (int i = 0; i < kMaxCnnStages; ++i)
        c.cnn_channels[i] = i < c.cnn_stages ? get_int(v[i], k) : 0;
    } else if (k == "gn_groups")
      c.gn_groups = get_int(v, k);
    else if (k == "text_dim")
      c.text_dim = get_int(v, k);
    else if (k == "skill_hidden")
      c.skill_hidden = get_int(v, k);
    else if (k == "train_steps")
      c.train_steps = get_int(v, k);
    else if (k == "infer_steps")
      c.infer_steps = get_int(v, k);
    else if (k == "schedule") {
      if (!parse_schedule(get_string(v, k).c_str(), &c.schedule))
        bad(k, "must be squaredcos_cap_v2 or linear");
    } else if (k == "prediction") {
      if (!parse_prediction(get_string(v, k).c_str(), &c.prediction))
        bad(k, "must be epsilon or v");
    } else if (k == "lambda_lb")
      c.lambda_lb = get_float(v, k);
    else if (k == "lambda_inter")
      c.lambda_inter = get_float(v, k);
    else if (k == "lambda_intra")
      c.lambda_intra = get_float(v, k);
    else if (k == "contrastive_temperature")
      c.contrastive_temperature = get_float(v, k);
    else if (k == "keep_ratio")
      c.keep_ratio = get_float(v, k);
    else if (k == "load_balance") {
      if (!parse_load_balance(get_string(v, k).c_str(), &c.load_balance))
        bad(k, "must be one of tokens, context_and_chunks");
    } else if (k == "intra_layers") {
      if (v.is_string() && v.get<std::string>() == "all") {
        c.intra_layers_mask = 0;
      } else if (v.is_array() && !v.empty()) {
        c.intra_layers_mask = 0;
        for (const auto& x : v) {
          const int l = get_int(x, k);
          if (l < 0 || l >= 32) bad(k, "layer index out of range");
          c.intra_layers_mask |= 1u << l;
        }
      } else {
        bad(k, "must be \"all\" or a non-empty list of layer indices");
      }
    } else {
      bad(k, "unknown key");
    }
  }
  char err[256];
  if (!validate(c, err, sizeof(err))) throw ConfigError(err);
  return c;
}

std::string config_to_json(const ModelConfig& c, int indent) {
  json j = json::object();
  j["name"] = std::string(c.name);
  j["d_model"] = c.d_model;
  j["n_layers"] = c.n_layers;
  j["n_heads"] = c.n_heads;
  j["n_experts"] = c.n_experts;
  j["top_k"] = c.top_k;
  j["expert_hidden"] = c.expert_hidden;
  j["router_hidden"] = c.router_hidden;
  j["router_temperature"] = c.router_temperature;
  j["renormalize_gates"] = c.renormalize_gates;
  j["attention"] = to_string(c.attention);
  j["routing"] = to_string(c.routing);
  j["horizon"] = c.horizon;
  j["action_dim"] = c.action_dim;
  j["proprio_dim"] = c.proprio_dim;
  j["n_exec"] = c.n_exec;
  j["n_views"] = c.n_views;
  j["n_frames"] = c.n_frames;
  j["image_size"] = c.image_size;
  j["tokens_per_view"] = c.tokens_per_view;
  if (c.pool_cells != 0) j["pool_cells"] = c.pool_cells;  // absent: a token per cell
  if (c.goal_film) j["goal_film"] = true;                 // absent: no goal scaling
  json ch = json::array();
  for (int i = 0; i < c.cnn_stages; ++i) ch.push_back(c.cnn_channels[i]);
  j["cnn_channels"] = ch;
  j["gn_groups"] = c.gn_groups;
  j["text_dim"] = c.text_dim;
  j["skill_hidden"] = c.skill_hidden;
  j["train_steps"] = c.train_steps;
  j["infer_steps"] = c.infer_steps;
  j["schedule"] = to_string(c.schedule);
  // Absent: epsilon, so every earlier config and checkpoint reads and writes as before.
  if (c.prediction != Prediction::kEpsilon) j["prediction"] = to_string(c.prediction);
  j["lambda_lb"] = c.lambda_lb;
  j["lambda_inter"] = c.lambda_inter;
  j["lambda_intra"] = c.lambda_intra;
  j["contrastive_temperature"] = c.contrastive_temperature;
  j["keep_ratio"] = c.keep_ratio;
  if (c.intra_layers_mask == 0) {
    j["intra_layers"] = "all";
  } else {
    json l = json::array();
    for (int i = 0; i < 32; ++i)
      if ((c.intra_layers_mask >> i) & 1u) l.push_back(i);
    j["intra_layers"] = l;
  }
  j["load_balance"] = to_string(c.load_balance);
  return j.dump(indent);
}

std::vector<std::string> builtin_config_names() {
  std::vector<std::string> out;
  for (const auto& e : kBuiltinConfigs) out.emplace_back(e.name);
  return out;
}

std::string builtin_config_json(const std::string& name) {
  for (const auto& e : kBuiltinConfigs)
    if (name == e.name) return e.json;
  return {};
}

ModelConfig load_config(const std::string& name_or_path) {
  const std::string builtin = builtin_config_json(name_or_path);
  if (!builtin.empty()) return config_from_json(builtin);
  std::ifstream f(name_or_path, std::ios::binary);
  if (!f) {
    std::string names;
    for (const auto& n : builtin_config_names()) names += (names.empty() ? "" : ", ") + n;
    throw ConfigError("no built-in config named '" + name_or_path + "' (built-in: " + names +
                      ") and no such file");
  }
  std::stringstream ss;
  ss << f.rdbuf();
  try {
    return config_from_json(ss.str());
  } catch (const ConfigError& e) {
    throw ConfigError(name_or_path + ": " + e.what());
  }
}

void save_config(const ModelConfig& cfg, const std::string& path) {
  try {
    write_file_atomic(path, config_to_json(cfg) + "\n");
  } catch (const FileWriteError& e) {
    throw ConfigError(e.what());
  }
}

bool operator==(const ModelConfig& a, const ModelConfig& b) {
  return config_to_json(a, -1) == config_to_json(b, -1);
}

bool same_network(const ModelConfig& a, const ModelConfig& b) {
  ModelConfig x = b;
  std::memcpy(x.name, a.name, sizeof(x.name));
  x.n_exec = a.n_exec;
  x.lambda_lb = a.lambda_lb;
  x.lambda_inter = a.lambda_inter;
  x.lambda_intra = a.lambda_intra;
  x.contrastive_temperature = a.contrastive_temperature;
  x.keep_ratio = a.keep_ratio;
  x.intra_layers_mask = a.intra_layers_mask;
  x.load_balance = a.load_balance;
  x.prediction = a.prediction;
  return a == x;
}

}  // namespace smodp::models
