// The loss terms of docs/model.md §10, one function per term, in the order of
// trainer/torch/smodp_torch/losses.py.
#include <algorithm>
#include <cmath>
#include <numeric>

#include "ops/gemm.h"
#include "smodp/trainer/ops_losses.h"

namespace smodp::trainer {

int keep_count(double keep_ratio, int batch) {
  if (batch < 2) return 0;
  const int m = static_cast<int>(std::ceil(keep_ratio * (batch - 1) - 1e-4));
  return std::clamp(m, 0, batch - 1);
}

template <class T>
Mat<T> contrast_weights(const Mat<T>& u, double keep_ratio) {
  const int B = static_cast<int>(u.rows());
  const int m = keep_count(keep_ratio, B);
  const int U = static_cast<int>(u.cols());
  Mat<T> d(B, B);
  gemm(B, B, U, u.data(), U, false, u.data(), U, true, d.data(), B, false);
  d = d.cwiseMax(T(0));
  d.diagonal().setZero();
  Mat<T> w = Mat<T>::Zero(B, B);
  std::vector<int> order(B);
  for (int i = 0; i < B; ++i) {
    std::iota(order.begin(), order.end(), 0);
    // Stable: equal weights keep the lower j first. The diagonal (0) competes like any zero.
    std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return d(i, x) > d(i, y); });
    for (int r = 0; r < m; ++r) w(i, order[r]) = d(i, order[r]);
  }
  return w;
}

template <class T>
T weighted_ce(const Mat<T>& logits, const Mat<T>& w, Mat<T>* dlogits) {
  const int B = static_cast<int>(logits.rows());
  if (dlogits) dlogits->resize(0, 0);
  int valid = 0;
  for (int i = 0; i < B; ++i) valid += w.row(i).sum() > T(0);
  if (valid == 0) return T(0);
  T loss = 0;
  Mat<T> dlog = Mat<T>::Zero(B, B);
  for (int i = 0; i < B; ++i) {
    const T ws = w.row(i).sum();
    if (!(ws > T(0))) continue;
    const T mx = logits.row(i).maxCoeff();
    RowVec<T> e = (logits.row(i).array() - mx).exp();
    const T se = e.sum();
    const T lse = mx + std::log(se);
    T row = 0;
    for (int j = 0; j < B; ++j) row += w(i, j) * (logits(i, j) - lse);
    loss -= row / ws;
    dlog.row(i) = (e / se - w.row(i) / ws) / T(valid);
  }
  if (dlogits) *dlogits = std::move(dlog);
  return loss / T(valid);
}

namespace {

// logits = a b^T / tau, the similarity both contrastive terms feed to weighted_ce.
template <class T>
Mat<T> scaled_similarity(const Mat<T>& a, const Mat<T>& b, T tau) {
  const int B = static_cast<int>(a.rows()), n = static_cast<int>(a.cols());
  Mat<T> logits(B, B);
  gemm(B, B, n, a.data(), n, false, b.data(), n, true, logits.data(), B, false);
  logits /= tau;
  return logits;
}

}  // namespace

template <class T>
double diffusion(const std::vector<const Mat<T>*>& eps_hat, const std::vector<float>& eps,
                 std::vector<Mat<T>>* deps_hat, const std::vector<float>* weight) {
  const int B = static_cast<int>(eps_hat.size());
  if (B == 0) return 0.0;
  const int H = static_cast<int>(eps_hat[0]->rows()), A = static_cast<int>(eps_hat[0]->cols());
  double sq = 0;
  const T scale = T(2) / T(static_cast<double>(B) * H * A);
  if (deps_hat) deps_hat->resize(B);
  for (int i = 0; i < B; ++i) {
    CMatMap<float> target(eps.data() + static_cast<size_t>(i) * H * A, H, A);
    const Mat<T> diff = *eps_hat[i] - target.template cast<T>();
    const T w = weight && !weight->empty() ? T((*weight)[i]) : T(1);
    sq += static_cast<double>(w * diff.squaredNorm());
    if (deps_hat) (*deps_hat)[i] = diff * (w * scale);
  }
  return sq / (static_cast<double>(B) * H * A);
}

// weight * E sum_e f_e P_e of one layer over tokens [begin, end) of every sample; coef[e] is
// its gradient on each of those tokens' p_e, times lambda_lb / L. Broadcast action tokens are
// identical rows, so over them f_e and P_e equal those of one row per chunk.
template <class T>
double balance_group(const models::ModelConfig& cfg, const std::vector<const Mat<T>*>& probs,
                     const std::vector<const uint8_t*>& kept, int begin, int end, double weight,
                     int L, RowVec<T>* coef) {
  const int B = static_cast<int>(probs.size()), E = cfg.n_experts, n = end - begin;
  std::vector<double> count(E, 0.0), psum(E, 0.0);
  for (int i = 0; i < B; ++i) {
    for (int t = begin; t < end; ++t) {
      for (int e = 0; e < E; ++e) {
        count[e] += kept[i][static_cast<size_t>(t) * E + e];
        psum[e] += static_cast<double>((*probs[i])(t, e));
      }
    }
  }
  double lb = 0;
  coef->resize(E);
  for (int e = 0; e < E; ++e) {
    const double f = count[e] / (static_cast<double>(B) * n * cfg.top_k);
    lb += E * f * psum[e] / (static_cast<double>(B) * n);
    (*coef)[e] = T(weight * cfg.lambda_lb * E * f / (static_cast<double>(L) * B * n));
  }
  return weight * lb;
}

