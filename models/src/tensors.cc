#include "smodp/models/tensors.h"

#include <cstdio>
#include <cstring>

namespace smodp::models {
namespace {

// Builds TensorSpecs without allocating and hands each to the visitor.
class Emitter {
 public:
  Emitter(TensorVisitor visit, void* user) : visit_(visit), user_(user) {}

  void set_scope(Module m, int layer = -1, int expert = -1) {
    module_ = m;
    layer_ = layer;
    expert_ = expert;
  }

  void emit(const char* name, TensorRole role, int rank, int64_t d0, int64_t d1 = 0, int64_t d2 = 0,
            int64_t d3 = 0) {
    TensorSpec s{};
    std::snprintf(s.name, sizeof(s.name), "%s", name);
    s.rank = rank;
    const int64_t dims[kMaxRank] = {d0, d1, d2, d3};
    for (int i = 0; i < kMaxRank; ++i) s.shape[i] = i < rank ? dims[i] : 0;
    s.role = role;
    s.module = module_;
    s.layer = layer_;
    s.expert = expert_;
    visit_(s, user_);
  }

  // A Linear(in -> out): "<prefix>.weight" [out, in] and "<prefix>.bias" [out].
  void linear(const char* prefix, int64_t out, int64_t in) {
    char n[kTensorNameLen];
    std::snprintf(n, sizeof(n), "%s.weight", prefix);
    emit(n, TensorRole::kLinearWeight, 2, out, in);
    std::snprintf(n, sizeof(n), "%s.bias", prefix);
    emit(n, TensorRole::kBias, 1, out);
  }

  void norm(const char* prefix, int64_t width) {
    char n[kTensorNameLen];
    std::snprintf(n, sizeof(n), "%s.weight", prefix);
    emit(n, TensorRole::kNormWeight, 1, width);
    std::snprintf(n, sizeof(n), "%s.bias", prefix);
    emit(n, TensorRole::kNormBias, 1, width);
  }

  void conv(const char* prefix, int64_t out, int64_t in) {
    char n[kTensorNameLen];
    std::snprintf(n, sizeof(n), "%s.weight", prefix);
    emit(n, TensorRole::kConvWeight, 4, out, in, 3, 3);
    std::snprintf(n, sizeof(n), "%s.bias", prefix);
    emit(n, TensorRole::kBias, 1, out);
  }

