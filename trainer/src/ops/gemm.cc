#include "gemm.h"

#include <Eigen/Core>

namespace smodp::trainer {

namespace {

template <class T>
using RowMajor = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class T>
using In = Eigen::Map<const RowMajor<T>, 0, Eigen::OuterStride<>>;
template <class T>
using Out = Eigen::Map<RowMajor<T>, 0, Eigen::OuterStride<>>;

// The blocked kernel always: Eigen would take its coefficient-wise product for small shapes.
template <class T, class L, class R>
void blocked(Out<T>& c, const L& lhs, const R& rhs) {
  Eigen::internal::generic_product_impl<L, R, Eigen::DenseShape, Eigen::DenseShape,
                                        Eigen::GemmProduct>::scaleAndAddTo(c, lhs, rhs, T(1));
}

// op(A)[i][p] and op(B)[p][j] for the plain loop.
template <class T>
T at(const T* x, int ld, bool trans, int r, int col) {
  return trans ? x[static_cast<long>(col) * ld + r] : x[static_cast<long>(r) * ld + col];
}

}  // namespace

template <class T>
void gemm(int m, int n, int k, const T* a, int lda, bool trans_a, const T* b, int ldb, bool trans_b,
          T* c, int ldc, bool accumulate) {
  if (m == 0 || n == 0) return;
  Out<T> C(c, m, n, Eigen::OuterStride<>(ldc));
  if (!accumulate) C.setZero();
  if (k == 0) return;
  if (m == 1 || n == 1) {
    // Matrix-vector shapes: Eigen's kernels for them peel by address; a fixed order instead.
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) {
        T s = T(0);
        for (int p = 0; p < k; ++p) s += at(a, lda, trans_a, i, p) * at(b, ldb, trans_b, p, j);
        C(i, j) += s;
      }
    return;
  }
  const In<T> A(a, trans_a ? k : m, trans_a ? m : k, Eigen::OuterStride<>(lda));
  const In<T> B(b, trans_b ? n : k, trans_b ? k : n, Eigen::OuterStride<>(ldb));
  if (trans_a && trans_b)
    blocked(C, A.transpose(), B.transpose());
  else if (trans_a)
    blocked(C, A.transpose(), B);
  else if (trans_b)
    blocked(C, A, B.transpose());
  else
    blocked(C, A, B);
}

template void gemm<float>(int, int, int, const float*, int, bool, const float*, int, bool, float*,
                          int, bool);
template void gemm<double>(int, int, int, const double*, int, bool, const double*, int, bool,
                           double*, int, bool);

}  // namespace smodp::trainer
