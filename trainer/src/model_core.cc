// ModelCore: the minibatch driver. Forward every sample (in parallel), compute the batch-level
// losses and each sample's upstream gradients, then backward every sample into one of a fixed
// number of gradient slices and sum the slices in order, so the result is bit-identical for
// any thread count.
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <thread>

#include "model_net.h"
#include "smodp/models/diffusion.h"
#include "smodp/models/tensors.h"
#include "smodp/trainer/ops_losses.h"
#include "smodp/trainer/ops_model.h"

namespace smodp::trainer {
namespace {

// Gradient slices: fixed, independent of the thread count. Two match the target machines'
// core count while keeping gradient memory at twice the parameters.
constexpr int kSlices = 2;

// Runs fn(worker, item) for items [0, n) split into contiguous ranges over `workers` threads.
template <class Fn>
void run_parallel(int n, int workers, Fn&& fn) {
  workers = std::max(1, std::min(workers, n));
  if (workers == 1) {
    for (int i = 0; i < n; ++i) fn(0, i);
    return;
  }
  std::vector<std::thread> pool;
  std::exception_ptr err;
  auto body = [&](int w) {
    try {
      for (int i = w * n / workers; i < (w + 1) * n / workers; ++i) fn(w, i);
    } catch (...) {
      err = std::current_exception();
    }
  };
  for (int w = 1; w < workers; ++w) pool.emplace_back(body, w);
  body(0);
  for (auto& t : pool) t.join();
  if (err) std::rethrow_exception(err);
}

void check_batch(const models::ModelConfig& cfg, const Batch& b) {
  const size_t B = b.size;
  const size_t M = cfg.n_views * cfg.n_frames, S = cfg.image_size;
  const size_t HA = static_cast<size_t>(cfg.horizon) * cfg.action_dim;
  auto need = [&](size_t got, size_t want, const char* what) {
    if (got != want) {
      throw std::invalid_argument(std::string("batch.") + what + " has " + std::to_string(got) +
                                  " values, expected " + std::to_string(want));
    }
  };
  if (b.size <= 0) throw std::invalid_argument("batch.size must be positive");
  need(b.images.size(), B * M * S * S * 3, "images");
  need(b.proprio.size(), B * cfg.proprio_dim, "proprio");
  need(b.goal.size(), B * cfg.text_dim, "goal");
  need(b.x0.size(), B * HA, "x0");
  need(b.eps.size(), B * HA, "eps");
  need(b.t.size(), B, "t");
  need(b.skill.size(), B * cfg.text_dim, "skill");
  if (!b.weight.empty()) need(b.weight.size(), B, "weight");
  for (float w : b.weight) {
    if (!(w >= 0 && std::isfinite(w)))
      throw std::invalid_argument("batch.weight holds " + std::to_string(w) +
                                  "; weights must be finite and >= 0");
  }
  for (int s : b.t) {
    if (s < 0 || s >= cfg.train_steps) {
      throw std::invalid_argument("batch.t holds step " + std::to_string(s) + " outside [0, " +
                                  std::to_string(cfg.train_steps) + ")");
    }
  }
}

}  // namespace

template <class T>
struct ModelCore<T>::State {
  models::ModelConfig cfg;
  std::vector<models::TensorSpec> specs;
  std::vector<size_t> offset;  // into a flat gradient buffer; SIZE_MAX for statistics
  size_t n_grad = 0;
  std::vector<double> ab;
  std::vector<float> v_target;  // the batch's v targets when the config predicts v
  std::vector<detail::SampleTape<T>> tapes;
  std::vector<detail::SampleUpstream<T>> up;
  std::vector<detail::Scratch<T>> scratch;
  std::vector<std::vector<T>> slices;

  detail::Net<T> param_net(const Params& params) const {
    for (const auto& sp : specs) {
      auto it = params.find(sp.name);
      if (it == params.end()) throw std::invalid_argument(std::string("missing tensor ") + sp.name);
      if (static_cast<int64_t>(it->second.size()) != sp.numel()) {
        throw std::invalid_argument(std::string("tensor ") + sp.name + " has " +
                                    std::to_string(it->second.size()) + " values, expected " +
                                    std::to_string(sp.numel()));
      }
    }
    return detail::build_net<T>(cfg, [&](const char* n) { return params.at(n).data(); });
  }

  detail::Net<T> grad_net(std::vector<T>& flat) const {
    std::map<std::string, size_t> at;
    for (size_t i = 0; i < specs.size(); ++i) at[specs[i].name] = offset[i];
    return detail::build_net<T>(cfg, [&](const char* n) -> const T* {
      const size_t o = at.at(n);
      return o == SIZE_MAX ? nullptr : flat.data() + o;
    });
  }

