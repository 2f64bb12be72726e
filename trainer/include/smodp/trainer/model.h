// The trainable SMoDP model: loss and gradients of a minibatch for a given set of parameters
// (docs/model.md, every section). Stateless apart from scratch buffers, so an optimiser owns
// the parameters and can call this from its own loop.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "smodp/models/config.h"
#include "smodp/trainer/batch.h"

namespace smodp::trainer {

struct LossTerms {
  double total = 0, diff = 0, lb = 0, inter = 0, intra = 0;
};

// Tensors by tensor-list name (models::tensor_list), each flattened row-major.
using TensorMap = std::map<std::string, std::vector<float>>;

class TrainModel {
 public:
  explicit TrainModel(const models::ModelConfig& cfg);
  ~TrainModel();
  TrainModel(TrainModel&&) noexcept;
  TrainModel& operator=(TrainModel&&) noexcept;

  const models::ModelConfig& config() const;

  // Loss of the batch with the given parameters (every tensor of the tensor list, including
  // the norm.* statistics). If grads != nullptr it is filled with d(total)/d(param) for every
  // non-statistic tensor (same shapes). The batch is split over `threads` workers; partial
  // gradients are summed in a fixed order, so the result does not depend on `threads`.
  // Throws std::invalid_argument on a missing or mis-shaped tensor or an inconsistent batch.
  LossTerms forward_backward(const TensorMap& params, const Batch& batch, TensorMap* grads,
                             int threads = 2);

  // The denoiser output eps_hat [B][H][A] for the batch's x_t (built from x0, eps, t as in
  // training), for parity with the runtime and the PyTorch reference. Optionally z_hat [B][U]
  // and, per layer, the broadcast router logits Psi [B][T][E] (empty for routing: dense).
  std::vector<float> predict_eps(const TensorMap& params, const Batch& batch,
                                 std::vector<float>* z_hat = nullptr,
                                 std::vector<std::vector<float>>* logits = nullptr);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace smodp::trainer
