#include "smodp/runtime/memory_plan.h"

#include <algorithm>
#include <cstdio>
#include <cstring>

namespace smodp::runtime {
namespace {

class Planner {
 public:
  explicit Planner(MemoryPlan* p) : p_(p) { p_->count = 0; }

  void add(const char* name, uint64_t bytes) {
    if (p_->count >= kMaxPlanBuffers) {
      overflow_ = true;
      return;
    }
    PlanBuffer& b = p_->buffers[p_->count++];
    std::snprintf(b.name, sizeof(b.name), "%s", name);
    b.offset = offset_;
    b.size = bytes;
    offset_ += (bytes + kArenaAlignment - 1) / kArenaAlignment * kArenaAlignment;
  }
  void floats(const char* name, uint64_t n) { add(name, n * 4); }

  bool finish() {
    p_->arena_bytes = offset_;
    return !overflow_;
  }

 private:
  MemoryPlan* p_;
  uint64_t offset_ = 0;
  bool overflow_ = false;
};

}  // namespace

const PlanBuffer* MemoryPlan::find(const char* name) const {
  for (int i = 0; i < count; ++i)
    if (std::strcmp(buffers[i].name, name) == 0) return &buffers[i];
  return nullptr;
}

Status plan_memory(const models::ModelConfig& c, MemoryPlan* out) {
  if (!out) return Status::Error(ErrorCode::kInvalidArgument, "plan_memory: null output");
  char err[160];
  if (!models::validate(c, err, sizeof(err)))
    return Status::Error(ErrorCode::kInvalidArgument, "%s", err);
  *out = MemoryPlan();
  Planner p(out);
  const uint64_t D = c.d_model, T = c.total_tokens(), Tc = c.context_tokens();
  const uint64_t E = c.n_experts, H = c.horizon, A = c.action_dim;
  const uint64_t hidden = c.has_moe() ? static_cast<uint64_t>(c.expert_hidden)
                                      : static_cast<uint64_t>(c.dense_hidden());
  const uint64_t S = c.image_size;
  const uint64_t maxc = *std::max_element(c.cnn_channels, c.cnn_channels + c.cnn_stages);
  const uint64_t fmap = maxc * (S / 2) * (S / 2);

  // Vision: the normalised image and three feature maps of the largest stage.
  p.floats("vision.image", 3 * S * S);
  p.floats("vision.fmap_a", fmap);
  p.floats("vision.fmap_b", fmap);
  p.floats("vision.fmap_c", fmap);
  // Context and skill predictor.
  p.floats("ctx.tokens", Tc * D);
  p.floats("skill.norm", Tc * D);
  p.floats("skill.kv", 2 * Tc * D);
  p.floats("skill.vec", 4 * D + c.skill_hidden + 2 * c.text_dim);
  // Transformer activations for the whole sequence.
  p.floats("seq.h", T * D);
  p.floats("seq.x", T * D);
  p.floats("seq.y", T * D);
  p.floats("seq.q", T * D);
  p.floats("seq.k", T * D);
  p.floats("seq.v", T * D);
  p.floats("seq.attn", T * D);
  p.floats("seq.scores", T * T);
  p.floats("seq.moe", T * D);
  // Per-layer keys and values of the context rows, reused by every denoising step.
  p.floats("cache.ctx_kv", static_cast<uint64_t>(c.n_layers) * 2 * Tc * D);
  p.floats("cache.ctx_h", static_cast<uint64_t>(c.n_layers) * Tc * D);
  // Router and dispatch.
  p.floats("router.hidden", (Tc + 1) * c.router_hidden);
  p.floats("router.logits", static_cast<uint64_t>(c.n_layers) * (Tc + 1) * E);
  p.floats("router.gates", T * E);
  p.add("router.tokens", E * T * 4);
  p.floats("expert.in", T * D);
  p.floats("expert.hidden", T * hidden);
  p.add("quant.act", T * std::max<uint64_t>(D, hidden) + 64);
  p.floats("quant.scales", T);
  // Diffusion.
  p.floats("diff.x", H * A);
  p.floats("diff.eps", H * A);
  p.floats("diff.temb", 3 * D);
  if (!p.finish())
    return Status::Error(ErrorCode::kInternal, "plan_memory: more than %d buffers",
                         kMaxPlanBuffers);
  return Status::Ok();
}

}  // namespace smodp::runtime
