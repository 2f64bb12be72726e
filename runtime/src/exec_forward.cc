// The skill predictor, the step embedding, the transformer layers with sparse MoE dispatch,
// and the output head (docs/model.md §4-§8).
#include <cmath>
#include <cstring>

#include "exec_simd.h"
#include "executor.h"
#include "smodp/models/diffusion.h"

namespace smodp::runtime::exec {
namespace {

// One query row against key/value rows [0, ncols), per head (exec_simd.h).
void attend_row(const float* q, const float* K, const float* V, int ncols, int dim, int heads,
                float* scores, float* out) {
  attend(q, K, V, ncols, dim, heads, scores, out);
}

// Columns row `r` may attend to form a prefix [0, n) under every mask of §7.
int visible_columns(models::AttentionMode m, int r, int t_ctx, int t_all) {
  switch (m) {
    case models::AttentionMode::kBlock:
      return r < t_ctx ? t_ctx : t_all;
    case models::AttentionMode::kCausal:
      return r + 1;
    case models::AttentionMode::kFull:
      break;
  }
  return t_all;
}

// Bytes a Linear reads: its weight (int8 rows with their scales, or float32) and its bias.
uint64_t linear_bytes(const TensorRef* w, int index) {
  const TensorRef& t = w[index];
  uint64_t n = t.data_bytes + w[index + 1].data_bytes;
  if (t.type == TensorType::kI8) n += static_cast<uint64_t>(t.shape[0]) * sizeof(float);
  return n;
}

}  // namespace

void Exec::skill_predictor() {
  const int Tc = c.context_tokens(), D = c.d_model, SH = c.skill_hidden, U = c.text_dim;
  layer_norm(b.ctx, Tc, D, f32(ix.skill_norm), f32(ix.skill_norm + 1), b.skill_norm);
  float* K = b.skill_kv;
  float* V = K + static_cast<long>(Tc) * D;
  linear(ix.skill_k, b.skill_norm, Tc, D, K, D);
  linear(ix.skill_v, b.skill_norm, Tc, D, V, D);
  float* Q = b.skill_vec;
  float* O = Q + D;
  float* a = Q + 2 * D;
  float* hid = Q + 4 * D;
  float* z = hid + SH;
  linear(ix.skill_q, f32(ix.skill_query), 1, D, Q, D);
  attend_row(Q, K, V, Tc, D, c.n_heads, b.scores, O);
  linear(ix.skill_o, O, 1, D, a, D);
  linear(ix.skill_fc1, a, 1, D, hid, SH);
  gelu_inplace(hid, SH);
  linear(ix.skill_fc2, hid, 1, SH, z, U);
  linear(ix.cond_c, z, 1, U, b.cond, D);
  linear(ix.cond_z, z, 1, U, b.cond + D, D);
}

const float* Exec::z_hat() const {
  return b.skill_vec + 4 * c.d_model + c.skill_hidden;
}

void Exec::step_embedding(int step) {
  const int D = c.d_model;
  models::step_sinusoid(step, D, b.temb);
  linear(ix.time_fc1, b.temb, 1, D, b.temb + D, D);
  gelu_inplace(b.temb + D, D);
  linear(ix.time_fc2, b.temb + D, 1, D, b.temb + 2 * D, D);
}

void Exec::route_chunk(const float* row, int step) {
  const int E = c.n_experts, K = c.top_k, RH = c.router_hidden, D = c.d_model;
  for (int l = 0; l < c.n_layers; ++l) {
    const uint64_t t0 = prof ? Profiler::now() : 0;
    const int base = ix.layer(l);
    float* logits = b.out_logits + l * E;
    linear(base + 12, row, 1, D, b.router_hidden, RH);
    gelu_inplace(b.router_hidden, RH);
    linear(base + 14, b.router_hidden, 1, RH, logits, E);
    top_k_gates(logits, E, K, c.router_temperature, c.renormalize_gates, b.out_experts + l * K,
                b.out_gates + l * K, nullptr);
    if (opts.trace && opts.trace->on_routing)
      opts.trace->on_routing(opts.trace->user, step, l, logits, E, b.out_experts + l * K,
                             b.out_gates + l * K, K);
    if (prof) lap(prof, ProfOp::kRouter, step, l, 1, t0);
  }
}

void Exec::layer(int l, int r0, int r1) {
  const int D = c.d_model, T = c.total_tokens(), Tc = c.context_tokens();
  const int n = r1 - r0, base = ix.layer(l);
  const long off = static_cast<long>(r0) * D;
  float* h = b.h + off;
  float* x = b.x + off;
  float* y = b.y + off;
  uint64_t t = prof ? Profiler::now() : 0;

  // Attention: Y = LN1(H + 1 c^T), X = H + Wo MHA(Y) + bo.
  for (int r = 0; r < n; ++r)
    for (int d = 0; d < D; ++d) y[r * D + d] = h[r * D + d] + b.cond[d];
  layer_norm(y, n, D, f32(base), f32(base + 1), y);
  float* K = b.kv + static_cast<long>(2 * l) * T * D;
  float* V = K + static_cast<long>(T) * D;
  linear(base + 2, y, n, D, b.q + off, D);
  linear(base + 4, y, n, D, K + off, D);
  linear(base + 6, y, n, D, V + off, D);
  for (int r = r0; r < r1; ++r)
    attend_row(b.q + static_cast<long>(r) * D, K, V, visible_columns(c.attention, r, Tc, T), D,
               c.n_heads, b.scores, b.attn + static_cast<long>(r) * D);
  std::memcpy(x, h, sizeof(float) * n * D);
  linear(base + 8, b.attn + off, n, D, x, D, true);
  if (prof) t = lap(prof, ProfOp::kAttention, step, l, n, t);

  // MoE: H = X + sum_e G_e Expert_e(LN2(X)).
  layer_norm(x, n, D, f32(base + 10), f32(base + 11), y);
  std::memcpy(h, x, sizeof(float) * n * D);
  if (prof) t = lap(prof, ProfOp::kMoeNorm, step, l, n, t);
  if (!c.has_moe()) {
    const int F = c.dense_hidden();
    linear(base + 12, y, n, D, b.expert_hidden, F);
    gelu_inplace(b.expert_hidden, n * F);
    linear(base + 14, b.expert_hidden, n, F, h, D, true);
    if (prof) lap(prof, ProfOp::kDenseFfn, step, l, n, t);
    return;
  }
  const int E = c.n_experts, Kk = c.top_k, F = c.expert_hidden, RH = c.router_hidden;
  float* G = b.gates;  // n x E, row i is sequence row r0 + i
  int count[models::kMaxExperts] = {};
  auto assign = [&](int i, const int32_t* experts) {
    for (int j = 0; j < Kk; ++j) {
      const int e = experts[j];
      b.tokens[e * T + count[e]++] = i;
    }
  };
  // Context rows route on their own X; action rows take the chunk row's gates.
  const int nctx = r0 < Tc ? (r1 < Tc ? r1 : Tc) - r0 : 0;
  if (nctx > 0) {
    linear(base + 12, x, nctx, D, b.router_hidden, RH);
    gelu_inplace(b.router_hidden, nctx * RH);
    linear(base + 14, b.router_hidden, nctx, RH, b.router_logits, E);
    for (int i = 0; i < nctx; ++i) {
      int32_t chosen[models::kMaxExperts];
      float g[models::kMaxExperts];
      top_k_gates(b.router_logits + i * E, E, Kk, c.router_temperature, c.renormalize_gates, chosen,
                  g, G + i * E);
      assign(i, chosen);
    }
  }
  const int32_t* chunk_experts = b.out_experts + l * Kk;
  const float* chunk_gates = b.out_gates + l * Kk;
  for (int i = nctx; i < n; ++i) {
    float* gi = G + i * E;
    for (int e = 0; e < E; ++e) gi[e] = 0.0f;
    for (int j = 0; j < Kk; ++j) gi[chunk_experts[j]] = chunk_gates[j];
    assign(i, chunk_experts);
  }
  if (prof) t = lap(prof, ProfOp::kRouter, step, l, nctx, t);

  for (int e = 0; e < E; ++e) {
    const bool dense = opts.dense_experts;
    const int m = dense ? n : count[e];
    if (m == 0) continue;
    const int32_t* rows = b.tokens + e * T;
    for (int i = 0; i < m; ++i)
      std::memcpy(b.expert_in + static_cast<long>(i) * D,
                  y + static_cast<long>(dense ? i : rows[i]) * D, sizeof(float) * D);
    const int fc1 = ix.expert_fc1(l, e);
    linear(fc1, b.expert_in, m, D, b.expert_hidden, F);
    gelu_inplace(b.expert_hidden, m * F);
    linear(fc1 + 2, b.expert_hidden, m, F, b.expert_out, D);
    for (int i = 0; i < m; ++i) {
      const int row = dense ? i : rows[i];
      const float g = G[row * E + e];
      float* hr = h + static_cast<long>(row) * D;
      const float* o = b.expert_out + static_cast<long>(i) * D;
      for (int d = 0; d < D; ++d) hr[d] += g * o[d];
    }
    if (prof) {
      // Rows below nctx are context tokens (their indices are relative to r0).
      uint32_t ctx_routed = 0;
      for (int i = 0; i < count[e]; ++i) ctx_routed += rows[i] < nctx;
      const uint64_t t1 = Profiler::now();
      prof->record_expert(step, l, e, ctx_routed, static_cast<uint32_t>(count[e]) - ctx_routed,
                          static_cast<uint32_t>(m), linear_bytes(w, fc1) + linear_bytes(w, fc1 + 2),
                          t, t1);
      t = t1;
    }
  }
}

void Exec::head() {
  const int D = c.d_model, Tc = c.context_tokens(), H = c.horizon;
  const long off = static_cast<long>(Tc) * D;
  layer_norm(b.h + off, H, D, f32(ix.head_norm), f32(ix.head_norm + 1), b.y + off);
  linear(ix.head_out, b.y + off, H, D, b.diff_eps, c.action_dim);
}

}  // namespace smodp::runtime::exec