  void forward_all(const detail::Net<T>& net, const Batch& batch, int threads) {
    tapes.resize(batch.size);
    scratch.resize(std::max(threads, kSlices));
    run_parallel(batch.size, threads, [&](int w, int i) {
      detail::forward_sample(cfg, net, batch, i, ab.data(), tapes[i], scratch[w]);
    });
  }

  LossTerms losses(const Batch& batch, bool want_grads);
};

template <class T>
LossTerms ModelCore<T>::State::losses(const Batch& batch, bool want_grads) {
  const int B = batch.size, U = cfg.text_dim, L = cfg.n_layers, E = cfg.n_experts;
  LossTerms out;
  up.resize(B);
  for (int i = 0; i < B; ++i) {
    up[i].dz.setZero(1, U);
    up[i].dpsi.assign(L, Mat<T>());
    up[i].dp_lb.assign(L, Mat<T>());
  }

  std::vector<const Mat<T>*> eps_hat(B);
  for (int i = 0; i < B; ++i) eps_hat[i] = &tapes[i].eps_hat;
  std::vector<Mat<T>> deps_hat;
  // §10: the head's target is eps, or v for a v-predicting config.
  const std::vector<float>* target = &batch.eps;
  if (cfg.prediction != models::Prediction::kEpsilon) {
    const int HA = cfg.horizon * cfg.action_dim;
    v_target.resize(batch.eps.size());
    for (int i = 0; i < B; ++i) {
      const size_t off = static_cast<size_t>(i) * HA;
      models::prediction_target(cfg.prediction, ab[batch.t[i]], batch.x0.data() + off,
                                batch.eps.data() + off, v_target.data() + off, HA);
    }
    target = &v_target;
  }
  out.diff = diffusion<T>(eps_hat, *target, &deps_hat, &batch.weight);
  for (int i = 0; i < B; ++i) up[i].deps_hat = std::move(deps_hat[i]);

  if (cfg.has_moe()) {
    std::vector<std::vector<const Mat<T>*>> probs(L, std::vector<const Mat<T>*>(B));
    std::vector<std::vector<const uint8_t*>> kept(L, std::vector<const uint8_t*>(B));
    for (int l = 0; l < L; ++l) {
      for (int i = 0; i < B; ++i) {
        probs[l][i] = &tapes[i].layers[l].gate.p;
        kept[l][i] = tapes[i].layers[l].gate.kept.data();
      }
    }
    std::vector<Mat<T>> dprobs;
    out.lb = load_balance<T>(cfg, probs, kept, &dprobs);
    for (int l = 0; l < L; ++l) {
      for (int i = 0; i < B; ++i) up[i].dp_lb[l] = dprobs[l];
    }
  }

  // The skill labels' unit embeddings, used as given.
  const Mat<T> u = CMatMap<float>(batch.skill.data(), B, U).template cast<T>();
  const Mat<T> w = contrast_weights<T>(u, cfg.keep_ratio);

  {
    Mat<T> z_hat(B, U), dz_hat;
    for (int i = 0; i < B; ++i) z_hat.row(i) = tapes[i].z.row(0);
    out.inter =
        static_cast<double>(inter_cl<T>(z_hat, u, w, T(cfg.contrastive_temperature),
                                        want_grads ? &dz_hat : nullptr, T(cfg.lambda_inter)));
    if (want_grads) {
      for (int i = 0; i < B; ++i) up[i].dz = dz_hat.row(i);
    }
  }

  if (cfg.has_moe()) {
    const int n = cfg.total_tokens() * E;
    std::vector<Mat<T>> logits(L);
    for (int l = 0; l < L; ++l) {
      if (!cfg.intra_layer(l)) continue;
      logits[l].resize(B, n);
      for (int i = 0; i < B; ++i) {
        logits[l].row(i) = Eigen::Map<const RowVec<T>>(tapes[i].layers[l].psi_full.data(), n);
      }
    }
    std::vector<Mat<T>> dlogits;
    out.intra = intra_cl<T>(cfg, logits, w, want_grads ? &dlogits : nullptr);
    if (want_grads) {
      for (int l = 0; l < L; ++l) {
        if (dlogits[l].size() == 0) continue;
        for (int i = 0; i < B; ++i) {
          up[i].dpsi[l] = Eigen::Map<const Mat<T>>(dlogits[l].row(i).data(), cfg.total_tokens(), E);
        }
      }
    }
  }

  out.total = out.diff + static_cast<double>(cfg.lambda_lb) * out.lb +
              static_cast<double>(cfg.lambda_inter) * out.inter +
              static_cast<double>(cfg.lambda_intra) * out.intra;
  return out;
}

template <class T>
ModelCore<T>::ModelCore(const models::ModelConfig& cfg) : s_(std::make_unique<State>()) {
  char err[256];
  if (!models::validate(cfg, err, sizeof(err))) throw std::invalid_argument(err);
  s_->cfg = cfg;
  s_->specs = models::tensor_list(cfg);
  for (const auto& sp : s_->specs) {
    if (sp.role == models::TensorRole::kStatistic) {
      s_->offset.push_back(SIZE_MAX);
    } else {
      s_->offset.push_back(s_->n_grad);
      s_->n_grad += static_cast<size_t>(sp.numel());
    }
  }
  s_->ab.resize(cfg.train_steps);
  models::alphas_cumprod(cfg, s_->ab.data());
}

template <class T>
ModelCore<T>::~ModelCore() = default;
template <class T>
ModelCore<T>::ModelCore(ModelCore&&) noexcept = default;
template <class T>
ModelCore<T>& ModelCore<T>::operator=(ModelCore&&) noexcept = default;

template <class T>
const models::ModelConfig& ModelCore<T>::config() const {
  return s_->cfg;
}

template <class T>
LossTerms ModelCore<T>::forward_backward(const Params& params, const Batch& batch, Params* grads,
                                         int threads) {
  State& st = *s_;
  check_batch(st.cfg, batch);
  threads = std::max(1, threads);
  const detail::Net<T> net = st.param_net(params);
  st.forward_all(net, batch, threads);
  const LossTerms loss = st.losses(batch, grads != nullptr);
  if (!grads) return loss;

  st.slices.resize(kSlices);
  std::vector<detail::Net<T>> gnets;
  for (auto& sl : st.slices) {
    sl.assign(st.n_grad, T(0));
    gnets.push_back(st.grad_net(sl));
  }
  const int B = batch.size;
  run_parallel(kSlices, threads, [&](int w, int s) {
    for (int i = s * B / kSlices; i < (s + 1) * B / kSlices; ++i) {
      detail::backward_sample(st.cfg, net, gnets[s], st.tapes[i], st.up[i], st.scratch[w]);
    }
  });
  for (size_t k = 0; k < st.specs.size(); ++k) {
    if (st.offset[k] == SIZE_MAX) continue;
    const size_t n = static_cast<size_t>(st.specs[k].numel()), o = st.offset[k];
    std::vector<T>& dst = (*grads)[st.specs[k].name];
    dst.resize(n);
    for (size_t j = 0; j < n; ++j) {
      T acc = st.slices[0][o + j];
      for (int s = 1; s < kSlices; ++s) acc += st.slices[s][o + j];
      dst[j] = acc;
    }
  }
  return loss;
}

template <class T>
std::vector<T> ModelCore<T>::predict(const Params& params, const Batch& batch,
                                     std::vector<T>* z_hat, std::vector<std::vector<T>>* logits,
                                     int threads) {
  State& st = *s_;
  check_batch(st.cfg, batch);
  const detail::Net<T> net = st.param_net(params);
  st.forward_all(net, batch, std::max(1, threads));
  const models::ModelConfig& cfg = st.cfg;
  const int B = batch.size, HA = cfg.horizon * cfg.action_dim;
  std::vector<T> eps(static_cast<size_t>(B) * HA);
  for (int i = 0; i < B; ++i) {
    std::copy(st.tapes[i].eps_hat.data(), st.tapes[i].eps_hat.data() + HA, eps.begin() + i * HA);
  }
  if (z_hat) {
    z_hat->resize(static_cast<size_t>(B) * cfg.text_dim);
    for (int i = 0; i < B; ++i) {
      std::copy(st.tapes[i].z.data(), st.tapes[i].z.data() + cfg.text_dim,
                z_hat->begin() + static_cast<size_t>(i) * cfg.text_dim);
    }
  }
  if (logits) {
    logits->assign(cfg.has_moe() ? cfg.n_layers : 0, {});
    const size_t n = static_cast<size_t>(cfg.total_tokens()) * cfg.n_experts;
    for (size_t l = 0; l < logits->size(); ++l) {
      auto& dst = (*logits)[l];
      dst.resize(B * n);
      for (int i = 0; i < B; ++i) {
        const T* src = st.tapes[i].layers[l].psi_full.data();
        std::copy(src, src + n, dst.begin() + i * n);
      }
    }
  }
  return eps;
}

template class ModelCore<float>;
template class ModelCore<double>;

}  // namespace smodp::trainer
