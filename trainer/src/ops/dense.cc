// Dense ops: Linear, LayerNorm, GELU, ReLU, softmax, MLP, row normalisation.
#include <algorithm>
#include <cmath>

#include "gemm.h"
#include "smodp/trainer/ops.h"

namespace smodp::trainer {

template <class T>
void Linear<T>::forward(const LinearParams<T>& p, const Mat<T>& x, Mat<T>& y) {
  y.resize(x.rows(), p.out);
  gemm(static_cast<int>(x.rows()), p.out, p.in, x.data(), p.in, false, p.w, p.in, true, y.data(),
       p.out, false);
  if (p.b) y.rowwise() += Eigen::Map<const RowVec<T>>(p.b, p.out);
}

template <class T>
void Linear<T>::backward(const LinearParams<T>& p, const Mat<T>& x, const Mat<T>& dy,
                         const ParamGrads<T>& g, Mat<T>* dx, bool accumulate) {
  const int rows = static_cast<int>(dy.rows());
  if (g.w) gemm(p.out, p.in, rows, dy.data(), p.out, true, x.data(), p.in, false, g.w, p.in, true);
  if (g.b) Eigen::Map<RowVec<T>>(g.b, p.out) += dy.colwise().sum();
  if (dx) {
    if (!accumulate) dx->resize(rows, p.in);
    gemm(rows, p.in, p.out, dy.data(), p.out, false, p.w, p.in, false, dx->data(), p.in,
         accumulate);
  }
}

template <class T>
void LayerNorm<T>::forward(const AffineParams<T>& p, const Mat<T>& x, Mat<T>& y, Cache& c) {
  const int n = static_cast<int>(x.rows()), d = static_cast<int>(x.cols());
  c.xhat.resize(n, d);
  c.rstd.resize(n);
  y.resize(n, d);
  Eigen::Map<const RowVec<T>> w(p.w, d), b(p.b, d);
  for (int i = 0; i < n; ++i) {
    const T mean = x.row(i).mean();
    const T var = (x.row(i).array() - mean).square().mean();
    const T rstd = T(1) / std::sqrt(var + T(1e-5));
    c.rstd[i] = rstd;
    c.xhat.row(i) = (x.row(i).array() - mean) * rstd;
    y.row(i) = c.xhat.row(i).cwiseProduct(w) + b;
  }
}

template <class T>
void LayerNorm<T>::backward(const AffineParams<T>& p, const Cache& c, const Mat<T>& dy,
                            const ParamGrads<T>& g, Mat<T>& dx, bool accumulate) {
  const int n = static_cast<int>(dy.rows()), d = static_cast<int>(dy.cols());
  Eigen::Map<const RowVec<T>> w(p.w, d);
  if (g.w) Eigen::Map<RowVec<T>>(g.w, d) += dy.cwiseProduct(c.xhat).colwise().sum();
  if (g.b) Eigen::Map<RowVec<T>>(g.b, d) += dy.colwise().sum();
  if (!accumulate) dx.setZero(n, d);
  RowVec<T> dxh(d);
  for (int i = 0; i < n; ++i) {
    dxh = dy.row(i).cwiseProduct(w);
    const T m1 = dxh.mean();
    const T m2 = dxh.dot(c.xhat.row(i)) / T(d);
    dx.row(i).array() += c.rstd[i] * (dxh.array() - m1 - c.xhat.row(i).array() * m2);
  }
}

template <class T>
void Gelu<T>::forward(const Mat<T>& x, Mat<T>& y) {
  const T r = T(1) / std::sqrt(T(2));
  y = x.unaryExpr([r](T v) { return T(0.5) * v * (T(1) + std::erf(v * r)); });
}

template <class T>
void Gelu<T>::backward(const Mat<T>& x, const Mat<T>& dy, Mat<T>& dx) {
  const T r = T(1) / std::sqrt(T(2));
  const T inv_sqrt_2pi = T(0.3989422804014327);
  dx = x.binaryExpr(dy, [=](T v, T d) {
    const T cdf = T(0.5) * (T(1) + std::erf(v * r));
    const T pdf = inv_sqrt_2pi * std::exp(T(-0.5) * v * v);
    return d * (cdf + v * pdf);
  });
}

template <class T>
void Relu<T>::forward_inplace(Mat<T>& x) {
  x = x.cwiseMax(T(0));
}

template <class T>
void Relu<T>::backward(const Mat<T>& y, const Mat<T>& dy, Mat<T>& dx) {
  dx = (y.array() > T(0)).select(dy, T(0));
}

template <class T>
void Softmax<T>::forward(const Mat<T>& x, T temperature, Mat<T>& y) {
  y.resize(x.rows(), x.cols());
  const T inv = T(1) / temperature;
  for (int i = 0; i < x.rows(); ++i) {
    const T mx = x.row(i).maxCoeff();
    y.row(i) = ((x.row(i).array() - mx) * inv).exp();
    y.row(i) /= y.row(i).sum();
  }
}

template <class T>
void Softmax<T>::backward(const Mat<T>& y, const Mat<T>& dy, T temperature, Mat<T>& dx) {
  dx.resize(y.rows(), y.cols());
  const T inv = T(1) / temperature;
  for (int i = 0; i < y.rows(); ++i) {
    const T s = y.row(i).dot(dy.row(i));
    dx.row(i) = inv * y.row(i).array() * (dy.row(i).array() - s);
  }
}

template <class T>
void Mlp<T>::forward(const LinearParams<T>& fc1, const LinearParams<T>& fc2, const Mat<T>& x,
                     Mat<T>& y, Cache& c) {
  Linear<T>::forward(fc1, x, c.h);
  Gelu<T>::forward(c.h, c.a);
  Linear<T>::forward(fc2, c.a, y);
}

template <class T>
void Mlp<T>::backward(const LinearParams<T>& fc1, const LinearParams<T>& fc2, const Mat<T>& x,
                      const Cache& c, const Mat<T>& dy, const ParamGrads<T>& g1,
                      const ParamGrads<T>& g2, Mat<T>* dx, bool accumulate, Mat<T>& scratch) {
  Linear<T>::backward(fc2, c.a, dy, g2, &scratch);
  Gelu<T>::backward(c.h, scratch, scratch);
  Linear<T>::backward(fc1, x, scratch, g1, dx, accumulate);
}

template <class T>
void RowNormalize<T>::forward(const Mat<T>& x, Mat<T>& y, std::vector<T>& norms) {
  norms.resize(x.rows());
  y.resize(x.rows(), x.cols());
  for (int i = 0; i < x.rows(); ++i) {
    norms[i] = x.row(i).norm();
    y.row(i) = x.row(i) / std::max(norms[i], T(1e-8));
  }
}

template <class T>
void RowNormalize<T>::backward(const Mat<T>& y, const std::vector<T>& norms, const Mat<T>& dy,
                               Mat<T>& dx) {
  dx.resize(y.rows(), y.cols());
  for (int i = 0; i < y.rows(); ++i) {
    if (norms[i] > T(1e-8)) {
      dx.row(i) = (dy.row(i) - y.row(i) * y.row(i).dot(dy.row(i))) / norms[i];
    } else {
      // The clamp is active: the denominator is a constant.
      dx.row(i) = dy.row(i) / T(1e-8);
    }
  }
}

#define SMODP_INSTANTIATE(T)    \
  template struct Linear<T>;    \
  template struct LayerNorm<T>; \
  template struct Gelu<T>;      \
  template struct Relu<T>;      \
  template struct Softmax<T>;   \
  template struct Mlp<T>;       \
  template struct RowNormalize<T>;
SMODP_INSTANTIATE(float)
SMODP_INSTANTIATE(double)
#undef SMODP_INSTANTIATE

}  // namespace smodp::trainer
