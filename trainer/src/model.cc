// TrainModel: the float32 face of ModelCore used by the training loop.
#include "smodp/trainer/model.h"

#include "smodp/trainer/ops_model.h"

namespace smodp::trainer {

struct TrainModel::Impl {
  explicit Impl(const models::ModelConfig& cfg) : core(cfg) {}
  ModelCore<float> core;
};

TrainModel::TrainModel(const models::ModelConfig& cfg) : impl_(std::make_unique<Impl>(cfg)) {}
TrainModel::~TrainModel() = default;
TrainModel::TrainModel(TrainModel&&) noexcept = default;
TrainModel& TrainModel::operator=(TrainModel&&) noexcept = default;

const models::ModelConfig& TrainModel::config() const {
  return impl_->core.config();
}

LossTerms TrainModel::forward_backward(const TensorMap& params, const Batch& batch,
                                       TensorMap* grads, int threads) {
  return impl_->core.forward_backward(params, batch, grads, threads);
}

std::vector<float> TrainModel::predict_eps(const TensorMap& params, const Batch& batch,
                                           std::vector<float>* z_hat,
                                           std::vector<std::vector<float>>* logits) {
  return impl_->core.predict(params, batch, z_hat, logits);
}

}  // namespace smodp::trainer
