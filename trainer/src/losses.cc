// Batch-level loss terms: MSE, contrastive weights and the weighted contrastive loss.
#include <algorithm>
#include <cmath>
#include <numeric>

#include "ops/gemm.h"
#include "smodp/trainer/ops_losses.h"

namespace smodp::trainer {

int contrastive_keep_count(int batch, double keep_ratio) {
  if (batch < 2) return 0;
  const int m = static_cast<int>(std::ceil(keep_ratio * (batch - 1) - 1e-4));
  return std::clamp(m, 0, batch - 1);
}

template <class T>
Mat<T> contrastive_weights(const Mat<T>& u, double keep_ratio) {
  const int B = static_cast<int>(u.rows());
  const int m = contrastive_keep_count(B, keep_ratio);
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
T weighted_contrastive(const Mat<T>& a, const Mat<T>& b, const Mat<T>& w, T tau, Mat<T>* da,
                       Mat<T>* db) {
  const int B = static_cast<int>(a.rows());
  const int U = static_cast<int>(a.cols());
  Mat<T> logits(B, B);
  gemm(B, B, U, a.data(), U, false, b.data(), U, true, logits.data(), B, false);
  logits /= tau;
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
  dlog /= tau;
  if (da) gemm(B, U, B, dlog.data(), B, false, b.data(), U, false, da->data(), U, true);
  if (db) gemm(B, U, B, dlog.data(), B, true, a.data(), U, false, db->data(), U, true);
  return loss / T(valid);
}

template <class T>
T mse(const Mat<T>& pred, const Mat<T>& target, Mat<T>* dpred) {
  const T n = T(pred.size());
  if (dpred) *dpred = (pred - target) * (T(2) / n);
  return (pred - target).squaredNorm() / n;
}

template Mat<float> contrastive_weights<float>(const Mat<float>&, double);
template Mat<double> contrastive_weights<double>(const Mat<double>&, double);
template float weighted_contrastive<float>(const Mat<float>&, const Mat<float>&, const Mat<float>&,
                                           float, Mat<float>*, Mat<float>*);
template double weighted_contrastive<double>(const Mat<double>&, const Mat<double>&,
                                             const Mat<double>&, double, Mat<double>*,
                                             Mat<double>*);
template float mse<float>(const Mat<float>&, const Mat<float>&, Mat<float>*);
template double mse<double>(const Mat<double>&, const Mat<double>&, Mat<double>*);

}  // namespace smodp::trainer
