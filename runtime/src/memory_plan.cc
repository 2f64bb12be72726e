#include "smodp/runtime/memory_plan.h"

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "exec_simd.h"
#include "smodp/models/tensors.h"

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
  const uint64_t E = c.n_experts, H = c.horizon, A = c.action_dim, L = c.n_layers;
  const uint64_t K = c.top_k, U = c.text_dim;
  const uint64_t F = std::max<uint64_t>(c.expert_hidden, c.has_moe() ? 0 : c.dense_hidden());
  const uint64_t S = c.image_size;
  // The largest feature map of the vision encoder: stage i runs at S / 2^(i+1).
  uint64_t fmap = 0;
  for (int i = 0; i < c.cnn_stages; ++i) {
    const uint64_t side = S >> (i + 1);
    fmap = std::max<uint64_t>(fmap, static_cast<uint64_t>(c.cnn_channels[i]) * side * side);
  }
  // The widest input of any linear, padded like the int8 weight rows (zeros past `in`).
  uint64_t widest = std::max<uint64_t>(
      {D, F, static_cast<uint64_t>(c.skill_hidden), U, static_cast<uint64_t>(c.router_hidden),
       static_cast<uint64_t>(c.vision_token_width()), static_cast<uint64_t>(c.proprio_dim), A});
  widest = (widest + 63) / 64 * 64;
  const uint64_t rows = T + 1;  // every token plus the router's chunk row

  // The weight table: one 128-byte slot per tensor so the plan does not depend on the
  // platform's pointer size.
  p.add("weights.refs", static_cast<uint64_t>(models::tensor_count(c)) * 128);
  // Vision: the normalised image, three feature maps of the largest stage, the pooled cells.
  p.floats("vision.image", 3 * S * S);
  p.floats("vision.fmap_a", fmap);
  p.floats("vision.fmap_b", fmap);
  p.floats("vision.fmap_c", fmap);
  p.floats("vision.cells", static_cast<uint64_t>(c.vision_cells()) * c.cnn_out_channels());
  // Convolution scratch: the zero-padded input in the kernel's layout and its flat output.
  uint64_t conv_pad = 0, conv_flat = 0;
  exec::conv_scratch_floats(c, &conv_pad, &conv_flat);
  p.floats("vision.pad", conv_pad);
  p.floats("vision.flat", conv_flat);
  // Context tokens C and the skill predictor.
  p.floats("ctx.tokens", Tc * D);
  p.floats("skill.norm", Tc * D);
  p.floats("skill.kv", 2 * Tc * D);
  p.floats("skill.vec", 4 * D + c.skill_hidden + U);
  // Conditioning c, h_skill and the step embedding (sinusoid, hidden, tau).
  p.floats("cond.vec", 2 * D);
  p.floats("diff.temb", 3 * D);
  // tau(s) of every inference timestep, computed once when the policy is created.
  p.floats("diff.tau", static_cast<uint64_t>(c.infer_steps) * D);
  // Transformer activations for the whole sequence.
  p.floats("seq.h", T * D);
  p.floats("seq.x", T * D);
  p.floats("seq.y", T * D);
  p.floats("seq.q", T * D);
  p.floats("seq.k", T * D);
  p.floats("seq.v", T * D);
  p.floats("seq.attn", T * D);
  p.floats("seq.scores", T);
  // Per-layer keys and values of every row; with block or causal attention the context rows
  // are written once per chunk and reused by every denoising step.
  p.floats("cache.kv", L * 2 * T * D);
  // Router and dispatch.
  p.floats("router.hidden", rows * c.router_hidden);
  p.floats("router.logits", rows * E);
  p.floats("router.gates", T * E);
  p.add("router.tokens", E * T * 4);
  p.floats("expert.in", T * D);
  p.floats("expert.hidden", T * F);
  p.floats("expert.out", T * D);
  p.add("quant.act", rows * widest);
  p.floats("quant.scales", rows);
  // Diffusion: the sample, the model output, the schedule and the timesteps.
  p.floats("diff.x", H * A);
  p.floats("diff.eps", H * A);
  p.add("diff.abar", static_cast<uint64_t>(c.train_steps) * 8);
  p.add("diff.steps", static_cast<uint64_t>(c.infer_steps) * 4);
  // What act() returns: the de-normalised chunk, the chunk's experts and gates per layer,
  // and the chunk row's routing logits per layer.
  p.floats("out.actions", H * A);
  p.add("out.experts", L * K * 4);
  p.floats("out.gates", L * K);
  p.floats("out.logits", L * E);
  if (!p.finish())
    return Status::Error(ErrorCode::kInternal, "plan_memory: more than %d buffers",
                         kMaxPlanBuffers);
  return Status::Ok();
}

}  // namespace smodp::runtime
