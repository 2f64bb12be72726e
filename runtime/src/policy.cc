// Policy: setup checks (everything act() relies on is verified here, once) and the chunk
// loop: context once, then the DDIM steps over the action rows.
#include "smodp/runtime/policy.h"

#include <cmath>
#include <cstring>

#include "executor.h"
#include "smodp/models/diffusion.h"
#include "smodp/models/int8_layout.h"
#include "smodp/models/normalize.h"
#include "smodp/models/tensors.h"

namespace smodp::runtime {
namespace {

constexpr int kMaxThreads = 64;
constexpr size_t kRefSlot = 128;  // bytes per weight-table entry (memory_plan.cc)
static_assert(sizeof(TensorRef) <= kRefSlot, "weight table slot too small");

bool all_finite(const float* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

Status check_arena(const models::ModelConfig& cfg, void* arena, size_t bytes, MemoryPlan* plan) {
  Status s = plan_memory(cfg, plan);
  if (!s.ok()) return s;
  if (!arena) return Status::Error(ErrorCode::kInvalidArgument, "arena is null");
  if (reinterpret_cast<uintptr_t>(arena) % kArenaAlignment != 0)
    return Status::Error(ErrorCode::kInvalidArgument, "arena is not %u-byte aligned",
                         kArenaAlignment);
  if (bytes < plan->arena_bytes)
    return Status::Error(ErrorCode::kArenaTooSmall, "arena has %zu bytes, the model needs %llu",
                         bytes, static_cast<unsigned long long>(plan->arena_bytes));
  return Status::Ok();
}

// Everything the executor assumes of a tensor: its place in the list, shape and storage.
struct RefCheck {
  const TensorRef* refs;
  int count;
  bool fp32;
  int index = 0;
  Status status;

  void operator()(const models::TensorSpec& spec) {
    if (status.ok()) status = check(spec);
    ++index;
  }

  Status check(const models::TensorSpec& spec) const {
    if (index >= count)
      return Status::Error(ErrorCode::kCorruptModel, "weights end before tensor '%s'", spec.name);
    const TensorRef& t = refs[index];
    if (!t.name || std::strcmp(t.name, spec.name) != 0)
      return Status::Error(ErrorCode::kCorruptModel, "tensor %d is '%s', expected '%s'", index,
                           t.name ? t.name : "(null)", spec.name);
    bool same = t.rank == spec.rank;
    for (int i = 0; same && i < spec.rank; ++i) same = t.shape[i] == spec.shape[i];
    if (!same) return Status::Error(ErrorCode::kCorruptModel, "tensor '%s': bad shape", spec.name);
    if (!t.data) return Status::Error(ErrorCode::kCorruptModel, "tensor '%s': no data", spec.name);
    if (t.type == TensorType::kF32) {
      if (t.data_bytes < static_cast<size_t>(spec.numel()) * 4 ||
          reinterpret_cast<uintptr_t>(t.data) % alignof(float) != 0)
        return Status::Error(ErrorCode::kCorruptModel, "tensor '%s': bad float32 data", spec.name);
      return Status::Ok();
    }
    if (!spec.is_linear() || !t.quantized())
      return Status::Error(ErrorCode::kUnsupportedModel,
                           "tensor '%s': only linear weights may be int8 or int4", spec.name);
    const char* kind = t.type == TensorType::kI8 ? "int8" : "int4";
    if (fp32)
      return Status::Error(ErrorCode::kUnsupportedModel,
                           "the float32 path needs every linear stored as float32 (convert with "
                           "--quantize none); tensor '%s' is %s",
                           spec.name, kind);
    const bool ok = t.type == TensorType::kI8
                        ? t.row_stride % 64 == 0 && t.row_stride >= spec.shape[1] &&
                              t.data_bytes >= models::i8_data_bytes(spec.shape[0], t.row_stride)
                        : t.row_stride == models::i4_row_stride(spec.shape[1]) &&
                              t.data_bytes >= models::i4_data_bytes(spec.shape[0], t.row_stride);
    if (!t.scales || !ok)
      return Status::Error(ErrorCode::kCorruptModel, "tensor '%s': bad %s layout", spec.name, kind);
    return Status::Ok();
  }
};

}  // namespace

Policy::Policy() = default;
Policy::~Policy() = default;

int Policy::threads() const {
  return pool_ ? pool_->size() : 1;
}

Status Policy::create(const ModelView& view, void* arena, size_t arena_bytes,
                      const PolicyOptions& opts, Policy* out) {
  if (!out) return Status::Error(ErrorCode::kInvalidArgument, "null policy");
  out->ready_ = false;
  MemoryPlan plan;
  Status s = check_arena(view.config(), arena, arena_bytes, &plan);
  if (!s.ok()) return s;
  const int n = view.tensor_count();
  const int want = models::tensor_count(view.config());
  if (n != want)
    return Status::Error(ErrorCode::kCorruptModel, "the model has %d tensors, its config %d", n,
                         want);
  // The view's refs go straight into the arena's weight table.
  const PlanBuffer* table = plan.find("weights.refs");
  if (!table || table->size < static_cast<uint64_t>(n) * kRefSlot)
    return Status::Error(ErrorCode::kInternal, "memory plan has no weight table");
  // Packed at sizeof(TensorRef); the plan's 128-byte slots only bound the table's size.
  TensorRef* slots = reinterpret_cast<TensorRef*>(static_cast<uint8_t*>(arena) + table->offset);
  for (int i = 0; i < n; ++i) slots[i] = view.tensor(i);
  PolicyWeights w;
  w.config = view.config();
  w.tensors = slots;
  w.tensor_count = n;
  w.task_count = view.task_count();
  w.skill_count = view.skill_count();
  out->view_ = &view;
  return out->init(w, arena, arena_bytes, opts);
}

Status Policy::create(const PolicyWeights& weights, void* arena, size_t arena_bytes,
                      const PolicyOptions& opts, Policy* out) {
  if (!out) return Status::Error(ErrorCode::kInvalidArgument, "null policy");
  out->ready_ = false;
  if (!weights.tensors) return Status::Error(ErrorCode::kInvalidArgument, "no weights");
  out->view_ = nullptr;
  return out->init(weights, arena, arena_bytes, opts);
}

Status Policy::init(const PolicyWeights& w, void* arena, size_t arena_bytes,
                    const PolicyOptions& o) {
  MemoryPlan plan;
  Status s = check_arena(w.config, arena, arena_bytes, &plan);
  if (!s.ok()) return s;
  const models::ModelConfig& c = w.config;
  RefCheck check{w.tensors, w.tensor_count, o.fp32, 0, Status::Ok()};
  models::for_each_tensor(c, [&check](const models::TensorSpec& spec) { check(spec); });
  if (!check.status.ok()) return check.status;
  if (check.index != w.tensor_count)
    return Status::Error(ErrorCode::kCorruptModel, "%d weights given, the config has %d",
                         w.tensor_count, check.index);
  if (o.kernel != KernelPath::kAuto && !kernel_path_supported(o.kernel))
    return Status::Error(ErrorCode::kInvalidArgument, "kernel path '%s' is not supported here",
                         to_string(o.kernel));
  if (w.task_count < 0 || w.skill_count < 0 || (w.task_count > 0 && !view_ && !w.tasks) ||
      (w.skill_count > 0 && !view_ && !w.skills))
    return Status::Error(ErrorCode::kInvalidArgument, "task or skill table missing");
  if (o.threads < 1 || o.threads > kMaxThreads)
    return Status::Error(ErrorCode::kInvalidArgument, "threads must be 1..%d, not %d", kMaxThreads,
                         o.threads);
  if (o.profiler) {
    // Its buffers are sized for one config's layers, experts and steps.
    const models::ModelConfig& pc = o.profiler->config();
    if (!o.profiler->ready() || pc.n_layers != c.n_layers || pc.n_experts != c.n_experts ||
        pc.infer_steps != c.infer_steps || pc.routing != c.routing)
      return Status::Error(ErrorCode::kInvalidArgument,
                           "the profiler is not initialised for this model's config");
  }

  uint8_t* a = static_cast<uint8_t*>(arena);
  exec::Buffers b;
  if (!b.bind(plan, a)) return Status::Error(ErrorCode::kInternal, "memory plan is incomplete");
  if (w.tensors != b.refs)
    for (int i = 0; i < w.tensor_count; ++i) b.refs[i] = w.tensors[i];
  models::alphas_cumprod(c, b.abar);
  int steps[models::kMaxTrainSteps];
  models::ddim_timesteps(c, steps);
  for (int i = 0; i < c.infer_steps; ++i) b.steps[i] = steps[i];
  if (!tensors_) tensors_.reset(new exec::TensorIndex);
  if (!tensors_->build(c))
    return Status::Error(ErrorCode::kInternal, "the tensor list lacks a tensor the executor reads");
  {
    // tau(s) depends only on the timestep, so the step MLP runs here rather than in act().
    exec::Exec e{c, *tensors_, b.refs, resolve_kernel_path(o.kernel), o, b};
    for (int i = 0; i < c.infer_steps; ++i) {
      e.step_embedding(steps[i]);
      std::memcpy(b.tau + static_cast<long>(i) * c.d_model, b.temb + 2 * c.d_model,
                  sizeof(float) * c.d_model);
    }
  }

  cfg_ = c;
  plan_ = plan;
  opts_ = o;
  path_ = resolve_kernel_path(o.kernel);
  arena_ = a;
  refs_ = b.refs;
  tasks_ = w.tasks;
  task_count_ = w.task_count;
  skills_ = w.skills;
  skill_count_ = w.skill_count;
  chunks_ = 0;
  if (!pool_ || pool_->size() != o.threads)
    pool_.reset(o.threads > 1 ? new exec::ThreadPool(o.threads) : nullptr);
  ready_ = true;
  reset();
  return Status::Ok();
}

void Policy::reset() {
  if (!ready_) return;
  exec::Buffers b;
  b.bind(plan_, arena_);
  const int H = cfg_.horizon, A = cfg_.action_dim, L = cfg_.n_layers, K = cfg_.top_k;
  std::memset(b.out_actions, 0, sizeof(float) * H * A);
  std::memset(b.out_experts, 0, sizeof(int32_t) * L * K);
  std::memset(b.out_gates, 0, sizeof(float) * L * K);
  std::memset(b.out_logits, 0, sizeof(float) * L * cfg_.n_experts);
  std::memset(b.diff_x, 0, sizeof(float) * H * A);
  chunks_ = 0;
}

Status Policy::act(const Observation& obs, const Goal& goal, uint64_t seed, ActResult* out) {
  if (!ready_) return Status::Error(ErrorCode::kInvalidArgument, "policy not created");
  if (!out) return Status::Error(ErrorCode::kInvalidArgument, "null result");
  const models::ModelConfig& c = cfg_;
  const int want_images = c.n_views * c.n_frames;
  if (!obs.images || obs.image_count != want_images)
    return Status::Error(ErrorCode::kBadObservation, "%d images given, the model needs %d",
                         obs.images ? obs.image_count : 0, want_images);
  if (obs.image_width != c.image_size || obs.image_height != c.image_size)
    return Status::Error(ErrorCode::kBadObservation, "images are %dx%d, the model needs %dx%d",
                         obs.image_width, obs.image_height, c.image_size, c.image_size);
  for (int i = 0; i < want_images; ++i)
    if (!obs.images[i]) return Status::Error(ErrorCode::kBadObservation, "image %d is null", i);
  if (!obs.proprio || obs.proprio_dim != c.proprio_dim)
    return Status::Error(ErrorCode::kBadObservation, "proprio has %d values, the model needs %d",
                         obs.proprio ? obs.proprio_dim : 0, c.proprio_dim);
  if (!all_finite(obs.proprio, c.proprio_dim))
    return Status::Error(ErrorCode::kBadObservation, "proprio has a NaN or Inf value");
  const float* g = nullptr;
  if (goal.embedding) {
    if (goal.embedding_dim != c.text_dim)
      return Status::Error(ErrorCode::kInvalidArgument,
                           "goal embedding has %d values, the model needs %d", goal.embedding_dim,
                           c.text_dim);
    if (!all_finite(goal.embedding, c.text_dim))
      return Status::Error(ErrorCode::kInvalidArgument, "goal embedding has a NaN or Inf value");
    g = goal.embedding;
  } else {
    if (goal.task_index < 0 || goal.task_index >= task_count_)
      return Status::Error(ErrorCode::kUnknownTask, "task index %d; the model has %d tasks",
                           goal.task_index, task_count_);
    g = view_ ? view_->task(goal.task_index).embedding : tasks_[goal.task_index].embedding;
  }

  exec::Buffers b;
  b.bind(plan_, arena_);
  exec::Exec e{c, *tensors_, refs_, path_, opts_, b};
  Profiler* prof = opts_.profiler;
  e.prof = prof;
  e.pool = pool_.get();
  if (e.pool) e.pool->begin();
  uint64_t t_chunk = 0, t = 0;
  if (prof) t_chunk = t = Profiler::now();
  const TraceSink* tr = opts_.trace;
  const int D = c.d_model, Tc = c.context_tokens(), T = c.total_tokens();
  const int H = c.horizon, A = c.action_dim;

  // Once per chunk: context tokens, the skill, the chunk's routing, the context rows.
  e.encode_images(obs);
  if (prof) t = exec::lap(prof, ProfOp::kVision, -1, -1, 0, t);
  e.context_tokens(obs.proprio, g);
  if (prof) t = exec::lap(prof, ProfOp::kContext, -1, -1, 0, t);
  e.skill_predictor();
  e.skill_conditioning();
  if (tr && tr->on_skill) tr->on_skill(tr->user, e.z_hat(), c.text_dim);
  if (prof) t = exec::lap(prof, ProfOp::kSkill, -1, -1, 0, t);
  if (c.routing == models::RoutingMode::kSkill) e.route_chunk(b.cond + D, -1);
  const bool cached = c.attention != models::AttentionMode::kFull;
  if (cached) {
    std::memcpy(b.h, b.ctx, sizeof(float) * Tc * D);
    for (int l = 0; l < c.n_layers; ++l) e.layer(l, 0, Tc);
  }

  // The DDIM loop over the action rows (all rows with full attention).
  if (prof) t = Profiler::now();
  models::initial_noise(seed, b.diff_x, H * A);
  if (tr && tr->on_noise) tr->on_noise(tr->user, b.diff_x, H, A);
  if (prof) exec::lap(prof, ProfOp::kSampler, -1, -1, 0, t);
  const int ratio = c.train_steps / c.infer_steps;
  for (int i = 0; i < c.infer_steps; ++i) {
    const int ts = b.steps[i];
    e.step = i;
    uint64_t t_step = 0;
    if (prof) t_step = t = Profiler::now();
    const float* tau = b.tau + static_cast<long>(i) * D;
    if (prof) t = exec::lap(prof, ProfOp::kStepEmbed, i, -1, 0, t);
    if (c.routing == models::RoutingMode::kNoise) e.route_chunk(tau, i);
    if (prof) t = Profiler::now();
    e.action_tokens(tau);
    if (!cached) std::memcpy(b.h, b.ctx, sizeof(float) * Tc * D);
    if (prof) exec::lap(prof, ProfOp::kActionIn, i, -1, static_cast<uint32_t>(H), t);
    for (int l = 0; l < c.n_layers; ++l) e.layer(l, cached ? Tc : 0, T);
    if (prof) t = Profiler::now();
    e.head();
    if (prof) t = exec::lap(prof, ProfOp::kHead, i, -1, static_cast<uint32_t>(H), t);
    const double ab_prev = ts - ratio >= 0 ? b.abar[ts - ratio] : 1.0;
    models::ddim_step(c.prediction, b.abar[ts], ab_prev, b.diff_eps, b.diff_x, H * A);
    if (tr && tr->on_step) tr->on_step(tr->user, i, ts, b.diff_eps, b.diff_x, H, A);
    if (prof) {
      t = exec::lap(prof, ProfOp::kSampler, i, -1, 0, t);
      prof->record(ProfOp::kStep, i, -1, -1, 0, t_step, t);
    }
  }
  if (e.pool) e.pool->end();
  if (prof) t = Profiler::now();

  const float* lo = e.f32(tensors_->action_min);
  const float* hi = e.f32(tensors_->action_max);
  for (int r = 0; r < H; ++r)
    for (int j = 0; j < A; ++j)
      b.out_actions[r * A + j] = models::denormalize_action(b.diff_x[r * A + j], lo[j], hi[j]);

  ActResult res;
  res.actions = b.out_actions;
  res.horizon = H;
  res.action_dim = A;
  res.z_hat = e.z_hat();
  res.text_dim = c.text_dim;
  double zn = 0.0;
  for (int i = 0; i < c.text_dim; ++i) zn += static_cast<double>(res.z_hat[i]) * res.z_hat[i];
  zn = std::sqrt(zn);
  double best = 0.0;
  for (int k = 0; k < skill_count_; ++k) {
    const SkillRef s = view_ ? view_->skill(k) : skills_[k];
    double dot = 0.0, sn = 0.0;
    for (int i = 0; i < c.text_dim; ++i) {
      dot += static_cast<double>(res.z_hat[i]) * s.embedding[i];
      sn += static_cast<double>(s.embedding[i]) * s.embedding[i];
    }
    const double cosv = dot / (std::fmax(zn, 1e-8) * std::fmax(std::sqrt(sn), 1e-8));
    if (res.skill_index < 0 || cosv > best) {
      best = cosv;
      res.skill_index = k;
      res.skill_label = s.label;
      res.skill_cosine = static_cast<float>(cosv);
    }
  }
  if (c.has_moe()) {
    res.experts = b.out_experts;
    res.gates = b.out_gates;
    res.top_k = c.top_k;
  }
  res.n_layers = c.n_layers;
  *out = res;
  ++chunks_;
  if (prof) {
    exec::lap(prof, ProfOp::kOutput, -1, -1, 0, t);
    prof->end_chunk(t_chunk);
  }
  return Status::Ok();
}

}  // namespace smodp::runtime
