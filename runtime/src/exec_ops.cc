// The executor's small ops and the linear dispatch onto the kernels.
#include <cmath>
#include <cstring>

#include "exec_simd.h"
#include "executor.h"
#include "kernels/kernels.h"

namespace smodp::runtime::exec {

TensorIndex::TensorIndex(const models::ModelConfig& c) {
  // Stages before the last carry a down-sampling conv and its norm (12 tensors), the last 8.
  int i = stage(c.cnn_stages - 1) + 8;
  vision_proj = i;
  view_embed = i + 2;
  ctx_proprio = i + 3;
  ctx_goal = i + 5;
  ctx_pos = i + 7;
  skill_query = i + 8;
  skill_norm = i + 9;
  skill_q = i + 11;
  skill_k = i + 13;
  skill_v = i + 15;
  skill_o = i + 17;
  skill_fc1 = i + 19;
  skill_fc2 = i + 21;
  cond_c = i + 23;
  cond_z = i + 25;
  act_in = i + 27;
  act_pos = i + 29;
  time_fc1 = i + 30;
  time_fc2 = i + 32;
  layer0 = i + 34;
  n_experts = c.has_moe() ? c.n_experts : 0;
  layer_stride = 16 + 4 * n_experts;
  head_norm = layer(c.n_layers);
  head_out = head_norm + 2;
}

namespace {

float* fptr(const MemoryPlan& plan, uint8_t* arena, const char* name, bool* ok) {
  const PlanBuffer* b = plan.find(name);
  if (!b) {
    *ok = false;
    return nullptr;
  }
  return reinterpret_cast<float*>(arena + b->offset);
}

}  // namespace

bool Buffers::bind(const MemoryPlan& plan, uint8_t* arena) {
  bool ok = true;
  auto f = [&](const char* name) { return fptr(plan, arena, name, &ok); };
  refs = reinterpret_cast<TensorRef*>(f("weights.refs"));
  image = f("vision.image");
  fmap_a = f("vision.fmap_a");
  fmap_b = f("vision.fmap_b");
  fmap_c = f("vision.fmap_c");
  cells = f("vision.cells");
  conv_pad = f("vision.pad");
  conv_flat = f("vision.flat");
  ctx = f("ctx.tokens");
  skill_norm = f("skill.norm");
  skill_kv = f("skill.kv");
  skill_vec = f("skill.vec");
  cond = f("cond.vec");
  temb = f("diff.temb");
  tau = f("diff.tau");
  h = f("seq.h");
  x = f("seq.x");
  y = f("seq.y");
  q = f("seq.q");
  attn = f("seq.attn");
  scores = f("seq.scores");
  kv = f("cache.kv");
  router_hidden = f("router.hidden");
  router_logits = f("router.logits");
  gates = f("router.gates");
  tokens = reinterpret_cast<int32_t*>(f("router.tokens"));
  expert_in = f("expert.in");
  expert_hidden = f("expert.hidden");
  expert_out = f("expert.out");
  qact = reinterpret_cast<int8_t*>(f("quant.act"));
  qscales = f("quant.scales");
  diff_x = f("diff.x");
  diff_eps = f("diff.eps");
  abar = reinterpret_cast<double*>(f("diff.abar"));
  steps = reinterpret_cast<int32_t*>(f("diff.steps"));
  out_actions = f("out.actions");
  out_experts = reinterpret_cast<int32_t*>(f("out.experts"));
  out_gates = f("out.gates");
  out_logits = f("out.logits");
  const PlanBuffer* qa = plan.find("quant.act");
  const PlanBuffer* qs = plan.find("quant.scales");
  // quant.act holds one row per quant.scales entry.
  qact_stride = qa && qs && qs->size >= 4 ? static_cast<int>(qa->size / (qs->size / 4)) : 0;
  return ok && qact_stride > 0 && qact_stride % 64 == 0;
}

namespace {

// Below this many multiply-accumulates a linear runs on the calling thread: handing half of it
// to a worker costs more than it saves. Per weight type, because an int8 multiply-accumulate is
// about 8x cheaper than a float32 one: both thresholds are about 10 us of one core's work. (At
// 32k MACs for both, the edge model's 1.3M-MAC int8 expert layers were split and its chunk was
// slower on 2 threads than on 1.) The split never changes a result, only who computes it.
constexpr long kParallelMacsF32 = 1L << 18;
constexpr long kParallelMacsI8 = 1L << 21;

struct LinearJob {
  KernelPath path;
  const TensorRef* t;
  const float* bias;
  const float* x;  // float32 weights
  int x_stride;
  const int8_t* qa;  // int8 weights: the quantised rows
  const float* sa;
  int qa_stride;
  int rows, in, out;
  float* y;
  int y_stride;
  bool accumulate;
};

void linear_part(void* ctx, int part, int parts) {
  const LinearJob& j = *static_cast<const LinearJob*>(ctx);
  // int8 weights are stored in blocks of 16 output channels, and a part starts on a block.
  int o0, o1;
  split_range(j.out, part, parts, j.t->type == TensorType::kF32 ? 4 : 16, &o0, &o1);
  if (o0 >= o1) return;
  const float* bias = j.bias ? j.bias + o0 : nullptr;
  if (j.t->type == TensorType::kF32)
    kernels::linear_f32(j.path, j.x, j.rows, j.x_stride, j.t->f32() + static_cast<long>(o0) * j.in,
                        j.in, o1 - o0, bias, j.y + o0, j.y_stride, j.accumulate);
  else
    kernels::linear_i8(j.path, j.qa, j.sa, j.rows, j.qa_stride,
                       j.t->i8() + static_cast<long>(o0) * j.t->row_stride, j.t->scales + o0,
                       static_cast<int>(j.t->row_stride), j.in, o1 - o0, bias, j.y + o0, j.y_stride,
                       j.accumulate);
}

}  // namespace

void Exec::linear(int index, const float* x, int rows, int x_stride, float* y, int y_stride,
                  bool accumulate) const {
  const TensorRef& t = w[index];
  const float* bias = w[index + 1].f32();
  const int out = static_cast<int>(t.shape[0]), in = static_cast<int>(t.shape[1]);
  LinearJob j{path, &t,   bias, x,   x_stride, nullptr,  nullptr,
              0,    rows, in,   out, y,        y_stride, accumulate};
  const long macs = static_cast<long>(rows) * in * out;
  const bool split =
      pool && out >= 8 && macs >= (t.type == TensorType::kF32 ? kParallelMacsF32 : kParallelMacsI8);
  if (t.type == TensorType::kF32) {
    if (split)
      pool->run(linear_part, &j);
    else
      linear_part(&j, 0, 1);
    return;
  }
  // int8 weights: quantise the activation rows per token, in blocks of the plan's row count.
  const int max_rows = static_cast<int>(c.total_tokens() + 1);
  for (int r0 = 0; r0 < rows; r0 += max_rows) {
    const int n = rows - r0 < max_rows ? rows - r0 : max_rows;
    const float* xr = x + static_cast<long>(r0) * x_stride;
    kernels::quantize_rows_i8(xr, n, in, x_stride, b.qact, b.qact_stride, b.qscales);
    j.qa = b.qact;
    j.sa = b.qscales;
    j.qa_stride = b.qact_stride;
    j.rows = n;
    j.y = y + static_cast<long>(r0) * y_stride;
    if (split)
      pool->run(linear_part, &j);
    else
      linear_part(&j, 0, 1);
  }
}

void gelu_inplace(float* x, int n) {
  gelu(x, n);
}

void softmax_inplace(float* x, int n) {
  float m = x[0];
  for (int i = 1; i < n; ++i) m = x[i] > m ? x[i] : m;
  float sum = 0.0f;
  for (int i = 0; i < n; ++i) {
    x[i] = std::exp(x[i] - m);
    sum += x[i];
  }
  const float inv = 1.0f / sum;
  for (int i = 0; i < n; ++i) x[i] *= inv;
}

void top_k_gates(const float* logits, int n_experts, int top_k, float temperature, bool renormalize,
                 int32_t* experts, float* gates, float* dense_gates) {
  float p[models::kMaxExperts];
  for (int e = 0; e < n_experts; ++e) p[e] = logits[e] / temperature;
  softmax_inplace(p, n_experts);
  bool taken[models::kMaxExperts] = {};
  for (int j = 0; j < top_k; ++j) {
    int best = -1;
    for (int e = 0; e < n_experts; ++e)  // strict '>' keeps the lower index on ties
      if (!taken[e] && (best < 0 || p[e] > p[best])) best = e;
    taken[best] = true;
  }
  float kept = 0.0f;
  int j = 0;
  for (int e = 0; e < n_experts; ++e)
    if (taken[e]) {
      experts[j] = e;
      gates[j] = p[e];
      kept += p[e];
      ++j;
    }
  if (renormalize && kept > 0.0f)
    for (int i = 0; i < top_k; ++i) gates[i] /= kept;
  if (dense_gates) {
    for (int e = 0; e < n_experts; ++e) dense_gates[e] = 0.0f;
    for (int i = 0; i < top_k; ++i) dense_gates[experts[i]] = gates[i];
  }
}

}  // namespace smodp::runtime::exec
