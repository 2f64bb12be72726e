#include "smodp/trainer/optim.h"

#include <cmath>
#include <stdexcept>

namespace smodp::trainer {

bool parse_freeze(const std::string& s, FreezeMode* out) {
  if (s == "none")
    *out = FreezeMode::kNone;
  else if (s == "experts")
    *out = FreezeMode::kExperts;
  else if (s == "vision")
    *out = FreezeMode::kVision;
  else
    return false;
  return true;
}

const char* to_string(FreezeMode m) {
  switch (m) {
    case FreezeMode::kExperts:
      return "experts";
    case FreezeMode::kVision:
      return "vision";
    default:
      return "none";
  }
}

bool is_trainable(const models::TensorSpec& spec, FreezeMode mode) {
  if (spec.role == models::TensorRole::kStatistic) return false;
  if (mode == FreezeMode::kNone) return true;
  if (mode == FreezeMode::kVision) return spec.module != models::Module::kVision;
  return spec.module == models::Module::kSkill || spec.module == models::Module::kRouter;
}

bool decays(const models::TensorSpec& spec) {
  return spec.role == models::TensorRole::kLinearWeight ||
         spec.role == models::TensorRole::kConvWeight;
}

double LrSchedule::at(int64_t step) const {
  if (step < warmup) return peak * static_cast<double>(step + 1) / static_cast<double>(warmup);
  const int64_t span = total - warmup;
  if (span <= 0) return peak;
  const double p = std::min(1.0, static_cast<double>(step - warmup) / static_cast<double>(span));
  return min_lr + 0.5 * (peak - min_lr) * (1.0 + std::cos(M_PI * p));
}

double grad_norm(const TensorMap& grads, const std::vector<std::string>& names) {
  double s = 0;
  for (const auto& n : names) {
    auto it = grads.find(n);
    if (it == grads.end()) continue;
    for (float g : it->second) s += static_cast<double>(g) * g;
  }
  return std::sqrt(s);
}

double clip_grad_norm(TensorMap* grads, const std::vector<std::string>& names, double max_norm) {
  const double norm = grad_norm(*grads, names);
  if (max_norm > 0 && norm > max_norm) {
    const float scale = static_cast<float>(max_norm / (norm + 1e-6));
    for (const auto& n : names) {
      auto it = grads->find(n);
      if (it == grads->end()) continue;
      for (float& g : it->second) g *= scale;
    }
  }
  return norm;
}

AdamW::AdamW(const models::ModelConfig& cfg, FreezeMode mode, const AdamWOptions& opts)
    : opts_(opts) {
  for (const auto& s : models::tensor_list(cfg)) {
    if (s.role == models::TensorRole::kStatistic) continue;
    total_count_ += s.numel();
    if (!is_trainable(s, mode)) continue;
    trainable_.push_back(s.name);
    decay_.push_back(decays(s));
    trainable_count_ += s.numel();
    m_[s.name].assign(s.numel(), 0.0f);
    v_[s.name].assign(s.numel(), 0.0f);
  }
}

void AdamW::step(TensorMap* params, const TensorMap& grads, double lr) {
  ++steps_;
  const double bc1 = 1.0 - std::pow(opts_.beta1, static_cast<double>(steps_));
  const double bc2 = 1.0 - std::pow(opts_.beta2, static_cast<double>(steps_));
  const float b1 = static_cast<float>(opts_.beta1), b2 = static_cast<float>(opts_.beta2);
  const float step_size = static_cast<float>(lr / bc1);
  const float inv_sqrt_bc2 = static_cast<float>(1.0 / std::sqrt(bc2));
  const float eps = static_cast<float>(opts_.eps);
  for (size_t i = 0; i < trainable_.size(); ++i) {
    const std::string& name = trainable_[i];
    auto pit = params->find(name);
    auto git = grads.find(name);
    if (pit == params->end() || git == grads.end())
      throw std::invalid_argument("AdamW: no parameter or gradient for " + name);
    std::vector<float>& p = pit->second;
    const std::vector<float>& g = git->second;
    std::vector<float>& m = m_[name];
    std::vector<float>& v = v_[name];
    if (g.size() != p.size() || m.size() != p.size())
      throw std::invalid_argument("AdamW: size mismatch for " + name);
    const float keep = decay_[i] ? static_cast<float>(1.0 - lr * opts_.weight_decay) : 1.0f;
    for (size_t j = 0; j < p.size(); ++j) {
      m[j] = b1 * m[j] + (1.0f - b1) * g[j];
      v[j] = b2 * v[j] + (1.0f - b2) * g[j] * g[j];
      p[j] = p[j] * keep - step_size * m[j] / (std::sqrt(v[j]) * inv_sqrt_bc2 + eps);
    }
  }
}

Ema::Ema(const TensorMap& params, double decay, const std::vector<std::string>& averaged)
    : decay_(decay), w_(params), averaged_(averaged.begin(), averaged.end()) {}

double Ema::decay_at(int64_t k) const {
  return std::min(decay_, (1.0 + static_cast<double>(k)) / (10.0 + static_cast<double>(k)));
}

void Ema::update(const TensorMap& params, int64_t k) {
  const float d = static_cast<float>(decay_at(k));
  for (auto& [name, w] : w_) {
    const std::vector<float>& p = params.at(name);
    const bool frozen = !averaged_.empty() && averaged_.count(name) == 0;
    if (frozen || name.rfind("norm.", 0) == 0) {
      w = p;
      continue;
    }
    for (size_t j = 0; j < w.size(); ++j) w[j] = d * w[j] + (1.0f - d) * p[j];
  }
}

}  // namespace smodp::trainer
