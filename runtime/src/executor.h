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

// Indices into the tensor list (models/src/tensors.cc), computed from its fixed layout so the
// hot path never looks a name up. Policy::create checks every name against the list.
struct TensorIndex {
  explicit TensorIndex(const models::ModelConfig& c);

  // Statistics.
  static constexpr int kImageMean = 0, kImageStd = 1, kProprioMean = 2, kProprioStd = 3;
  static constexpr int kActionMin = 4, kActionMax = 5;
  static constexpr int kStem = 6, kStemNorm = 8;  // weight; bias is +1
  // Stage i: conv1 +0, norm1 +2, conv2 +4, norm2 +6, down +8, down_norm +10.
  int stage(int i) const { return 10 + 12 * i; }

  int vision_proj, view_embed, ctx_proprio, ctx_goal, ctx_pos;
  int skill_query, skill_norm, skill_q, skill_k, skill_v, skill_o, skill_fc1, skill_fc2;
  int cond_c, cond_z, act_in, act_pos, time_fc1, time_fc2;
  int layer0, layer_stride, n_experts;
  int head_norm, head_out;

  // Within layer l: norm1 +0, attn q/k/v/o +2/+4/+6/+8, norm2 +10, then router fc1 +12 and
  // fc2 +14 and expert e's fc1 +16+4e and fc2 +18+4e, or the dense ffn fc1 +12 and fc2 +14.
  int layer(int l) const { return layer0 + l * layer_stride; }
  int expert_fc1(int l, int e) const { return layer(l) + 16 + 4 * e; }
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
  const models::ModelConfig& c;
  const TensorIndex& ix;
  const TensorRef* w;  // the weight table, tensor-list order
  KernelPath path;
  const PolicyOptions& opts;
  Buffers& b;
  Profiler* prof = nullptr;    // opts.profiler; every hook tests it before reading the clock
  int step = -1;               // the denoising step being run, -1 for the once-per-chunk part
  ThreadPool* pool = nullptr;  // null: everything on the calling thread

  const float* f32(int index) const { return w[index].f32(); }

  // y = x W^T + b for the Linear whose weight is tensor `index` (bias index + 1), through the
  // int8 or float32 kernel its storage asks for. accumulate adds into y.
  void linear(int index, const float* x, int rows, int x_stride, float* y, int y_stride,
              bool accumulate = false) const;

  // Forward pieces (exec_vision.cc, exec_forward.cc).
  void encode_images(const Observation& obs);                    // vision tokens into b.ctx
  void context_tokens(const float* proprio, const float* goal);  // rest of C, + ctx.pos
  void skill_predictor();                                        // z_hat, c, h_skill
  const float* z_hat() const;
  void step_embedding(int step);  // tau(s) into b.temb + 2D
  // Chunk-row gates of every layer into out.*; step is -1 when fixed for the chunk.
  void route_chunk(const float* row, int step);
  void layer(int l, int r0, int r1);  // rows [r0, r1) through layer l
  void head();                        // eps_hat into b.diff_eps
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
