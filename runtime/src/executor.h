// The executor's internals: tensor indices derived from the tensor list, the arena's buffers
// for one act() call, and the ops the forward is built from.
#pragma once

#include <cstdint>

#include "smodp/models/config.h"
#include "smodp/runtime/kernels.h"
#include "smodp/runtime/memory_plan.h"
#include "smodp/runtime/model.h"
#include "smodp/runtime/policy.h"
#include "smodp/runtime/profiler.h"
#include "thread_pool.h"

namespace smodp::runtime::exec {

// Where each tensor the executor reads sits in the weight table (tensor-list order,
// models/src/tensors.cc). build() finds every one by name in that list when the policy is
// created, so the hot path neither looks a name up nor counts positions by hand. An index is a
// weight's (or a norm's gamma); the list emits its bias (beta) right after it, which build()
// checks, so bias_of(i) is weights[i + 1].
struct StageIndex {
  int conv1, norm1, conv2, norm2;
  int down, down_norm;  // -1 on the last stage
};

struct LayerIndex {
  int norm1, q, k, v, o, norm2;
  int router_fc1, router_fc2;  // -1 with routing: dense
  int ffn_fc1, ffn_fc2;        // -1 unless routing: dense
  int expert_fc1[models::kMaxExperts], expert_fc2[models::kMaxExperts];
};

struct TensorIndex {
  int image_mean, image_std, proprio_mean, proprio_std, action_min, action_max;
  int stem, stem_norm;
  StageIndex stages[models::kMaxCnnStages];
  int vision_proj, view_embed, ctx_proprio, ctx_goal, ctx_pos;
  int ctx_film;  // -1 without goal_film
  int skill_query, skill_norm, skill_q, skill_k, skill_v, skill_o, skill_fc1, skill_fc2;
  int cond_c, cond_z, act_in, act_pos, time_fc1, time_fc2;
  LayerIndex layers[models::kMaxLayers];
  int head_norm, head_out;

  // Fills every index from the tensor list of a valid config without allocating. False if a
  // tensor the executor needs is missing or a weight is not followed by its bias.
  bool build(const models::ModelConfig& cfg);
};

// Pointers to the arena's buffers for one act() call.
struct Buffers {
  TensorRef* refs;
  float *image, *fmap_a, *fmap_b, *fmap_c, *cells;
  float *conv_pad, *conv_flat;  // convolution scratch (exec_simd.h)
  float *ctx, *skill_norm, *skill_kv, *skill_vec, *cond, *temb;
  float* tau;  // infer_steps x D: tau(s) of each DDIM timestep, filled by Policy::create
  float *h, *x, *y, *q, *attn, *scores, *kv;
  float *router_hidden, *router_logits, *gates;
  int32_t* tokens;
  float *expert_in, *expert_hidden, *expert_out;
  int8_t* qact;
  float* qscales;
  float *diff_x, *diff_eps;
  double* abar;
  int32_t* steps;
  float* out_actions;
  int32_t* out_experts;
  float *out_gates, *out_logits;
  int qact_stride;  // bytes per row of qact

  // False if the plan lacks a buffer the executor needs (a planner/executor mismatch).
  bool bind(const MemoryPlan& plan, uint8_t* arena);
};

// One act() call's context: the model, the kernel path and the arena's buffers.
struct Exec {
  const models::ModelConfig& cfg;
  const TensorIndex& tensors;
  const TensorRef* weights;  // the weight table, tensor-list order
  KernelPath path;
  const PolicyOptions& opts;
  Buffers& bufs;
  Profiler* prof = nullptr;    // opts.profiler; every hook tests it before reading the clock
  int step = -1;               // the denoising step being run, -1 for the once-per-chunk part
  ThreadPool* pool = nullptr;  // null: everything on the calling thread

  const float* f32(int index) const { return weights[index].f32(); }
  // The bias (or beta) paired with the weight (or gamma) at `index` (see TensorIndex).
  const float* bias_of(int index) const { return weights[index + 1].f32(); }

  // y = x W^T + b for the Linear whose weight is tensor `index` (bias index + 1), through the
  // int8 or float32 kernel its storage asks for. accumulate adds into y.
  void linear(int index, const float* x, int rows, int x_stride, float* y, int y_stride,
              bool accumulate = false) const;

  // Forward stages (exec_vision.cc, exec_forward.cc), named as in docs/model.md's table of
  // implementations.
  void encode_images(const Observation& obs);                    // vision tokens into bufs.ctx
  void context_tokens(const float* proprio, const float* goal);  // rest of C, + ctx.pos
  void skill_predictor();                                        // z_hat
  void skill_conditioning();                                     // c, h_skill into bufs.cond
  const float* z_hat() const;
  void step_embedding(int step);  // tau(s) into bufs.temb + 2D
  // Chunk-row gates of every layer into out.*; step is -1 when fixed for the chunk.
  void route_chunk(const float* row, int step);
  // The action rows of H0 from bufs.diff_x and tau (one row of bufs.tau).
  void action_tokens(const float* tau);
  void layer(int l, int r0, int r1);  // rows [r0, r1) through layer l
  // The two halves of layer(); t is the profiler's lap start, returned advanced.
  uint64_t layer_attention(int l, int r0, int r1, uint64_t t);  // X = H + MHA(LN1(H + 1 c^T))
  void moe_experts(int l, int r0, int r1, uint64_t t);          // H = X + experts(LN2(X))
  void head();                                                  // eps_hat into bufs.diff_eps
};

// Records op `o` from t0 to now and returns now: consecutive laps tile the chunk's time.
inline uint64_t lap(Profiler* p, ProfOp o, int step, int layer, uint32_t rows, uint64_t t0) {
  const uint64_t t1 = Profiler::now();
  p->record(o, step, layer, -1, rows, t0, t1);
  return t1;
}

// Small ops (exec_ops.cc; layer_norm is in exec_simd.h).
void gelu_inplace(float* x, int n);
void softmax_inplace(float* x, int n);
// Gates of one router row: softmax(logits / temperature), the top_k largest kept (ties to the
// lower index, ascending in `experts`), optionally renormalised. `dense_gates` (n_experts
// values, may be null) receives the kept gates with zeros elsewhere.
void top_k_gates(const float* logits, int n_experts, int top_k, float temperature, bool renormalize,
                 int32_t* experts, float* gates, float* dense_gates);

}  // namespace smodp::runtime::exec
