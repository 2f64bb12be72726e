// The trainer's matrix products, in one translation unit compiled for the build machine's widest
// vectors (trainer/CMakeLists.txt); everything else in the trainer stays on the baseline
// instruction set. Eigen's coefficient-wise reductions choose their vector/scalar split from
// the data's address, and with 64-byte vectors the address of a std::vector's storage varies
// between runs, which would make a resumed training run round differently from an
// uninterrupted one. The products here go through Eigen's blocked kernel only, whose order
// depends on the shapes alone, and products with one row or column run a plain loop.
#pragma once

namespace smodp::trainer {

// C (m x n, row-major, leading dimension ldc) = op(A) op(B), or += when accumulate. op(A) is
// m x k: A is stored row-major as m x k (trans_a false) or k x m (true), leading dimension lda;
// op(B) is k x n likewise.
template <class T>
void gemm(int m, int n, int k, const T* a, int lda, bool trans_a, const T* b, int ldb, bool trans_b,
          T* c, int ldc, bool accumulate);

}  // namespace smodp::trainer
