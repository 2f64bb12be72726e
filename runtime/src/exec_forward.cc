// The skill predictor and conditioning, the step embedding, the action tokens, the transformer
// layers with sparse MoE dispatch, and the output head (docs/model.md §4-§8).
#include <cmath>
#include <cstring>

#include "exec_simd.h"
#include "executor.h"
#include "smodp/models/diffusion.h"

namespace smodp::runtime::exec {
namespace {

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

// Bytes a Linear reads: its weight (int8 or int4 with their scales, or float32) and its bias.
uint64_t linear_bytes(const TensorRef* weights, int index) {
  const TensorRef& t = weights[index];
  return t.data_bytes + weights[index + 1].data_bytes + t.scale_count() * sizeof(float);
}

}  // namespace

void Exec::skill_predictor() {
  const int Tc = cfg.context_tokens(), D = cfg.d_model, SH = cfg.skill_hidden, U = cfg.text_dim;
  layer_norm(bufs.ctx, Tc, D, f32(tensors.skill_norm), bias_of(tensors.skill_norm),
             bufs.skill_norm);
  float* K = bufs.skill_kv;
  float* V = K + static_cast<long>(Tc) * D;
  linear(tensors.skill_k, bufs.skill_norm, Tc, D, K, D);
  linear(tensors.skill_v, bufs.skill_norm, Tc, D, V, D);
  // skill.vec holds, in order: the query, the attention output, a = Wo O + bo, fc1's output
  // and z_hat (z_hat() reads it there).
  float* Q = bufs.skill_vec;
  float* O = Q + D;
  float* a = Q + 2 * D;
  float* hid = Q + 4 * D;
  float* z = hid + SH;
  linear(tensors.skill_q, f32(tensors.skill_query), 1, D, Q, D);
  attend(Q, K, V, Tc, D, cfg.n_heads, bufs.scores, O);
  linear(tensors.skill_o, O, 1, D, a, D);
  linear(tensors.skill_fc1, a, 1, D, hid, SH);
  gelu_inplace(hid, SH);
  linear(tensors.skill_fc2, hid, 1, SH, z, U);
}

void Exec::skill_conditioning() {
  const int D = cfg.d_model, U = cfg.text_dim;
  linear(tensors.cond_c, z_hat(), 1, U, bufs.cond, D);
  linear(tensors.cond_z, z_hat(), 1, U, bufs.cond + D, D);
}

const float* Exec::z_hat() const {
  return bufs.skill_vec + 4 * cfg.d_model + cfg.skill_hidden;
}

void Exec::step_embedding(int step) {
  const int D = cfg.d_model;
  models::step_sinusoid(step, D, bufs.temb);
  linear(tensors.time_fc1, bufs.temb, 1, D, bufs.temb + D, D);
  gelu_inplace(bufs.temb + D, D);
  linear(tensors.time_fc2, bufs.temb + D, 1, D, bufs.temb + 2 * D, D);
}

void Exec::route_chunk(const float* row, int step) {
  const int E = cfg.n_experts, K = cfg.top_k, RH = cfg.router_hidden, D = cfg.d_model;
  for (int l = 0; l < cfg.n_layers; ++l) {
    const uint64_t t0 = prof ? Profiler::now() : 0;
    const LayerIndex& li = tensors.layers[l];
    float* logits = bufs.out_logits + l * E;
    linear(li.router_fc1, row, 1, D, bufs.router_hidden, RH);
    gelu_inplace(bufs.router_hidden, RH);
    linear(li.router_fc2, bufs.router_hidden, 1, RH, logits, E);
    top_k_gates(logits, E, K, cfg.router_temperature, cfg.renormalize_gates,
                bufs.out_experts + l * K, bufs.out_gates + l * K, nullptr);
    if (opts.trace && opts.trace->on_routing)
      opts.trace->on_routing(opts.trace->user, step, l, logits, E, bufs.out_experts + l * K,
                             bufs.out_gates + l * K, K);
    if (prof) lap(prof, ProfOp::kRouter, step, l, 1, t0);
  }
}

void Exec::action_tokens(const float* tau) {
  const int D = cfg.d_model, H = cfg.horizon;
  const float* pos = f32(tensors.act_pos);
  float* act = bufs.h + static_cast<long>(cfg.context_tokens()) * D;
  linear(tensors.act_in, bufs.diff_x, H, cfg.action_dim, act, D);
  for (int r = 0; r < H; ++r)
    for (int d = 0; d < D; ++d) act[r * D + d] = act[r * D + d] + pos[r * D + d] + tau[d];
}

void Exec::layer(int l, int r0, int r1) {
  const uint64_t t = prof ? Profiler::now() : 0;
  moe_experts(l, r0, r1, layer_attention(l, r0, r1, t));
}

uint64_t Exec::layer_attention(int l, int r0, int r1, uint64_t t) {
  const int D = cfg.d_model, T = cfg.total_tokens(), Tc = cfg.context_tokens();
  const int n = r1 - r0;
  const LayerIndex& li = tensors.layers[l];
  const long off = static_cast<long>(r0) * D;
  const float* h = bufs.h + off;
  float* x = bufs.x + off;
  float* y = bufs.y + off;
  for (int r = 0; r < n; ++r)
    for (int d = 0; d < D; ++d) y[r * D + d] = h[r * D + d] + bufs.cond[d];
  layer_norm(y, n, D, f32(li.norm1), bias_of(li.norm1), y);
  // Layer l's keys and values of all T rows; rows below r0 were written by an earlier call.
  float* K = bufs.kv + static_cast<long>(2 * l) * T * D;
  float* V = K + static_cast<long>(T) * D;
  linear(li.q, y, n, D, bufs.q + off, D);
  linear(li.k, y, n, D, K + off, D);
  linear(li.v, y, n, D, V + off, D);
  for (int r = r0; r < r1; ++r)
    attend(bufs.q + static_cast<long>(r) * D, K, V, visible_columns(cfg.attention, r, Tc, T), D,
           cfg.n_heads, bufs.scores, bufs.attn + static_cast<long>(r) * D);
  std::memcpy(x, h, sizeof(float) * n * D);
  linear(li.o, bufs.attn + off, n, D, x, D, true);
  if (prof) t = lap(prof, ProfOp::kAttention, step, l, n, t);
  return t;
}

void Exec::moe_experts(int l, int r0, int r1, uint64_t t) {
  const int D = cfg.d_model, T = cfg.total_tokens(), Tc = cfg.context_tokens();
  const int n = r1 - r0;
  const LayerIndex& li = tensors.layers[l];
  const long off = static_cast<long>(r0) * D;
  float* h = bufs.h + off;
  const float* x = bufs.x + off;
  float* y = bufs.y + off;
  layer_norm(x, n, D, f32(li.norm2), bias_of(li.norm2), y);
  std::memcpy(h, x, sizeof(float) * n * D);
  if (prof) t = lap(prof, ProfOp::kMoeNorm, step, l, n, t);
  if (!cfg.has_moe()) {
    const int F = cfg.dense_hidden();
    linear(li.ffn_fc1, y, n, D, bufs.expert_hidden, F);
    gelu_inplace(bufs.expert_hidden, n * F);
    linear(li.ffn_fc2, bufs.expert_hidden, n, F, h, D, true);
    if (prof) lap(prof, ProfOp::kDenseFfn, step, l, n, t);
    return;
  }
  const int E = cfg.n_experts, Kk = cfg.top_k, F = cfg.expert_hidden, RH = cfg.router_hidden;
  float* G = bufs.gates;  // n x E, row i is sequence row r0 + i
  int count[models::kMaxExperts] = {};
  auto assign = [&](int i, const int32_t* experts) {
    for (int j = 0; j < Kk; ++j) {
      const int e = experts[j];
      bufs.tokens[e * T + count[e]++] = i;
    }
  };
  // Context rows route on their own X; action rows take the chunk row's gates.
  const int nctx = r0 < Tc ? (r1 < Tc ? r1 : Tc) - r0 : 0;
  if (nctx > 0) {
    linear(li.router_fc1, x, nctx, D, bufs.router_hidden, RH);
    gelu_inplace(bufs.router_hidden, nctx * RH);
    linear(li.router_fc2, bufs.router_hidden, nctx, RH, bufs.router_logits, E);
    for (int i = 0; i < nctx; ++i) {
      int32_t chosen[models::kMaxExperts];
      float g[models::kMaxExperts];
      top_k_gates(bufs.router_logits + i * E, E, Kk, cfg.router_temperature, cfg.renormalize_gates,
                  chosen, g, G + i * E);
      assign(i, chosen);
    }
  }
  const int32_t* chunk_experts = bufs.out_experts + l * Kk;
  const float* chunk_gates = bufs.out_gates + l * Kk;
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
    const int32_t* rows = bufs.tokens + e * T;
    for (int i = 0; i < m; ++i)
      std::memcpy(bufs.expert_in + static_cast<long>(i) * D,
                  y + static_cast<long>(dense ? i : rows[i]) * D, sizeof(float) * D);
    const int fc1 = li.expert_fc1[e], fc2 = li.expert_fc2[e];
    linear(fc1, bufs.expert_in, m, D, bufs.expert_hidden, F);
    gelu_inplace(bufs.expert_hidden, m * F);
    linear(fc2, bufs.expert_hidden, m, F, bufs.expert_out, D);
    for (int i = 0; i < m; ++i) {
      const int row = dense ? i : rows[i];
      const float g = G[row * E + e];
      float* hr = h + static_cast<long>(row) * D;
      const float* o = bufs.expert_out + static_cast<long>(i) * D;
      for (int d = 0; d < D; ++d) hr[d] += g * o[d];
    }
    if (prof) {
      // Rows below nctx are context tokens (their indices are relative to r0).
      uint32_t ctx_routed = 0;
      for (int i = 0; i < count[e]; ++i) ctx_routed += rows[i] < nctx;
      const uint64_t t1 = Profiler::now();
      prof->record_expert(step, l, e, ctx_routed, static_cast<uint32_t>(count[e]) - ctx_routed,
                          static_cast<uint32_t>(m),
                          linear_bytes(weights, fc1) + linear_bytes(weights, fc2), t, t1);
      t = t1;
    }
  }
}

void Exec::head() {
  const int D = cfg.d_model, Tc = cfg.context_tokens(), H = cfg.horizon;
  const long off = static_cast<long>(Tc) * D;
  layer_norm(bufs.h + off, H, D, f32(tensors.head_norm), bias_of(tensors.head_norm), bufs.y + off);
  linear(tensors.head_out, bufs.y + off, H, D, bufs.diff_eps, cfg.action_dim);
}

}  // namespace smodp::runtime::exec
