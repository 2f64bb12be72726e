// The routing and expert half of an MoE layer (docs/model.md §7): the top-k softmax gate and
// the gathered-row expert dispatch. The runtime's counterpart is top_k_gates and the expert
// loop of Exec::layer (runtime/src/exec_ops.cc, exec_forward.cc).
#pragma once

#include <cstdint>
#include <vector>

#include "smodp/trainer/ops.h"

namespace smodp::trainer {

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
