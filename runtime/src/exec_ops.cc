// The executor's small ops and the linear dispatch onto the kernels.
#include <cmath>
#include <cstdio>
#include <cstring>

#include "exec_simd.h"
#include "executor.h"
#include "kernels/kernels.h"
#include "smodp/models/tensors.h"

namespace smodp::runtime::exec {

namespace {

// If `name` is "<prefix><n>.<rest>", sets *n and returns rest, else null.
const char* after_number(const char* name, const char* prefix, int* n) {
  const size_t len = std::strlen(prefix);
  if (std::strncmp(name, prefix, len) != 0) return nullptr;
  const char* p = name + len;
  if (*p < '0' || *p > '9') return nullptr;
  int v = 0;
  for (; *p >= '0' && *p <= '9'; ++p) v = v * 10 + (*p - '0');
  if (*p != '.') return nullptr;
  *n = v;
  return p + 1;
}

// Copies `name` without a trailing ".weight" or ".bias" into `out`; returns which one it was
// (1 weight, 2 bias, 0 neither: an embedding or a statistic is addressed by its full name).
int strip_role(const char* name, char* out, size_t cap) {
  std::snprintf(out, cap, "%s", name);
  const size_t n = std::strlen(out);
  if (n > 7 && std::strcmp(out + n - 7, ".weight") == 0) {
    out[n - 7] = '\0';
    return 1;
  }
  if (n > 5 && std::strcmp(out + n - 5, ".bias") == 0) {
    out[n - 5] = '\0';
    return 2;
  }
  return 0;
}

struct Named {
  const char* name;
  int TensorIndex::*slot;
};

constexpr Named kModelTensors[] = {
    {"norm.image_mean", &TensorIndex::image_mean},
    {"norm.image_std", &TensorIndex::image_std},
    {"norm.proprio_mean", &TensorIndex::proprio_mean},
    {"norm.proprio_std", &TensorIndex::proprio_std},
    {"norm.action_min", &TensorIndex::action_min},
    {"norm.action_max", &TensorIndex::action_max},
    {"vision.stem", &TensorIndex::stem},
    {"vision.stem_norm", &TensorIndex::stem_norm},
    {"vision.proj", &TensorIndex::vision_proj},
    {"vision.view_embed", &TensorIndex::view_embed},
    {"ctx.proprio", &TensorIndex::ctx_proprio},
    {"ctx.goal", &TensorIndex::ctx_goal},
    {"ctx.pos", &TensorIndex::ctx_pos},
    {"skill.query", &TensorIndex::skill_query},
    {"skill.norm", &TensorIndex::skill_norm},
    {"skill.attn.q", &TensorIndex::skill_q},
    {"skill.attn.k", &TensorIndex::skill_k},
    {"skill.attn.v", &TensorIndex::skill_v},
    {"skill.attn.o", &TensorIndex::skill_o},
    {"skill.ffn.fc1", &TensorIndex::skill_fc1},
    {"skill.ffn.fc2", &TensorIndex::skill_fc2},
    {"cond.c", &TensorIndex::cond_c},
    {"cond.z", &TensorIndex::cond_z},
    {"act.in", &TensorIndex::act_in},
    {"act.pos", &TensorIndex::act_pos},
    {"time.fc1", &TensorIndex::time_fc1},
    {"time.fc2", &TensorIndex::time_fc2},
    {"head.norm", &TensorIndex::head_norm},
    {"head.out", &TensorIndex::head_out},
};

struct NamedStage {
  const char* name;
  int StageIndex::*slot;
};
constexpr NamedStage kStageTensors[] = {
    {"conv1", &StageIndex::conv1}, {"norm1", &StageIndex::norm1},
    {"conv2", &StageIndex::conv2}, {"norm2", &StageIndex::norm2},
    {"down", &StageIndex::down},   {"down_norm", &StageIndex::down_norm},
};

struct NamedLayer {
  const char* name;
  int LayerIndex::*slot;
};
constexpr NamedLayer kLayerTensors[] = {
    {"norm1", &LayerIndex::norm1},
    {"attn.q", &LayerIndex::q},
    {"attn.k", &LayerIndex::k},
    {"attn.v", &LayerIndex::v},
    {"attn.o", &LayerIndex::o},
    {"norm2", &LayerIndex::norm2},
    {"router.fc1", &LayerIndex::router_fc1},
    {"router.fc2", &LayerIndex::router_fc2},
    {"ffn.fc1", &LayerIndex::ffn_fc1},
    {"ffn.fc2", &LayerIndex::ffn_fc2},
};

// The slot `key` (a name without its .weight/.bias) names, or null for a tensor the executor
// does not address.
int* slot_of(TensorIndex& ix, const char* key) {
  for (const Named& m : kModelTensors)
    if (std::strcmp(key, m.name) == 0) return &(ix.*m.slot);
  if (std::strcmp(key, "ctx.film") == 0) return &ix.ctx_film;
  int n = 0;
  if (const char* rest = after_number(key, "vision.stages.", &n)) {
    if (n >= models::kMaxCnnStages) return nullptr;
    for (const NamedStage& m : kStageTensors)
      if (std::strcmp(rest, m.name) == 0) return &(ix.stages[n].*m.slot);
    return nullptr;
  }
  if (const char* rest = after_number(key, "layers.", &n)) {
    if (n >= models::kMaxLayers) return nullptr;
    LayerIndex& li = ix.layers[n];
    for (const NamedLayer& m : kLayerTensors)
      if (std::strcmp(rest, m.name) == 0) return &(li.*m.slot);
    int e = 0;
    if (const char* fc = after_number(rest, "experts.", &e)) {
      if (e >= models::kMaxExperts) return nullptr;
      if (std::strcmp(fc, "fc1") == 0) return &li.expert_fc1[e];
      if (std::strcmp(fc, "fc2") == 0) return &li.expert_fc2[e];
    }
  }
  return nullptr;
}

struct IndexBuilder {
  TensorIndex* ix;
  int index = 0;
  bool ok = true;
  char weight_key[models::kTensorNameLen] = "";  // the last weight's name without ".weight"

