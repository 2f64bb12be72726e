#include "loader_config.h"

#include <cstring>

namespace smodp::runtime::detail {

Status read_config(const fb::Config* in, models::ModelConfig* out) {
  if (!in) return Status::Error(ErrorCode::kCorruptModel, "the model has no config table");
  models::ModelConfig c;
  if (!in->name())
    return Status::Error(ErrorCode::kCorruptModel, "config: the name field is missing");
  if (in->name()->size() >= static_cast<uint32_t>(models::kNameLen))
    return Status::Error(ErrorCode::kCorruptModel, "config: name is %u bytes, at most %d",
                         in->name()->size(), models::kNameLen - 1);
  std::memset(c.name, 0, sizeof(c.name));
  std::memcpy(c.name, in->name()->data(), in->name()->size());
  c.d_model = in->d_model();
  c.n_layers = in->n_layers();
  c.n_heads = in->n_heads();
  c.n_experts = in->n_experts();
  c.top_k = in->top_k();
  c.expert_hidden = in->expert_hidden();
  c.router_hidden = in->router_hidden();
  c.router_temperature = in->router_temperature();
  c.renormalize_gates = in->renormalize_gates();
  // Enum values are range-checked by validate(); the casts keep the raw byte.
  c.attention = static_cast<models::AttentionMode>(in->attention());
  c.routing = static_cast<models::RoutingMode>(in->routing());
  c.horizon = in->horizon();
  c.action_dim = in->action_dim();
  c.proprio_dim = in->proprio_dim();
  c.n_exec = in->n_exec();
  c.n_views = in->n_views();
  c.n_frames = in->n_frames();
  c.image_size = in->image_size();
  c.tokens_per_view = in->tokens_per_view();
  c.pool_cells = in->pool_cells();
  c.goal_film = in->goal_film();
  const auto* ch = in->cnn_channels();
  if (!ch || ch->size() == 0 || ch->size() > static_cast<uint32_t>(models::kMaxCnnStages))
    return Status::Error(ErrorCode::kCorruptModel,
                         "config: cnn_channels has %u entries, need 1..%d", ch ? ch->size() : 0u,
                         models::kMaxCnnStages);
  c.cnn_stages = static_cast<int>(ch->size());
  for (int i = 0; i < models::kMaxCnnStages; ++i)
    c.cnn_channels[i] = i < c.cnn_stages ? ch->Get(static_cast<uint32_t>(i)) : 0;
  c.gn_groups = in->gn_groups();
  c.text_dim = in->text_dim();
  c.skill_hidden = in->skill_hidden();
  c.train_steps = in->train_steps();
  c.infer_steps = in->infer_steps();
  c.schedule = static_cast<models::NoiseSchedule>(in->schedule());
  c.lambda_lb = in->lambda_lb();
  c.lambda_inter = in->lambda_inter();
  c.lambda_intra = in->lambda_intra();
  c.contrastive_temperature = in->contrastive_temperature();
  c.keep_ratio = in->keep_ratio();
  c.intra_layers_mask = in->intra_layers_mask();
  c.load_balance = static_cast<models::LoadBalance>(in->load_balance());
  c.prediction = static_cast<models::Prediction>(in->prediction());

  // validate() checks relations, not magnitudes; a damaged file can hold sizes whose int
  // products (tokens, dense width) overflow in the tensor list. Bound them first.
  constexpr int64_t kMaxDim = int64_t{1} << 24;
  const int64_t dims[] = {c.d_model,      c.n_layers,        c.n_heads,       c.n_experts,
                          c.top_k,        c.expert_hidden,   c.router_hidden, c.horizon,
                          c.action_dim,   c.proprio_dim,     c.n_views,       c.n_frames,
                          c.image_size,   c.tokens_per_view, c.gn_groups,     c.text_dim,
                          c.skill_hidden, c.train_steps,     c.infer_steps,   c.n_exec,
                          c.pool_cells};
  for (int64_t d : dims)
    if (d > kMaxDim)
      return Status::Error(ErrorCode::kCorruptModel, "config: a size is %lld, above the limit %lld",
                           static_cast<long long>(d), static_cast<long long>(kMaxDim));
  for (int i = 0; i < c.cnn_stages; ++i)
    if (c.cnn_channels[i] > kMaxDim)
      return Status::Error(ErrorCode::kCorruptModel, "config: cnn_channels[%d] is %d", i,
                           c.cnn_channels[i]);
  const int64_t tokens = int64_t{c.n_views} * c.n_frames * c.tokens_per_view + 2 + c.horizon;
  const int64_t dense = int64_t{c.top_k} * c.expert_hidden;
  if (tokens > kMaxDim || dense > kMaxDim)
    return Status::Error(ErrorCode::kCorruptModel,
                         "config: %lld tokens and dense width %lld, above the limit %lld",
                         static_cast<long long>(tokens), static_cast<long long>(dense),
                         static_cast<long long>(kMaxDim));
  char err[200];
  if (!models::validate(c, err, sizeof(err)))
    return Status::Error(ErrorCode::kCorruptModel, "stored config is invalid: %s", err);
  *out = c;
  return Status::Ok();
}

Status check_plan(const fb::MemoryPlan* stored, const models::ModelConfig& cfg,
                  MemoryPlan* expected) {
  if (!stored) return Status::Error(ErrorCode::kCorruptModel, "the model has no memory plan");
  Status s = plan_memory(cfg, expected);
  if (!s.ok()) return s;
  const char* fix = "re-convert the checkpoint with this SDK's `smodp convert`";
  if (stored->planner_version() != expected->planner_version)
    return Status::Error(ErrorCode::kUnsupportedModel,
                         "memory plan from planner version %u, this runtime has %u; %s",
                         stored->planner_version(), expected->planner_version, fix);
  if (stored->alignment() != expected->alignment)
    return Status::Error(ErrorCode::kUnsupportedModel,
                         "memory plan alignment %u, this runtime uses %u; %s", stored->alignment(),
                         expected->alignment, fix);
  if (stored->arena_bytes() != expected->arena_bytes)
    return Status::Error(ErrorCode::kUnsupportedModel,
                         "memory plan arena_bytes %llu, this runtime plans %llu; %s",
                         static_cast<unsigned long long>(stored->arena_bytes()),
                         static_cast<unsigned long long>(expected->arena_bytes), fix);
  const auto* bufs = stored->buffers();
  const uint32_t n = bufs ? bufs->size() : 0;
  if (n != static_cast<uint32_t>(expected->count))
    return Status::Error(ErrorCode::kUnsupportedModel,
                         "memory plan has %u buffers, this runtime plans %d; %s", n,
                         expected->count, fix);
  for (uint32_t i = 0; i < n; ++i) {
    const fb::PlanBuffer* b = bufs->Get(i);
    const PlanBuffer& e = expected->buffers[i];
    const char* name = b->name() ? b->name()->c_str() : "";
    if (std::strcmp(name, e.name) != 0 || b->offset() != e.offset || b->size() != e.size)
      return Status::Error(ErrorCode::kUnsupportedModel,
                           "memory plan buffer %u is '%.40s' at %llu (%llu bytes), this runtime "
                           "plans '%s' at %llu (%llu bytes); %s",
                           i, name, static_cast<unsigned long long>(b->offset()),
                           static_cast<unsigned long long>(b->size()), e.name,
                           static_cast<unsigned long long>(e.offset),
                           static_cast<unsigned long long>(e.size), fix);
  }
  return Status::Ok();
}

}  // namespace smodp::runtime::detail
