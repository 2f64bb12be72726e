// Optimisation: AdamW with decoupled weight decay, warmup + cosine learning rate, global-norm
// gradient clipping, EMA weights, and which tensors train (docs/data.md, "Training").
#pragma once

#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include "smodp/models/config.h"
#include "smodp/models/tensors.h"
#include "smodp/trainer/model.h"

namespace smodp::trainer {

// kNone: every parameter trains. kExperts (transfer fine-tuning): only the skill predictor
// (Module::kSkill) and the routers (Module::kRouter) train; experts and everything else keep
// their values. Statistics (norm.*) never train.
enum class FreezeMode { kNone, kExperts, kVision };
bool parse_freeze(const std::string& s, FreezeMode* out);
const char* to_string(FreezeMode m);
bool is_trainable(const models::TensorSpec& spec, FreezeMode mode);
// Weight decay applies to linear and convolution weights only: not to biases, norms,
// embeddings (positions, view embeddings, the skill query) or statistics.
bool decays(const models::TensorSpec& spec);

struct AdamWOptions {
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
  double weight_decay = 0.01;
};

// lr(step) for 0-based steps: linear warmup (step + 1) / warmup * peak over the first
// `warmup` steps, then cosine from peak down to min_lr at step `total`.
struct LrSchedule {
  double peak = 1e-4, min_lr = 0.0;
  int64_t warmup = 0, total = 1;
  double at(int64_t step) const;
};

// Global L2 norm of the named gradients (double accumulation in the given order).
double grad_norm(const TensorMap& grads, const std::vector<std::string>& names);
// Scales the named gradients by max_norm / (norm + 1e-6) when norm > max_norm (as PyTorch's
// clip_grad_norm_); returns the norm before clipping. max_norm <= 0 disables clipping.
double clip_grad_norm(TensorMap* grads, const std::vector<std::string>& names, double max_norm);

class AdamW {
 public:
  AdamW(const models::ModelConfig& cfg, FreezeMode mode, const AdamWOptions& opts);

  // One update of every trainable tensor at learning rate lr (PyTorch's AdamW):
  //   p -= lr * wd * p (decaying tensors only); m = b1 m + (1-b1) g; v = b2 v + (1-b2) g^2;
  //   p -= lr * (m / (1 - b1^k)) / (sqrt(v / (1 - b2^k)) + eps), k = updates so far.
  void step(TensorMap* params, const TensorMap& grads, double lr);

  const std::vector<std::string>& trainable() const { return trainable_; }
  int64_t trainable_parameters() const { return trainable_count_; }
  int64_t total_parameters() const { return total_count_; }
  int64_t steps() const { return steps_; }

  // State for checkpoints.
  TensorMap& m() { return m_; }
  TensorMap& v() { return v_; }
  const TensorMap& m() const { return m_; }
  const TensorMap& v() const { return v_; }
  void set_steps(int64_t k) { steps_ = k; }

 private:
  AdamWOptions opts_;
  std::vector<std::string> trainable_;
  std::vector<bool> decay_;
  TensorMap m_, v_;
  int64_t steps_ = 0, trainable_count_ = 0, total_count_ = 0;
};

// Exponential moving average of the weights, exported as the final model. The decay warms up
// as min(decay, (1 + k) / (10 + k)) after k updates so early weights do not dominate a short
// run. Statistics are copied, not averaged, and so are frozen tensors (those not in
// `averaged`, when it is given): d * w + (1 - d) * w is not w in float arithmetic, and a frozen
// tensor must come out of training bit for bit as it went in.
class Ema {
 public:
  Ema(const TensorMap& params, double decay, const std::vector<std::string>& averaged = {});
  void update(const TensorMap& params, int64_t k);
  double decay_at(int64_t k) const;
  TensorMap& weights() { return w_; }
  const TensorMap& weights() const { return w_; }

 private:
  double decay_;
  TensorMap w_;
  std::set<std::string> averaged_;  // empty: every tensor but the statistics
};

}  // namespace smodp::trainer