  void operator()(const models::TensorSpec& spec) {
    char key[models::kTensorNameLen];
    const int role = strip_role(spec.name, key, sizeof(key));
    if (role == 2) {
      // A bias must follow its own weight: the executor reads it at the weight's index + 1.
      ok = ok && std::strcmp(key, weight_key) == 0;
      weight_key[0] = '\0';
    } else {
      std::snprintf(weight_key, sizeof(weight_key), "%s", role == 1 ? key : "");
      if (int* slot = slot_of(*ix, key)) *slot = index;
    }
    ++index;
  }
};

}  // namespace

bool TensorIndex::build(const models::ModelConfig& cfg) {
  // -1 everywhere first, so a tensor the list lacks is caught below.
  std::memset(this, 0xff, sizeof(*this));
  IndexBuilder b{this};
  models::for_each_tensor(cfg, [&b](const models::TensorSpec& spec) { b(spec); });
  bool ok = b.ok;
  for (const Named& m : kModelTensors) ok = ok && this->*m.slot >= 0;
  ok = ok && (ctx_film >= 0) == cfg.goal_film;
  for (int s = 0; s < cfg.cnn_stages; ++s) {
    const StageIndex& st = stages[s];
    const bool last = s + 1 == cfg.cnn_stages;
    ok = ok && st.conv1 >= 0 && st.norm1 >= 0 && st.conv2 >= 0 && st.norm2 >= 0 &&
         (last || (st.down >= 0 && st.down_norm >= 0));
  }
  for (int l = 0; l < cfg.n_layers; ++l) {
    const LayerIndex& li = layers[l];
    ok = ok && li.norm1 >= 0 && li.q >= 0 && li.k >= 0 && li.v >= 0 && li.o >= 0 && li.norm2 >= 0;
    if (cfg.has_moe()) {
      ok = ok && li.router_fc1 >= 0 && li.router_fc2 >= 0;
      for (int e = 0; e < cfg.n_experts; ++e)
        ok = ok && li.expert_fc1[e] >= 0 && li.expert_fc2[e] >= 0;
    } else {
      ok = ok && li.ffn_fc1 >= 0 && li.ffn_fc2 >= 0;
    }
  }
  return ok;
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
  // int8 and int4 weights are stored in blocks of 16 output channels; a part starts on one.
  int o0, o1;
  split_range(j.out, part, parts, j.t->type == TensorType::kF32 ? 4 : 16, &o0, &o1);
  if (o0 >= o1) return;
  const float* bias = j.bias ? j.bias + o0 : nullptr;
  if (j.t->type == TensorType::kF32)
    kernels::linear_f32(j.path, j.x, j.rows, j.x_stride, j.t->f32() + static_cast<long>(o0) * j.in,
                        j.in, o1 - o0, bias, j.y + o0, j.y_stride, j.accumulate);
  else if (j.t->type == TensorType::kI4)
    // Scales are per (channel, group of 32 inputs), in the same blocks of 16 as the data.
    kernels::linear_i4(j.path, j.qa, j.sa, j.rows, j.qa_stride,
                       j.t->data + static_cast<long>(o0) * j.t->row_stride,
                       j.t->scales + static_cast<long>(o0) * models::i4_groups(j.in),
                       static_cast<int>(j.t->row_stride), j.in, o1 - o0, bias, j.y + o0, j.y_stride,
                       j.accumulate);
  else
    kernels::linear_i8(j.path, j.qa, j.sa, j.rows, j.qa_stride,
                       j.t->i8() + static_cast<long>(o0) * j.t->row_stride, j.t->scales + o0,
                       static_cast<int>(j.t->row_stride), j.in, o1 - o0, bias, j.y + o0, j.y_stride,
                       j.accumulate);
}

}  // namespace

void Exec::linear(int index, const float* x, int rows, int x_stride, float* y, int y_stride,
                  bool accumulate) const {
  const TensorRef& t = weights[index];
  const float* bias = bias_of(index);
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
  // int8 and int4 weights: quantise the activation rows per token (int8 in both cases), in
  // blocks of the plan's row count.
  const int max_rows = static_cast<int>(cfg.total_tokens() + 1);
  for (int r0 = 0; r0 < rows; r0 += max_rows) {
    const int n = rows - r0 < max_rows ? rows - r0 : max_rows;
    const float* xr = x + static_cast<long>(r0) * x_stride;
    kernels::quantize_rows_i8(xr, n, in, x_stride, bufs.qact, bufs.qact_stride, bufs.qscales);
    j.qa = bufs.qact;
    j.sa = bufs.qscales;
    j.qa_stride = bufs.qact_stride;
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
