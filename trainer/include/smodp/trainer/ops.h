// The trainer's differentiable building blocks (docs/model.md): each op is a class template
// over the scalar type (float for training, double for the finite-difference checks) with a
// forward that fills a small cache and a backward that reads it.
//
// Conventions: matrices are row-major; a token sequence is [tokens, width]; a feature map is
// [channels, side * side] (CHW). Parameter gradients are always accumulated (+=) so one buffer
// can collect a whole minibatch; input gradients are set unless `accumulate` says otherwise.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace smodp::trainer {

template <class T>
using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class T>
using RowVec = Eigen::Matrix<T, 1, Eigen::Dynamic>;
template <class T>
using MatMap = Eigen::Map<Mat<T>>;
template <class T>
using CMatMap = Eigen::Map<const Mat<T>>;

// A Linear(in -> out): weight [out, in], bias [out], pointing into caller storage.
template <class T>
struct LinearParams {
  const T* w = nullptr;
  const T* b = nullptr;
  int in = 0, out = 0;
};
// Affine parameters of a LayerNorm / GroupNorm, one per channel.
template <class T>
struct AffineParams {
  const T* w = nullptr;
  const T* b = nullptr;
  int n = 0;
};
// Gradient buffers with the same layout; null members are skipped.
template <class T>
struct ParamGrads {
  T* w = nullptr;
  T* b = nullptr;
};

template <class T>
struct Linear {
  // y = x W^T + b; x [n, in] -> y [n, out].
  static void forward(const LinearParams<T>& p, const Mat<T>& x, Mat<T>& y);
  // g += (dW, db); dx = dy W (added to *dx when accumulate). dx may be null.
  static void backward(const LinearParams<T>& p, const Mat<T>& x, const Mat<T>& dy,
                       const ParamGrads<T>& g, Mat<T>* dx, bool accumulate = false);
};

// LayerNorm over rows: biased variance, eps 1e-5, affine.
template <class T>
struct LayerNorm {
  struct Cache {
    Mat<T> xhat;
    std::vector<T> rstd;
  };
  static void forward(const AffineParams<T>& p, const Mat<T>& x, Mat<T>& y, Cache& c);
  static void backward(const AffineParams<T>& p, const Cache& c, const Mat<T>& dy,
                       const ParamGrads<T>& g, Mat<T>& dx, bool accumulate = false);
};

// Exact GELU, 0.5 x (1 + erf(x / sqrt 2)).
template <class T>
struct Gelu {
  static void forward(const Mat<T>& x, Mat<T>& y);
  // dx = dy * GELU'(x).
  static void backward(const Mat<T>& x, const Mat<T>& dy, Mat<T>& dx);
};

template <class T>
struct Relu {
  static void forward_inplace(Mat<T>& x);
  // dx = dy where the forward output y was positive (in place on dy allowed).
  static void backward(const Mat<T>& y, const Mat<T>& dy, Mat<T>& dx);
};

// Row-wise softmax of x / temperature.
template <class T>
struct Softmax {
  static void forward(const Mat<T>& x, T temperature, Mat<T>& y);
  static void backward(const Mat<T>& y, const Mat<T>& dy, T temperature, Mat<T>& dx);
};

// Linear-GELU-Linear, the shape of every MLP in the model (skill FFN, step embedding, router,
// experts, dense FFN).
template <class T>
struct Mlp {
  struct Cache {
    Mat<T> h, a;  // fc1 output, GELU output
  };
  static void forward(const LinearParams<T>& fc1, const LinearParams<T>& fc2, const Mat<T>& x,
                      Mat<T>& y, Cache& c);
  static void backward(const LinearParams<T>& fc1, const LinearParams<T>& fc2, const Mat<T>& x,
                       const Cache& c, const Mat<T>& dy, const ParamGrads<T>& g1,
                       const ParamGrads<T>& g2, Mat<T>* dx, bool accumulate, Mat<T>& scratch);
};

// Row-wise norm(v) = v / max(|v|_2, 1e-8).
template <class T>
struct RowNormalize {
  // norms[i] = |x_i|_2 (before the clamp).
  static void forward(const Mat<T>& x, Mat<T>& y, std::vector<T>& norms);
  static void backward(const Mat<T>& y, const std::vector<T>& norms, const Mat<T>& dy, Mat<T>& dx);
};

}  // namespace smodp::trainer
