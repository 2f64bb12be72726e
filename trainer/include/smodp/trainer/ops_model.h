// The whole SMoDP model as a differentiable function of its parameters, templated on the
// scalar type: TrainModel (model.h) runs it in float; the finite-difference checks and the
// parity tools can run it in double.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "smodp/models/config.h"
#include "smodp/trainer/batch.h"
#include "smodp/trainer/model.h"

namespace smodp::trainer {

template <class T>
class ModelCore {
 public:
  using Params = std::map<std::string, std::vector<T>>;

  explicit ModelCore(const models::ModelConfig& cfg);
  ~ModelCore();
  ModelCore(ModelCore&&) noexcept;
  ModelCore& operator=(ModelCore&&) noexcept;

  const models::ModelConfig& config() const;

  // See TrainModel::forward_backward. `grads` (if not null) receives every non-statistic
  // tensor; its entries are resized and overwritten.
  LossTerms forward_backward(const Params& params, const Batch& batch, Params* grads,
                             int threads = 2);

  // eps_hat [B][H][A]; optionally z_hat [B][U] and per layer Psi [B][T][E].
  std::vector<T> predict(const Params& params, const Batch& batch, std::vector<T>* z_hat,
                         std::vector<std::vector<T>>* logits, int threads = 2);

  struct State;

 private:
  std::unique_ptr<State> s_;
};

extern template class ModelCore<float>;
extern template class ModelCore<double>;

}  // namespace smodp::trainer
