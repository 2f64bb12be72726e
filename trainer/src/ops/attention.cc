// Multi-head attention, the top-k softmax gate and gathered-row expert dispatch.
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

template <class T>
void TopKGate<T>::forward(const Mat<T>& logits, T temperature, int k, bool renormalize, Cache& c) {
  const int n = static_cast<int>(logits.rows()), E = static_cast<int>(logits.cols());
  Softmax<T>::forward(logits, temperature, c.p);
  c.gate.setZero(n, E);
  c.kept.assign(static_cast<size_t>(n) * E, 0);
  c.kept_sum.assign(n, T(0));
  for (int i = 0; i < n; ++i) {
    uint8_t* kept = &c.kept[static_cast<size_t>(i) * E];
    for (int r = 0; r < k; ++r) {
      int best = -1;
      for (int e = 0; e < E; ++e) {
        // Strictly greater: an equal later expert never displaces an earlier one.
        if (!kept[e] && (best < 0 || c.p(i, e) > c.p(i, best))) best = e;
      }
      kept[best] = 1;
      c.kept_sum[i] += c.p(i, best);
    }
    for (int e = 0; e < E; ++e) {
      if (kept[e]) c.gate(i, e) = renormalize ? c.p(i, e) / c.kept_sum[i] : c.p(i, e);
    }
  }
}

template <class T>
void TopKGate<T>::backward(const Cache& c, T temperature, bool renormalize, const Mat<T>& dgate,
                           const Mat<T>* dp, Mat<T>& dlogits, Mat<T>& scratch) {
  const int n = static_cast<int>(c.p.rows()), E = static_cast<int>(c.p.cols());
  if (dp) {
    scratch = *dp;
  } else {
    scratch.setZero(n, E);
  }
  for (int i = 0; i < n; ++i) {
    const uint8_t* kept = &c.kept[static_cast<size_t>(i) * E];
    if (renormalize) {
      // G_e = p_e / S over kept e: dp_e = dG_e / S - sum_j dG_j p_j / S^2.
      T dot = 0;
      for (int e = 0; e < E; ++e) {
        if (kept[e]) dot += dgate(i, e) * c.p(i, e);
      }
      const T s = c.kept_sum[i];
      for (int e = 0; e < E; ++e) {
        if (kept[e]) scratch(i, e) += dgate(i, e) / s - dot / (s * s);
      }
    } else {
      for (int e = 0; e < E; ++e) {
        if (kept[e]) scratch(i, e) += dgate(i, e);
      }
    }
  }
  Softmax<T>::backward(c.p, scratch, temperature, dlogits);
}

template <class T>
void MoeDispatch<T>::forward(const std::vector<ExpertParams<T>>& p, const Mat<T>& x,
                             const typename TopKGate<T>::Cache& gate, Mat<T>& out, Cache& c) {
  const int n = static_cast<int>(x.rows()), E = static_cast<int>(p.size());
  c.e.resize(E);
  for (int e = 0; e < E; ++e) {
    ExpertCache& ec = c.e[e];
    ec.rows.clear();
    for (int i = 0; i < n; ++i) {
      if (gate.kept[static_cast<size_t>(i) * E + e]) ec.rows.push_back(i);
    }
    if (ec.rows.empty()) continue;
    ec.x.resize(static_cast<int>(ec.rows.size()), x.cols());
    for (size_t r = 0; r < ec.rows.size(); ++r) ec.x.row(r) = x.row(ec.rows[r]);
    Mlp<T>::forward(p[e].fc1, p[e].fc2, ec.x, ec.y, ec.mlp);
    for (size_t r = 0; r < ec.rows.size(); ++r) {
      out.row(ec.rows[r]) += gate.gate(ec.rows[r], e) * ec.y.row(r);
    }
  }
}

template <class T>
void MoeDispatch<T>::backward(const std::vector<ExpertParams<T>>& p,
                              const typename TopKGate<T>::Cache& gate, const Cache& c,
                              const Mat<T>& dout, const std::vector<ExpertGrads<T>>& g, Mat<T>& dx,
                              Mat<T>& dgate, Mat<T>& scratch) {
  const int E = static_cast<int>(p.size());
  dgate.setZero(dout.rows(), E);
  Mat<T> dy, dxe;
  for (int e = 0; e < E; ++e) {
    const ExpertCache& ec = c.e[e];
    if (ec.rows.empty()) continue;
    const int m = static_cast<int>(ec.rows.size());
    dy.resize(m, dout.cols());
    for (int r = 0; r < m; ++r) {
      const int i = ec.rows[r];
      dgate(i, e) = dout.row(i).dot(ec.y.row(r));
      dy.row(r) = gate.gate(i, e) * dout.row(i);
    }
    Mlp<T>::backward(p[e].fc1, p[e].fc2, ec.x, ec.mlp, dy, g[e].fc1, g[e].fc2, &dxe, false,
                     scratch);
    for (int r = 0; r < m; ++r) dx.row(ec.rows[r]) += dxe.row(r);
  }
}

#define SMODP_INSTANTIATE(T)    \
  template struct Attention<T>; \
  template struct TopKGate<T>;  \
  template struct MoeDispatch<T>;
SMODP_INSTANTIATE(float)
SMODP_INSTANTIATE(double)
#undef SMODP_INSTANTIATE

}  // namespace smodp::trainer
