#include "smodp/models/config.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <initializer_list>

namespace smodp::models {
namespace {

bool fail(char* err, size_t len, const char* key, const char* why) {
  if (err && len) std::snprintf(err, len, "config key '%s': %s", key, why);
  return false;
}

bool positive(int v, const char* key, char* err, size_t len) {
  if (v > 0) return true;
  return fail(err, len, key, "must be a positive integer");
}

}  // namespace

int ModelConfig::pool_grid() const {
  const int cells = vision_cells();
  for (int g = 1; g * g <= cells; ++g)
    if (g * g == cells) return g;
  return 0;
}

int ModelConfig::feature_size() const {
  // The stem halves the image, every down-sampling between stages halves it again.
  int s = image_size;
  for (int i = 0; i < cnn_stages; ++i) s /= 2;
  return s;
}

bool validate(const ModelConfig& c, char* err, size_t len) {
  if (c.name[0] == '\0') return fail(err, len, "name", "must not be empty");
  if (!std::memchr(c.name, '\0', kNameLen))
    return fail(err, len, "name", "longer than 31 characters");
  struct {
    int v;
    const char* key;
  } pos[] = {{c.d_model, "d_model"},
             {c.n_layers, "n_layers"},
             {c.n_heads, "n_heads"},
             {c.n_experts, "n_experts"},
             {c.top_k, "top_k"},
             {c.expert_hidden, "expert_hidden"},
             {c.router_hidden, "router_hidden"},
             {c.horizon, "horizon"},
             {c.action_dim, "action_dim"},
             {c.proprio_dim, "proprio_dim"},
             {c.n_exec, "n_exec"},
             {c.n_views, "n_views"},
             {c.n_frames, "n_frames"},
             {c.image_size, "image_size"},
             {c.tokens_per_view, "tokens_per_view"},
             {c.cnn_stages, "cnn_stages"},
             {c.gn_groups, "gn_groups"},
             {c.text_dim, "text_dim"},
             {c.skill_hidden, "skill_hidden"},
             {c.train_steps, "train_steps"},
             {c.infer_steps, "infer_steps"}};
  for (const auto& p : pos)
    if (!positive(p.v, p.key, err, len)) return false;

  if (c.d_model % c.n_heads != 0) return fail(err, len, "n_heads", "must divide d_model");
  if (c.n_layers > kMaxLayers) return fail(err, len, "n_layers", "at most 32 layers");
  if (c.n_experts > kMaxExperts) return fail(err, len, "n_experts", "at most 64 experts");
  if (c.top_k > c.n_experts) return fail(err, len, "top_k", "must not exceed n_experts");
  if (c.n_exec > c.horizon) return fail(err, len, "n_exec", "must not exceed horizon");
  if (c.cnn_stages > kMaxCnnStages) return fail(err, len, "cnn_channels", "at most 6 stages");
  for (int i = 0; i < c.cnn_stages; ++i) {
    if (c.cnn_channels[i] <= 0)
      return fail(err, len, "cnn_channels", "every stage needs a positive channel count");
    if (c.cnn_channels[i] % c.gn_groups != 0)
      return fail(err, len, "gn_groups", "must divide every entry of cnn_channels");
  }
  const char* cells_key = c.pool_cells != 0 ? "pool_cells" : "tokens_per_view";
  if (c.pool_cells < 0) return fail(err, len, "pool_cells", "must be 0 or a positive integer");
  if (c.pool_grid() == 0)
    return fail(err, len, cells_key, "must be a perfect square (1, 4, 9, 16, ...)");
  if (c.vision_cells() % c.tokens_per_view != 0)
    return fail(err, len, "tokens_per_view", "must divide pool_cells (cells per token)");
  {
    int s = c.image_size;
    for (int i = 0; i < c.cnn_stages; ++i) {
      if (s % 2 != 0) return fail(err, len, "image_size", "must be divisible by 2^cnn_stages");
      s /= 2;
    }
    if (s % c.pool_grid() != 0)
      return fail(err, len, cells_key,
                  "the pooling grid must divide the CNN's output size "
                  "(image_size / 2^cnn_stages)");
  }
  if (c.d_model % 2 != 0)
    return fail(err, len, "d_model", "must be even (sinusoidal step embedding)");
  if (!(c.router_temperature > 0.0f) || !std::isfinite(c.router_temperature))
    return fail(err, len, "router_temperature", "must be a positive finite number");
  if (c.infer_steps > c.train_steps)
    return fail(err, len, "infer_steps", "must not exceed train_steps");
  if (c.train_steps % c.infer_steps != 0)
    return fail(err, len, "infer_steps", "must divide train_steps (evenly spaced DDIM steps)");
  if (!(c.contrastive_temperature > 0.0f) || !std::isfinite(c.contrastive_temperature))
    return fail(err, len, "contrastive_temperature", "must be a positive finite number");
  if (!(c.keep_ratio > 0.0f && c.keep_ratio <= 1.0f))
    return fail(err, len, "keep_ratio", "must be in (0, 1]");
  for (float v : {c.lambda_lb, c.lambda_inter, c.lambda_intra})
    if (!(v >= 0.0f) || !std::isfinite(v))
      return fail(err, len, "lambda_*", "loss weights must be finite and non-negative");
  if (c.n_layers < 32 && (c.intra_layers_mask >> c.n_layers) != 0)
    return fail(err, len, "intra_layers", "names a layer >= n_layers");
  if (static_cast<int>(c.attention) > 2) return fail(err, len, "attention", "unknown mode");
  if (static_cast<int>(c.routing) > 2) return fail(err, len, "routing", "unknown mode");
  if (static_cast<int>(c.schedule) > 1) return fail(err, len, "schedule", "unknown schedule");
  if (static_cast<int>(c.load_balance) > 1) return fail(err, len, "load_balance", "unknown mode");
  if (static_cast<int>(c.prediction) > 1) return fail(err, len, "prediction", "unknown target");
  return true;
}

const char* to_string(AttentionMode m) {
  switch (m) {
    case AttentionMode::kBlock:
      return "block";
    case AttentionMode::kCausal:
      return "causal";
    case AttentionMode::kFull:
      return "full";
  }
  return "?";
}
const char* to_string(RoutingMode m) {
  switch (m) {
    case RoutingMode::kSkill:
      return "skill";
    case RoutingMode::kNoise:
      return "noise";
    case RoutingMode::kDense:
      return "dense";
  }
  return "?";
}
const char* to_string(NoiseSchedule s) {
  switch (s) {
    case NoiseSchedule::kSquaredCosCapV2:
      return "squaredcos_cap_v2";
    case NoiseSchedule::kLinear:
      return "linear";
  }
  return "?";
}

const char* to_string(LoadBalance b) {
  switch (b) {
    case LoadBalance::kTokens:
      return "tokens";
    case LoadBalance::kContextAndChunks:
      return "context_and_chunks";
  }
  return "?";
}
const char* to_string(Prediction p) {
  switch (p) {
    case Prediction::kEpsilon:
      return "epsilon";
    case Prediction::kV:
      return "v";
  }
  return "?";
}

bool parse_attention(const char* s, AttentionMode* out) {
  for (auto m : {AttentionMode::kBlock, AttentionMode::kCausal, AttentionMode::kFull})
    if (std::strcmp(s, to_string(m)) == 0) return *out = m, true;
  return false;
}
bool parse_routing(const char* s, RoutingMode* out) {
  for (auto m : {RoutingMode::kSkill, RoutingMode::kNoise, RoutingMode::kDense})
    if (std::strcmp(s, to_string(m)) == 0) return *out = m, true;
  return false;
}
bool parse_load_balance(const char* s, LoadBalance* out) {
  for (auto m : {LoadBalance::kTokens, LoadBalance::kContextAndChunks})
    if (std::strcmp(s, to_string(m)) == 0) return *out = m, true;
  return false;
}
bool parse_prediction(const char* s, Prediction* out) {
  for (auto m : {Prediction::kEpsilon, Prediction::kV})
    if (std::strcmp(s, to_string(m)) == 0) return *out = m, true;
  return false;
}
bool parse_schedule(const char* s, NoiseSchedule* out) {
  for (auto m : {NoiseSchedule::kSquaredCosCapV2, NoiseSchedule::kLinear})
    if (std::strcmp(s, to_string(m)) == 0) return *out = m, true;
  return false;
}

}  // namespace smodp::models
