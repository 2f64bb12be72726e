// The top-k softmax gate and the gathered-row expert dispatch (docs/model.md §7).
#include "smodp/trainer/ops_moe.h"

namespace smodp::trainer {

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

#define SMODP_INSTANTIATE(T)   \
  template struct TopKGate<T>; \
  template struct MoeDispatch<T>;
SMODP_INSTANTIATE(float)
SMODP_INSTANTIATE(double)
#undef SMODP_INSTANTIATE

}  // namespace smodp::trainer
