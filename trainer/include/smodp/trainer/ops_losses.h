// The batch-level loss terms of docs/model.md §10 and their gradients. Names and argument order
// follow trainer/torch/smodp_torch/losses.py, so a term reads the same in both; the trailing
// output pointers are what autograd gives the PyTorch reference for free.
#pragma once

#include <cstdint>
#include <vector>

#include "smodp/models/config.h"
#include "smodp/trainer/ops.h"

namespace smodp::trainer {

// m = ceil(rho (B - 1)), clamped to [0, B - 1]. A tolerance of 1e-4 absorbs the float/double
// representation of rho (0.1f * 10 is 1.0000000149), so every implementation agrees.
int keep_count(double keep_ratio, int batch);

// w [B, B] from unit skill embeddings u [B, U]: d_ij = max(<u_i, u_j>, 0), d_ii = 0, the m
// largest per row kept (ties: lower j), the rest zero.
template <class T>
Mat<T> contrast_weights(const Mat<T>& u, double keep_ratio);

// Weighted cross-entropy over the rows of `logits` [B, B] (softmax over every j):
//   L = -mean over rows with sum_j w_ij > 0 of (1 / sum_j w_ij) sum_j w_ij log softmax_j
// and 0 if no row has weight, in which case *dlogits is left empty: the callers then skip the
// chain rule rather than push zeros through it.
template <class T>
T weighted_ce(const Mat<T>& logits, const Mat<T>& w, Mat<T>* dlogits = nullptr);

// L_diff: the mean over samples, horizon and action dimensions of w_i (eps_hat - eps)^2.
// eps_hat[i] is sample i's [H, A]; eps holds the batch's noise, sample-major; weight holds w_i
// per sample (null or empty: all 1). *deps_hat (if not null) receives each sample's gradient.
template <class T>
double diffusion(const std::vector<const Mat<T>*>& eps_hat, const std::vector<float>& eps,
                 std::vector<Mat<T>>* deps_hat = nullptr,
                 const std::vector<float>* weight = nullptr);

// L_lb = E sum_e f_e P_e per layer over every token of the batch (`load_balance: tokens`), or
// the mean of that term over the context tokens and over the chunk rows (`context_and_chunks`);
// averaged over layers. probs[l][i] is sample i's softmax p [T, E] at layer l, kept[l][i] its
// top-k mask (T * E bytes, 1 = kept). f_e is a count and carries no gradient; *dprobs (if not
// null) receives, per layer, d(lambda_lb L_lb) / dp [T, E], the same for every sample.
template <class T>
double load_balance(const models::ModelConfig& cfg,
                    const std::vector<std::vector<const Mat<T>*>>& probs,
                    const std::vector<std::vector<const uint8_t*>>& kept,
                    std::vector<Mat<T>>* dprobs = nullptr);

// L_interCL: weighted_ce(<norm(z_hat_i), u_j> / tau_c, w), u already unit length and used as
// given. *dz_hat (if not null) receives grad_scale * dL/dz_hat.
template <class T>
T inter_cl(const Mat<T>& z_hat, const Mat<T>& u, const Mat<T>& w, T tau_c, Mat<T>* dz_hat = nullptr,
           T grad_scale = T(1));

// L_intraCL: for each layer of cfg.intra_layers, r_i = norm(vec(Psi_i)) and
// weighted_ce(<r_i, r_j> / tau_c, w), both sides carrying gradient; averaged over those layers.
// logits[l] is [B, T * E] (row i: sample i's broadcast Psi, row-major), empty for a layer that
// is not chosen. *dlogits (if not null) receives, per chosen layer, d(lambda_intra L) / dlogits.
template <class T>
double intra_cl(const models::ModelConfig& cfg, const std::vector<Mat<T>>& logits, const Mat<T>& w,
                std::vector<Mat<T>>* dlogits = nullptr);

}  // namespace smodp::trainer