 private:
  TensorVisitor visit_;
  void* user_;
  Module module_ = Module::kVision;
  int layer_ = -1;
  int expert_ = -1;
};

void attention(Emitter& e, const char* prefix, int64_t d) {
  char n[kTensorNameLen];
  for (const char* p : {"q", "k", "v", "o"}) {
    std::snprintf(n, sizeof(n), "%s.%s", prefix, p);
    e.linear(n, d, d);
  }
}

}  // namespace

void for_each_tensor(const ModelConfig& cfg, TensorVisitor visit, void* user) {
  Emitter e(visit, user);
  const int64_t D = cfg.d_model;
  char n[kTensorNameLen];

  e.set_scope(Module::kStats);
  e.emit("norm.image_mean", TensorRole::kStatistic, 1, 3);
  e.emit("norm.image_std", TensorRole::kStatistic, 1, 3);
  e.emit("norm.proprio_mean", TensorRole::kStatistic, 1, cfg.proprio_dim);
  e.emit("norm.proprio_std", TensorRole::kStatistic, 1, cfg.proprio_dim);
  e.emit("norm.action_min", TensorRole::kStatistic, 1, cfg.action_dim);
  e.emit("norm.action_max", TensorRole::kStatistic, 1, cfg.action_dim);

  e.set_scope(Module::kVision);
  e.conv("vision.stem", cfg.cnn_channels[0], 3);
  e.norm("vision.stem_norm", cfg.cnn_channels[0]);
  for (int i = 0; i < cfg.cnn_stages; ++i) {
    const int64_t c = cfg.cnn_channels[i];
    std::snprintf(n, sizeof(n), "vision.stages.%d.conv1", i);
    e.conv(n, c, c);
    std::snprintf(n, sizeof(n), "vision.stages.%d.norm1", i);
    e.norm(n, c);
    std::snprintf(n, sizeof(n), "vision.stages.%d.conv2", i);
    e.conv(n, c, c);
    std::snprintf(n, sizeof(n), "vision.stages.%d.norm2", i);
    e.norm(n, c);
    if (i + 1 < cfg.cnn_stages) {
      std::snprintf(n, sizeof(n), "vision.stages.%d.down", i);
      e.conv(n, cfg.cnn_channels[i + 1], c);
      std::snprintf(n, sizeof(n), "vision.stages.%d.down_norm", i);
      e.norm(n, cfg.cnn_channels[i + 1]);
    }
  }
  e.linear("vision.proj", D, cfg.vision_token_width());
  e.emit("vision.view_embed", TensorRole::kEmbedding, 2, cfg.n_views, D);

  e.set_scope(Module::kContext);
  e.linear("ctx.proprio", D, cfg.proprio_dim);
  e.linear("ctx.goal", D, cfg.text_dim);
  if (cfg.goal_film) e.linear("ctx.film", D, cfg.text_dim);
  e.emit("ctx.pos", TensorRole::kEmbedding, 2, cfg.context_tokens(), D);

  e.set_scope(Module::kSkill);
  e.emit("skill.query", TensorRole::kEmbedding, 1, D);
  e.norm("skill.norm", D);
  attention(e, "skill.attn", D);
  e.linear("skill.ffn.fc1", cfg.skill_hidden, D);
  e.linear("skill.ffn.fc2", cfg.text_dim, cfg.skill_hidden);

  e.set_scope(Module::kCondition);
  e.linear("cond.c", D, cfg.text_dim);
  e.linear("cond.z", D, cfg.text_dim);

  e.set_scope(Module::kAction);
  e.linear("act.in", D, cfg.action_dim);
  e.emit("act.pos", TensorRole::kEmbedding, 2, cfg.horizon, D);

  e.set_scope(Module::kTime);
  e.linear("time.fc1", D, D);
  e.linear("time.fc2", D, D);

  for (int l = 0; l < cfg.n_layers; ++l) {
    e.set_scope(Module::kNorm, l);
    std::snprintf(n, sizeof(n), "layers.%d.norm1", l);
    e.norm(n, D);
    e.set_scope(Module::kAttention, l);
    std::snprintf(n, sizeof(n), "layers.%d.attn", l);
    attention(e, n, D);
    e.set_scope(Module::kNorm, l);
    std::snprintf(n, sizeof(n), "layers.%d.norm2", l);
    e.norm(n, D);
    if (cfg.has_moe()) {
      e.set_scope(Module::kRouter, l);
      std::snprintf(n, sizeof(n), "layers.%d.router.fc1", l);
      e.linear(n, cfg.router_hidden, D);
      std::snprintf(n, sizeof(n), "layers.%d.router.fc2", l);
      e.linear(n, cfg.n_experts, cfg.router_hidden);
      for (int x = 0; x < cfg.n_experts; ++x) {
        e.set_scope(Module::kExpert, l, x);
        std::snprintf(n, sizeof(n), "layers.%d.experts.%d.fc1", l, x);
        e.linear(n, cfg.expert_hidden, D);
        std::snprintf(n, sizeof(n), "layers.%d.experts.%d.fc2", l, x);
        e.linear(n, D, cfg.expert_hidden);
      }
    } else {
      e.set_scope(Module::kDenseFfn, l);
      std::snprintf(n, sizeof(n), "layers.%d.ffn.fc1", l);
      e.linear(n, cfg.dense_hidden(), D);
      std::snprintf(n, sizeof(n), "layers.%d.ffn.fc2", l);
      e.linear(n, D, cfg.dense_hidden());
    }
  }

  e.set_scope(Module::kHead);
  e.norm("head.norm", D);
  e.linear("head.out", cfg.action_dim, D);
}

std::vector<TensorSpec> tensor_list(const ModelConfig& cfg) {
  std::vector<TensorSpec> out;
  for_each_tensor(cfg, [&](const TensorSpec& s) { out.push_back(s); });
  return out;
}

int tensor_count(const ModelConfig& cfg) {
  int n = 0;
  for_each_tensor(cfg, [&](const TensorSpec&) { ++n; });
  return n;
}

int64_t parameter_count(const ModelConfig& cfg) {
  int64_t n = 0;
  for_each_tensor(cfg, [&](const TensorSpec& s) {
    if (s.role != TensorRole::kStatistic) n += s.numel();
  });
  return n;
}

std::string shape_string(const TensorSpec& s) {
  std::string out = "[";
  for (int i = 0; i < s.rank; ++i) {
    if (i) out += ", ";
    out += std::to_string(s.shape[i]);
  }
  return out + "]";
}

const char* to_string(Module m) {
  switch (m) {
    case Module::kVision:
      return "vision";
    case Module::kContext:
      return "context";
    case Module::kSkill:
      return "skill_predictor";
    case Module::kCondition:
      return "skill_conditioning";
    case Module::kAction:
      return "action_tokens";
    case Module::kTime:
      return "step_embedding";
    case Module::kAttention:
      return "attention";
    case Module::kRouter:
      return "router";
    case Module::kExpert:
      return "experts";
    case Module::kDenseFfn:
      return "dense_ffn";
    case Module::kNorm:
      return "layer_norms";
    case Module::kHead:
      return "head";
    case Module::kStats:
      return "statistics";
  }
  return "?";
}

const char* to_string(TensorRole r) {
  switch (r) {
    case TensorRole::kLinearWeight:
      return "linear_weight";
    case TensorRole::kBias:
      return "bias";
    case TensorRole::kNormWeight:
      return "norm_weight";
    case TensorRole::kNormBias:
      return "norm_bias";
    case TensorRole::kConvWeight:
      return "conv_weight";
    case TensorRole::kEmbedding:
      return "embedding";
    case TensorRole::kStatistic:
      return "statistic";
  }
  return "?";
}

}  // namespace smodp::models
