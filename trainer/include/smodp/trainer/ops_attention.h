// Multi-head softmax attention (scale 1/sqrt(d_h)) with the masks of docs/model.md §7, and
// the top-k softmax gate and gathered-row expert dispatch of the MoE layers.
#pragma once

#include <cstdint>
#include <vector>

#include "smodp/models/config.h"
#include "smodp/trainer/ops.h"

namespace smodp::trainer {

// Which key j query i may see. `none` (cross-attention) allows everything.
struct AttnMask {
  bool none = true;
  models::AttentionMode mode = models::AttentionMode::kFull;
  int n_ctx = 0;  // T_ctx, for kBlock
  bool allowed(int i, int j) const {
    if (none) return true;
    switch (mode) {
      case models::AttentionMode::kBlock:
        return i >= n_ctx || j < n_ctx;
      case models::AttentionMode::kCausal:
        return j <= i;
      case models::AttentionMode::kFull:
        return true;
    }
    return true;
  }
};

// The attention core on projected q [tq, D], k [tk, D], v [tk, D] -> o [tq, D].
template <class T>
struct Attention {
  struct Cache {
    std::vector<Mat<T>> probs;  // per head [tq, tk]
  };
  static void forward(const Mat<T>& q, const Mat<T>& k, const Mat<T>& v, int heads,
                      const AttnMask& mask, Mat<T>& o, Cache& c);
  static void backward(const Mat<T>& q, const Mat<T>& k, const Mat<T>& v, int heads, const Cache& c,
                       const Mat<T>& dout, Mat<T>& dq, Mat<T>& dk, Mat<T>& dv, Mat<T>& scratch);
};

// G = top-k(softmax(logits / temperature)) per row; kept probabilities, others zero; ties go
// to the lower expert index; optionally renormalised over the kept ones. The selection itself
// carries no gradient.
template <class T>
struct TopKGate {
  struct Cache {
    Mat<T> p;                   // softmax probabilities [n, E]
    Mat<T> gate;                // G [n, E]
    std::vector<uint8_t> kept;  // [n * E]
    std::vector<T> kept_sum;    // per row
  };
  static void forward(const Mat<T>& logits, T temperature, int k, bool renormalize, Cache& c);
  // dlogits from dgate [n, E] plus an optional direct gradient on p (the load-balance term).
  static void backward(const Cache& c, T temperature, bool renormalize, const Mat<T>& dgate,
                       const Mat<T>* dp, Mat<T>& dlogits, Mat<T>& scratch);
};

// One expert, Linear-GELU-Linear.
template <class T>
struct ExpertParams {
  LinearParams<T> fc1, fc2;
};
template <class T>
struct ExpertGrads {
  ParamGrads<T> fc1, fc2;
};

// out += sum_e G[:, e] * Expert_e(x), running each expert only on the rows routed to it.
template <class T>
struct MoeDispatch {
  struct ExpertCache {
    std::vector<int> rows;
    Mat<T> x, y;  // gathered inputs, expert outputs (before the gate)
    typename Mlp<T>::Cache mlp;
  };
  struct Cache {
    std::vector<ExpertCache> e;
  };
  static void forward(const std::vector<ExpertParams<T>>& p, const Mat<T>& x,
                      const typename TopKGate<T>::Cache& gate, Mat<T>& out, Cache& c);
  // dx += input gradient; dgate = gradient on G (set, zero where not kept).
  static void backward(const std::vector<ExpertParams<T>>& p,
                       const typename TopKGate<T>::Cache& gate, const Cache& c, const Mat<T>& dout,
                       const std::vector<ExpertGrads<T>>& g, Mat<T>& dx, Mat<T>& dgate,
                       Mat<T>& scratch);
};

}  // namespace smodp::trainer
