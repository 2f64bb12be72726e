// Vision ops on CHW feature maps [channels, side * side]: 3x3 convolution, GroupNorm and
// average pooling to tokens. See ops.h for the conventions.
#pragma once

#include "smodp/trainer/ops.h"

namespace smodp::trainer {

// Weight [cout, cin, 3, 3], bias [cout]; zero padding 1.
template <class T>
struct ConvParams {
  const T* w = nullptr;
  const T* b = nullptr;
  int cin = 0, cout = 0;
};

inline int conv_out_side(int side, int stride) {
  return (side - 1) / stride + 1;
}

template <class T>
struct Conv3x3 {
  // x [cin, side^2] -> y [cout, out_side^2], as one GEMM over an im2col buffer (`col`, reused).
  static void forward(const ConvParams<T>& p, int stride, int side, const Mat<T>& x, Mat<T>& y,
                      Mat<T>& col);
  // g += (dW, db); *dx (if not null) = or += the input gradient. `col` and `dcol` are scratch.
  static void backward(const ConvParams<T>& p, int stride, int side, const Mat<T>& x,
                       const Mat<T>& dy, const ParamGrads<T>& g, Mat<T>* dx, bool accumulate,
                       Mat<T>& col, Mat<T>& dcol);
};

// GroupNorm over (channels / groups) x spatial, biased variance, eps 1e-5, per-channel affine.
template <class T>
struct GroupNorm {
  struct Cache {
    Mat<T> xhat;
    std::vector<T> rstd;  // per group
  };
  static void forward(const AffineParams<T>& p, int groups, const Mat<T>& x, Mat<T>& y, Cache& c);
  static void backward(const AffineParams<T>& p, int groups, const Cache& c, const Mat<T>& dy,
                       const ParamGrads<T>& g, Mat<T>& dx);
};

// Average pooling of x [C, f^2] into g x g cells (row-major), giving tokens [g^2, C].
template <class T>
struct AvgPoolTokens {
  static void forward(const Mat<T>& x, int side, int grid, Mat<T>& tokens);
  static void backward(const Mat<T>& dtokens, int side, int grid, Mat<T>& dx);
};

}  // namespace smodp::trainer
