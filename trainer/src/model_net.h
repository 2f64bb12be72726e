// Internals of ModelCore: typed views of the parameters (or of a gradient buffer with the same
// layout), the per-sample activation tape, and the per-sample forward and backward passes.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "smodp/models/config.h"
#include "smodp/trainer/batch.h"
#include "smodp/trainer/ops.h"
#include "smodp/trainer/ops_attention.h"
#include "smodp/trainer/ops_conv.h"
#include "smodp/trainer/ops_moe.h"

namespace smodp::trainer::detail {

// Pointers to every tensor of the model. The same struct views the read-only parameters and a
// writable gradient buffer (grad() casts back); statistics are null in a gradient view.
template <class T>
struct Net {
  struct Stage {
    ConvParams<T> conv1, conv2, down;
    AffineParams<T> norm1, norm2, down_norm;
  };
  struct Layer {
    AffineParams<T> norm1, norm2;
    LinearParams<T> q, k, v, o;
    LinearParams<T> router_fc1, router_fc2;
    std::vector<ExpertParams<T>> experts;
    LinearParams<T> ffn_fc1, ffn_fc2;
  };
  const T *image_mean = nullptr, *image_std = nullptr;
  const T *proprio_mean = nullptr, *proprio_std = nullptr;
  ConvParams<T> stem;
  AffineParams<T> stem_norm;
  std::vector<Stage> stages;
  LinearParams<T> vision_proj;
  const T* view_embed = nullptr;
  LinearParams<T> ctx_proprio, ctx_goal;
  LinearParams<T> ctx_film;  // null pointers without goal_film
  const T* ctx_pos = nullptr;
  const T* skill_query = nullptr;
  AffineParams<T> skill_norm;
  LinearParams<T> skill_q, skill_k, skill_v, skill_o, skill_fc1, skill_fc2;
  LinearParams<T> cond_c, cond_z, act_in;
  const T* act_pos = nullptr;
  LinearParams<T> time_fc1, time_fc2;
  std::vector<Layer> layers;
  AffineParams<T> head_norm;
  LinearParams<T> head_out;
};

// `lookup(name)` returns the tensor's storage (null allowed for statistics).
template <class T>
Net<T> build_net(const models::ModelConfig& cfg,
                 const std::function<const T*(const char*)>& lookup);

template <class T>
inline ParamGrads<T> grad(const LinearParams<T>& p) {
  return {const_cast<T*>(p.w), const_cast<T*>(p.b)};
}
template <class T>
inline ParamGrads<T> grad(const AffineParams<T>& p) {
  return {const_cast<T*>(p.w), const_cast<T*>(p.b)};
}
template <class T>
inline ParamGrads<T> grad(const ConvParams<T>& p) {
  return {const_cast<T*>(p.w), const_cast<T*>(p.b)};
}
template <class T>
inline T* grad(const T* p) {
  return const_cast<T*>(p);
}

template <class T>
struct ImageTape {
  struct Stage {
    typename GroupNorm<T>::Cache n1, n2, nd;
    Mat<T> r, y_mid, y_out;  // ReLU outputs
  };
  Mat<T> x;  // normalised input [3, S^2]
  typename GroupNorm<T>::Cache stem_norm;
  Mat<T> y0;
  std::vector<Stage> stages;
};

template <class T>
struct LayerTape {
  Mat<T> h_in, y, q, k, v, att, x, xn;
  typename LayerNorm<T>::Cache ln1, ln2;
  typename Attention<T>::Cache attn;
  Mat<T> router_in, psi, psi_full;  // [T_ctx + 1, D], [T_ctx + 1, E], [T, E]
  typename Mlp<T>::Cache router;
  typename TopKGate<T>::Cache gate;
  typename MoeDispatch<T>::Cache moe;
  typename Mlp<T>::Cache ffn;
};

template <class T>
struct SampleTape {
  std::vector<ImageTape<T>> images;
  Mat<T> pooled;  // [V Nf g^2, C]
  Mat<T> pn, goal, ctx;
  Mat<T> gain, vis;  // goal_film: 1 + ctx.film(g) [1, D] and the vision tokens it scaled
  typename LayerNorm<T>::Cache skill_ln;
  Mat<T> cn, query, sq, sk, sv, satt, a, z;
  typename Attention<T>::Cache skill_attn;
  typename Mlp<T>::Cache skill_ffn;
  Mat<T> c, h_skill, sinus, tau, xt;
  typename Mlp<T>::Cache time_mlp;
  std::vector<LayerTape<T>> layers;
  typename LayerNorm<T>::Cache head_ln;
  Mat<T> hn, eps_hat;
};

// Per-thread scratch, reused across samples; each buffer holds one kind of value.
template <class T>
struct Scratch {
  Mat<T> col, dcol;  // a convolution's unfolded input and its gradient (ops_conv.h)
  Mat<T> conv_out;   // a convolution's output before its GroupNorm
  Mat<T> cells;      // one image's pooled g x g cells [g^2, C]
  Mat<T> proj;       // a Linear's output before it is placed among the tokens
  Mat<T> norm_in;    // the rows entering a LayerNorm that are not kept (H + 1 c^T, head rows)
  Mat<T> ffn_out;    // the dense FFN's output, added to the sequence
  Mat<T> seq;        // the sequence H between layers [T, D]
  // Backward.
  Mat<T> d_relu;      // the gradient before a ReLU
  Mat<T> d_conv_out;  // the gradient on a convolution's output
  Mat<T> d_conv_in;   // the gradient on a convolution's input
  Mat<T> d_stage_in;  // the gradient on a vision stage's input, residual path included
  Mat<T> op_work;     // working memory of the attention, MLP and expert-dispatch backward
  Mat<T> gate_work;   // working memory of the top-k gate's backward
};

// Upstream gradients of one sample from the batch-level losses.
template <class T>
struct SampleUpstream {
  Mat<T> deps_hat;            // [H, A]
  Mat<T> dz;                  // [1, U]
  std::vector<Mat<T>> dpsi;   // per layer [T, E] (empty matrix: none)
  std::vector<Mat<T>> dp_lb;  // per layer [T, E]: dL_lb/dp of every token
};

template <class T>
void forward_sample(const models::ModelConfig& cfg, const Net<T>& net, const Batch& batch, int i,
                    const double* alphas_cumprod, SampleTape<T>& tape, Scratch<T>& s);

template <class T>
void backward_sample(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                     const SampleTape<T>& tape, const SampleUpstream<T>& up, Scratch<T>& s);

}  // namespace smodp::trainer::detail
