// Multi-head attention (docs/model.md §4, §7).
#include <cmath>
#include <limits>

#include "gemm.h"
#include "smodp/trainer/ops_attention.h"

namespace smodp::trainer {

template <class T>
void Attention<T>::forward(const Mat<T>& q, const Mat<T>& k, const Mat<T>& v, int heads,
                           const AttnMask& mask, Mat<T>& o, Cache& c) {
  const int tq = static_cast<int>(q.rows()), tk = static_cast<int>(k.rows());
  const int D = static_cast<int>(q.cols()), dh = D / heads;
  const T scale = T(1) / std::sqrt(T(dh));
  c.probs.resize(heads);
  o.resize(tq, D);
  for (int h = 0; h < heads; ++h) {
    Mat<T>& p = c.probs[h];
    p.resize(tq, tk);
    gemm(tq, tk, dh, q.data() + h * dh, D, false, k.data() + h * dh, D, true, p.data(), tk, false);
    for (int i = 0; i < tq; ++i) {
      T mx = -std::numeric_limits<T>::infinity();
      for (int j = 0; j < tk; ++j) {
        if (mask.allowed(i, j)) mx = std::max(mx, p(i, j));
      }
      T sum = 0;
      for (int j = 0; j < tk; ++j) {
        const T e = mask.allowed(i, j) ? std::exp((p(i, j) - mx) * scale) : T(0);
        p(i, j) = e;
        sum += e;
      }
      p.row(i) /= sum;
    }
    gemm(tq, dh, tk, p.data(), tk, false, v.data() + h * dh, D, false, o.data() + h * dh, D, false);
  }
}

template <class T>
void Attention<T>::backward(const Mat<T>& q, const Mat<T>& k, const Mat<T>& v, int heads,
                            const Cache& c, const Mat<T>& dout, Mat<T>& dq, Mat<T>& dk, Mat<T>& dv,
                            Mat<T>& scratch) {
  const int D = static_cast<int>(q.cols()), dh = D / heads;
  const T scale = T(1) / std::sqrt(T(dh));
  dq.resize(q.rows(), D);
  dk.resize(k.rows(), D);
  dv.resize(v.rows(), D);
  for (int h = 0; h < heads; ++h) {
    const Mat<T>& p = c.probs[h];
    const int tq = static_cast<int>(p.rows()), tk = static_cast<int>(p.cols());
    const T* dO = dout.data() + h * dh;
    gemm(tk, dh, tq, p.data(), tk, true, dO, D, false, dv.data() + h * dh, D, false);
    scratch.resize(tq, tk);
    gemm(tq, tk, dh, dO, D, false, v.data() + h * dh, D, true, scratch.data(), tk, false);  // dP
    for (int i = 0; i < p.rows(); ++i) {
      const T s = p.row(i).dot(scratch.row(i));
      scratch.row(i) = (p.row(i).array() * (scratch.row(i).array() - s) * scale).matrix();
    }
    gemm(tq, dh, tk, scratch.data(), tk, false, k.data() + h * dh, D, false, dq.data() + h * dh, D,
         false);
    gemm(tk, dh, tq, scratch.data(), tk, true, q.data() + h * dh, D, false, dk.data() + h * dh, D,
         false);
  }
}

#define SMODP_INSTANTIATE(T) template struct Attention<T>;
SMODP_INSTANTIATE(float)
SMODP_INSTANTIATE(double)
#undef SMODP_INSTANTIATE

}  // namespace smodp::trainer
