// Vision ops: 3x3 convolution (im2col + one GEMM), GroupNorm, average pooling to tokens.
#include <cmath>

#include "gemm.h"
#include "smodp/trainer/ops_conv.h"

namespace smodp::trainer {
namespace {

// Output columns ox whose input column ox * stride + kx - 1 lies inside the image.
inline void valid_columns(int side, int stride, int os, int lo[3], int hi[3]) {
  for (int kx = 0; kx < 3; ++kx) {
    lo[kx] = kx == 0 ? 1 : 0;  // ix = -1 at ox = 0 for the left tap
    int h = os;
    while (h > lo[kx] && (h - 1) * stride + kx - 1 >= side) --h;
    hi[kx] = h;
  }
}

// col[(ci * 9 + ky * 3 + kx)][oy * os + ox] = x[ci][(oy s + ky - 1) * side + ox s + kx - 1].
template <class T>
void im2col(const Mat<T>& x, int cin, int side, int stride, Mat<T>& col) {
  const int os = conv_out_side(side, stride);
  int ox_lo[3], ox_hi[3];
  valid_columns(side, stride, os, ox_lo, ox_hi);
  col.resize(cin * 9, os * os);
  for (int ci = 0; ci < cin; ++ci) {
    const T* src = x.row(ci).data();
    for (int ky = 0; ky < 3; ++ky) {
      for (int kx = 0; kx < 3; ++kx) {
        T* dst = col.row(ci * 9 + ky * 3 + kx).data();
        for (int oy = 0; oy < os; ++oy) {
          const int iy = oy * stride + ky - 1;
          T* d = dst + oy * os;
          if (iy < 0 || iy >= side) {
            for (int ox = 0; ox < os; ++ox) d[ox] = T(0);
            continue;
          }
          const T* s = src + iy * side + kx - 1;
          const int lo = ox_lo[kx], hi = ox_hi[kx];
          for (int ox = 0; ox < lo; ++ox) d[ox] = T(0);
          if (stride == 1) {
            for (int ox = lo; ox < hi; ++ox) d[ox] = s[ox];
          } else {
            for (int ox = lo; ox < hi; ++ox) d[ox] = s[ox * stride];
          }
          for (int ox = hi; ox < os; ++ox) d[ox] = T(0);
        }
      }
    }
  }
}

template <class T>
void col2im_add(const Mat<T>& col, int cin, int side, int stride, Mat<T>& dx) {
  const int os = conv_out_side(side, stride);
  int ox_lo[3], ox_hi[3];
  valid_columns(side, stride, os, ox_lo, ox_hi);
  for (int ci = 0; ci < cin; ++ci) {
    T* dst = dx.row(ci).data();
    for (int ky = 0; ky < 3; ++ky) {
      for (int kx = 0; kx < 3; ++kx) {
        const T* src = col.row(ci * 9 + ky * 3 + kx).data();
        for (int oy = 0; oy < os; ++oy) {
          const int iy = oy * stride + ky - 1;
          if (iy < 0 || iy >= side) continue;
          T* d = dst + iy * side;
          const T* s = src + oy * os;
          T* dd = d + kx - 1;
          for (int ox = ox_lo[kx]; ox < ox_hi[kx]; ++ox) dd[ox * stride] += s[ox];
        }
      }
    }
  }
}

}  // namespace

template <class T>
void Conv3x3<T>::forward(const ConvParams<T>& p, int stride, int side, const Mat<T>& x, Mat<T>& y,
                         Mat<T>& col) {
  im2col(x, p.cin, side, stride, col);
  const int k = p.cin * 9, n = static_cast<int>(col.cols());
  y.resize(p.cout, n);
  gemm(p.cout, n, k, p.w, k, false, col.data(), n, false, y.data(), n, false);
  y.colwise() += Eigen::Map<const Eigen::Matrix<T, Eigen::Dynamic, 1>>(p.b, p.cout);
}

template <class T>
void Conv3x3<T>::backward(const ConvParams<T>& p, int stride, int side, const Mat<T>& x,
                          const Mat<T>& dy, const ParamGrads<T>& g, Mat<T>* dx, bool accumulate,
                          Mat<T>& col, Mat<T>& dcol) {
  if (g.w) {
    im2col(x, p.cin, side, stride, col);
    const int n = static_cast<int>(col.cols());
    gemm(p.cout, p.cin * 9, n, dy.data(), n, false, col.data(), n, true, g.w, p.cin * 9, true);
  }
  if (g.b) Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, 1>>(g.b, p.cout) += dy.rowwise().sum();
  if (dx) {
    const int k = p.cin * 9, n = static_cast<int>(dy.cols());
    dcol.resize(k, n);
    gemm(k, n, p.cout, p.w, k, true, dy.data(), n, false, dcol.data(), n, false);
    if (!accumulate) dx->setZero(p.cin, side * side);
    col2im_add(dcol, p.cin, side, stride, *dx);
  }
}

template <class T>
void GroupNorm<T>::forward(const AffineParams<T>& p, int groups, const Mat<T>& x, Mat<T>& y,
                           Cache& c) {
  const int C = static_cast<int>(x.rows()), n = static_cast<int>(x.cols());
  const int cpg = C / groups;
  c.xhat.resize(C, n);
  c.rstd.resize(groups);
  y.resize(C, n);
  for (int gi = 0; gi < groups; ++gi) {
    auto blk = x.middleRows(gi * cpg, cpg);
    const T mean = blk.mean();
    const T var = (blk.array() - mean).square().mean();
    const T rstd = T(1) / std::sqrt(var + T(1e-5));
    c.rstd[gi] = rstd;
    c.xhat.middleRows(gi * cpg, cpg) = (blk.array() - mean) * rstd;
    for (int ch = gi * cpg; ch < (gi + 1) * cpg; ++ch) {
      y.row(ch) = c.xhat.row(ch).array() * p.w[ch] + p.b[ch];
    }
  }
}

template <class T>
void GroupNorm<T>::backward(const AffineParams<T>& p, int groups, const Cache& c, const Mat<T>& dy,
                            const ParamGrads<T>& g, Mat<T>& dx) {
  const int C = static_cast<int>(dy.rows()), n = static_cast<int>(dy.cols());
  const int cpg = C / groups;
  dx.resize(C, n);
  for (int ch = 0; ch < C; ++ch) {
    if (g.w) g.w[ch] += dy.row(ch).dot(c.xhat.row(ch));
    if (g.b) g.b[ch] += dy.row(ch).sum();
  }
  const T count = T(cpg) * T(n);
  for (int gi = 0; gi < groups; ++gi) {
    T m1 = 0, m2 = 0;
    for (int ch = gi * cpg; ch < (gi + 1) * cpg; ++ch) {
      dx.row(ch) = dy.row(ch) * p.w[ch];  // dxhat
      m1 += dx.row(ch).sum();
      m2 += dx.row(ch).dot(c.xhat.row(ch));
    }
    m1 /= count;
    m2 /= count;
    auto blk = dx.middleRows(gi * cpg, cpg);
    blk =
        (c.rstd[gi] * (blk.array() - m1 - c.xhat.middleRows(gi * cpg, cpg).array() * m2)).matrix();
  }
}

template <class T>
void AvgPoolTokens<T>::forward(const Mat<T>& x, int side, int grid, Mat<T>& tokens) {
  const int C = static_cast<int>(x.rows()), cell = side / grid;
  const T inv = T(1) / T(cell * cell);
  tokens.setZero(grid * grid, C);
  for (int ch = 0; ch < C; ++ch) {
    const T* src = x.row(ch).data();
    for (int gy = 0; gy < grid; ++gy) {
      for (int gx = 0; gx < grid; ++gx) {
        T s = 0;
        for (int y = gy * cell; y < (gy + 1) * cell; ++y) {
          for (int xx = gx * cell; xx < (gx + 1) * cell; ++xx) s += src[y * side + xx];
        }
        tokens(gy * grid + gx, ch) = s * inv;
      }
    }
  }
}

template <class T>
void AvgPoolTokens<T>::backward(const Mat<T>& dtokens, int side, int grid, Mat<T>& dx) {
  const int C = static_cast<int>(dtokens.cols()), cell = side / grid;
  const T inv = T(1) / T(cell * cell);
  dx.resize(C, side * side);
  for (int ch = 0; ch < C; ++ch) {
    T* dst = dx.row(ch).data();
    for (int y = 0; y < side; ++y) {
      for (int xx = 0; xx < side; ++xx) {
        dst[y * side + xx] = dtokens((y / cell) * grid + xx / cell, ch) * inv;
      }
    }
  }
}

template struct Conv3x3<float>;
template struct Conv3x3<double>;
template struct GroupNorm<float>;
template struct GroupNorm<double>;
template struct AvgPoolTokens<float>;
template struct AvgPoolTokens<double>;

}  // namespace smodp::trainer