template <class T>
double load_balance(const models::ModelConfig& cfg,
                    const std::vector<std::vector<const Mat<T>*>>& probs,
                    const std::vector<std::vector<const uint8_t*>>& kept,
                    std::vector<Mat<T>>* dprobs) {
  const int L = static_cast<int>(probs.size()), E = cfg.n_experts, Tt = cfg.total_tokens();
  const int Tc = cfg.context_tokens();
  const bool split = cfg.load_balance == models::LoadBalance::kContextAndChunks;
  if (dprobs) dprobs->assign(L, Mat<T>::Zero(Tt, E));
  double total = 0;
  for (int l = 0; l < L; ++l) {
    RowVec<T> coef_ctx, coef_act;
    if (split) {
      total += balance_group<T>(cfg, probs[l], kept[l], 0, Tc, 0.5, L, &coef_ctx) / L;
      total += balance_group<T>(cfg, probs[l], kept[l], Tc, Tt, 0.5, L, &coef_act) / L;
    } else {
      total += balance_group<T>(cfg, probs[l], kept[l], 0, Tt, 1.0, L, &coef_ctx) / L;
      coef_act = coef_ctx;
    }
    if (dprobs) {
      (*dprobs)[l].topRows(Tc).rowwise() = coef_ctx;
      (*dprobs)[l].bottomRows(Tt - Tc).rowwise() = coef_act;
    }
  }
  return total;
}

template <class T>
T inter_cl(const Mat<T>& z_hat, const Mat<T>& u, const Mat<T>& w, T tau_c, Mat<T>* dz_hat,
           T grad_scale) {
  const int B = static_cast<int>(z_hat.rows()), U = static_cast<int>(z_hat.cols());
  Mat<T> zn;
  std::vector<T> norms;
  RowNormalize<T>::forward(z_hat, zn, norms);
  Mat<T> dlog;
  const T loss = weighted_ce(scaled_similarity(zn, u, tau_c), w, dz_hat ? &dlog : nullptr);
  if (dz_hat) {
    Mat<T> dzn = Mat<T>::Zero(B, U);
    if (dlog.size() > 0) {
      dlog /= tau_c;
      gemm(B, U, B, dlog.data(), B, false, u.data(), U, false, dzn.data(), U, true);
    }
    RowNormalize<T>::backward(zn, norms, dzn * grad_scale, *dz_hat);
  }
  return loss;
}

template <class T>
double intra_cl(const models::ModelConfig& cfg, const std::vector<Mat<T>>& logits, const Mat<T>& w,
                std::vector<Mat<T>>* dlogits) {
  const int L = static_cast<int>(logits.size());
  const T tau = T(cfg.contrastive_temperature);
  int chosen = 0;
  for (int l = 0; l < L; ++l) chosen += cfg.intra_layer(l);
  if (dlogits) dlogits->assign(L, Mat<T>());
  double total = 0;
  for (int l = 0; l < L && chosen > 0; ++l) {
    if (!cfg.intra_layer(l)) continue;
    const Mat<T>& r = logits[l];
    const int B = static_cast<int>(r.rows()), n = static_cast<int>(r.cols());
    Mat<T> rn;
    std::vector<T> norms;
    RowNormalize<T>::forward(r, rn, norms);
    Mat<T> dlog;
    total += static_cast<double>(
                 weighted_ce(scaled_similarity(rn, rn, tau), w, dlogits ? &dlog : nullptr)) /
             chosen;
    if (!dlogits) continue;
    Mat<T> drn = Mat<T>::Zero(B, n);
    if (dlog.size() > 0) {
      // Both sides of <r_i, r_j> carry gradient (no stop-gradient, docs/model.md §10).
      dlog /= tau;
      gemm(B, n, B, dlog.data(), B, false, rn.data(), n, false, drn.data(), n, true);
      gemm(B, n, B, dlog.data(), B, true, rn.data(), n, false, drn.data(), n, true);
    }
    RowNormalize<T>::backward(rn, norms, drn * T(cfg.lambda_intra / chosen), (*dlogits)[l]);
  }
  return total;
}

#define SMODP_INSTANTIATE(T)                                                                 \
  template Mat<T> contrast_weights<T>(const Mat<T>&, double);                                \
  template T weighted_ce<T>(const Mat<T>&, const Mat<T>&, Mat<T>*);                          \
  template double diffusion<T>(const std::vector<const Mat<T>*>&, const std::vector<float>&, \
                               std::vector<Mat<T>>*, const std::vector<float>*);             \
  template double load_balance<T>(                                                           \
      const models::ModelConfig&, const std::vector<std::vector<const Mat<T>*>>&,            \
      const std::vector<std::vector<const uint8_t*>>&, std::vector<Mat<T>>*);                \
  template T inter_cl<T>(const Mat<T>&, const Mat<T>&, const Mat<T>&, T, Mat<T>*, T);        \
  template double intra_cl<T>(const models::ModelConfig&, const std::vector<Mat<T>>&,        \
                              const Mat<T>&, std::vector<Mat<T>>*);
SMODP_INSTANTIATE(float)
SMODP_INSTANTIATE(double)
#undef SMODP_INSTANTIATE

}  // namespace smodp::trainer
