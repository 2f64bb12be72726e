// The batch-level loss terms of docs/model.md §10 and their gradients.
#pragma once

#include <vector>

#include "smodp/trainer/ops.h"

namespace smodp::trainer {

// m = ceil(rho (B - 1)), clamped to [0, B - 1]. A tolerance of 1e-4 absorbs the float/double
// representation of rho (0.1f * 10 is 1.0000000149), so every implementation agrees.
int contrastive_keep_count(int batch, double keep_ratio);

// w [B, B] from unit skill embeddings u [B, U]: d_ij = max(<u_i, u_j>, 0), d_ii = 0, the m
// largest per row kept (ties: lower j), the rest zero.
template <class T>
Mat<T> contrastive_weights(const Mat<T>& u, double keep_ratio);

// Weighted cross-entropy with logits_ij = <a_i, b_j> / tau over j (all j of the batch):
//   L = -mean over rows with sum_j w_ij > 0 of (1 / sum_j w_ij) sum_j w_ij log softmax_j
// (0 if no row has weight). Adds dL/da, dL/db to *da, *db when not null.
template <class T>
T weighted_contrastive(const Mat<T>& a, const Mat<T>& b, const Mat<T>& w, T tau, Mat<T>* da,
                       Mat<T>* db);

// Mean squared error over all elements; *dpred (if not null) = d/dpred.
template <class T>
T mse(const Mat<T>& pred, const Mat<T>& target, Mat<T>* dpred);

}  // namespace smodp::trainer
