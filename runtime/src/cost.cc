#include "smodp/runtime/cost.h"

#include <algorithm>
#include <vector>

#include "executor.h"
#include "smodp/models/tensors.h"

namespace smodp::runtime {
namespace {

uint64_t bytes_of(const TensorRef& t) {
  // The stored channels (padded to blocks of 16) and their scales (none for float32).
  return t.data_bytes + static_cast<uint64_t>(t.scale_count()) * 4;
}

// Weight bytes and MACs of one phase; each tensor's bytes are counted once per phase.
struct Phase {
  const TensorRef* w;
  uint64_t bytes = 0, macs = 0;
  void linear(int i, uint64_t rows) {
    bytes += bytes_of(w[i]) + bytes_of(w[i + 1]);
    macs += rows * static_cast<uint64_t>(w[i].shape[0]) * static_cast<uint64_t>(w[i].shape[1]);
  }
  void conv(int i, uint64_t out_side, uint64_t images) {
    bytes += bytes_of(w[i]) + bytes_of(w[i + 1]);
    macs += images * out_side * out_side * static_cast<uint64_t>(w[i].shape[0]) *
            static_cast<uint64_t>(w[i].shape[1]) * 9;
  }
  // Rows [r0, r1) of layer l: norms aside, attention projections, scores and weighted sums
  // over `cols` columns, the router on `routed` rows and `experts` experts over `expert_rows`
  // token-expert pairs (or the dense ffn).
  void layer(const models::ModelConfig& c, const exec::TensorIndex& ix, int l, uint64_t rows,
             uint64_t cols, uint64_t routed, uint64_t experts, uint64_t expert_rows) {
    const exec::LayerIndex& li = ix.layers[l];
    for (int t : {li.q, li.k, li.v, li.o}) linear(t, rows);
    macs += 2 * rows * cols * static_cast<uint64_t>(c.d_model);
    if (!c.has_moe()) {
      linear(li.ffn_fc1, rows);
      linear(li.ffn_fc2, rows);
      return;
    }
    if (routed) {
      linear(li.router_fc1, routed);
      linear(li.router_fc2, routed);
    }
    const uint64_t per = 2ull * c.d_model * c.expert_hidden;
    for (uint64_t e = 0; e < experts; ++e) {
      const int fc1 = li.expert_fc1[e], fc2 = li.expert_fc2[e];
      bytes += bytes_of(w[fc1]) + bytes_of(w[fc1 + 1]) + bytes_of(w[fc2]) + bytes_of(w[fc2 + 1]);
    }
    macs += expert_rows * per;
  }
};

ChunkCost cost_of(const models::ModelConfig& c, const TensorRef* w, bool dense) {
  exec::TensorIndex ix;
  if (!ix.build(c)) return {};
  const uint64_t Tc = c.context_tokens(), T = c.total_tokens(), H = c.horizon;
  const uint64_t E = c.has_moe() ? c.n_experts : 0, K = c.top_k;
  const uint64_t images = static_cast<uint64_t>(c.n_views) * c.n_frames;
  const bool cached = c.attention != models::AttentionMode::kFull;
  const bool noise = c.routing == models::RoutingMode::kNoise;
  const uint64_t step_experts = dense ? E : std::min<uint64_t>(E, K);
  const uint64_t ctx_experts = dense ? E : std::min<uint64_t>(E, Tc * K);

  Phase once{w}, step{w};
  uint64_t side = c.image_size / 2;
  once.conv(ix.stem, side, images);
  for (int s = 0; s < c.cnn_stages; ++s) {
    once.conv(ix.stages[s].conv1, side, images);
    once.conv(ix.stages[s].conv2, side, images);
    if (s + 1 < c.cnn_stages) {
      side /= 2;
      once.conv(ix.stages[s].down, side, images);
    }
  }
  once.linear(ix.vision_proj, static_cast<uint64_t>(c.vision_tokens()));
  once.linear(ix.ctx_proprio, 1);
  once.linear(ix.ctx_goal, 1);
  if (c.goal_film) {
    once.linear(ix.ctx_film, 1);
    once.macs += static_cast<uint64_t>(c.vision_tokens()) * c.d_model;
  }
  once.linear(ix.skill_q, 1);
  once.linear(ix.skill_k, Tc);
  once.linear(ix.skill_v, Tc);
  once.macs += 2 * Tc * static_cast<uint64_t>(c.d_model);
  once.linear(ix.skill_o, 1);
  once.linear(ix.skill_fc1, 1);
  once.linear(ix.skill_fc2, 1);
  once.linear(ix.cond_c, 1);
  once.linear(ix.cond_z, 1);
  if (c.routing == models::RoutingMode::kSkill)
    for (int l = 0; l < c.n_layers; ++l) {
      once.linear(ix.layers[l].router_fc1, 1);
      once.linear(ix.layers[l].router_fc2, 1);
    }

  step.linear(ix.time_fc1, 1);
  step.linear(ix.time_fc2, 1);
  step.linear(ix.act_in, H);
  step.linear(ix.head_out, H);
  for (int l = 0; l < c.n_layers; ++l) {
    if (noise) {
      step.linear(ix.layers[l].router_fc1, 1);
      step.linear(ix.layers[l].router_fc2, 1);
    }
    if (cached) {
      const uint64_t cols = c.attention == models::AttentionMode::kBlock ? Tc : (Tc + 1) / 2;
      once.layer(c, ix, l, Tc, cols, Tc, ctx_experts, (dense ? E : K) * Tc);
      step.layer(c, ix, l, H, T, 0, step_experts, (dense ? E : K) * H);
    } else {
      step.layer(c, ix, l, T, T, Tc, dense ? E : std::min<uint64_t>(E, ctx_experts + K),
                 (dense ? E : K) * T);
    }
  }
  ChunkCost out;
  out.context_bytes = once.bytes;
  out.step_bytes = step.bytes;
  out.weight_bytes = once.bytes + step.bytes * static_cast<uint64_t>(c.infer_steps);
  out.macs = once.macs + step.macs * static_cast<uint64_t>(c.infer_steps);
  return out;
}

}  // namespace

ChunkCost chunk_cost(const PolicyWeights& weights, bool dense_experts) {
  if (!weights.tensors || weights.tensor_count != models::tensor_count(weights.config))
    return ChunkCost{};
  return cost_of(weights.config, weights.tensors, dense_experts);
}

ChunkCost chunk_cost(const ModelView& view, bool dense_experts) {
  const int n = view.tensor_count();
  if (n != models::tensor_count(view.config())) return ChunkCost{};
  std::vector<TensorRef> refs(static_cast<size_t>(n));  // a setup-time helper, may allocate
  for (int i = 0; i < n; ++i) refs[i] = view.tensor(i);
  return cost_of(view.config(), refs.data(), dense_experts);
}

}  // namespace smodp::runtime
