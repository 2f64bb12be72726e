// Multi-head softmax attention (scale 1/sqrt(d_h)) with the masks of docs/model.md §7. The
// MoE gate and dispatch are in ops_moe.h.
#pragma once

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

}  // namespace smodp::trainer
