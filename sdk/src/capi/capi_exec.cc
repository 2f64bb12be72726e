// The C API's limits and scheduler: thin handles over smodp::sdk::ActionLimits and
// ActionScheduler. Only *_create allocates; errors there go to smodp_last_error(NULL).
#include <cstring>
#include <memory>
#include <stdexcept>
#include <vector>

#include "capi_internal.h"
#include "smodp/sdk/action_limits.h"
#include "smodp/sdk/action_scheduler.h"
#include "smodp/smodp.h"

struct smodp_limits {
  std::unique_ptr<smodp::sdk::ActionLimits> impl;
};
struct smodp_scheduler {
  std::unique_ptr<smodp::sdk::ActionScheduler> impl;
};

namespace {

using smodp::capi::read_versioned;
using smodp::capi::write_versioned;

std::vector<float> copy_or_empty(const float* v, int n) {
  return v && n > 0 ? std::vector<float>(v, v + n) : std::vector<float>{};
}

smodp::sdk::HoldRule hold_rule(const float* value, const int* keep, int n_keep, int dim) {
  smodp::sdk::HoldRule h;
  h.value = copy_or_empty(value, dim);
  if (keep && n_keep > 0) h.keep_last.assign(keep, keep + n_keep);
  return h;
}

smodp_status fail_create(const char* what, const std::string& msg) {
  smodp::capi::thread_error() = std::string(what) + ": " + msg;
  return SMODP_ERR_INVALID_ARGUMENT;
}

}  // namespace

extern "C" {

void smodp_limits_options_init(smodp_limits_options* o) {
  if (!o) return;
  std::memset(o, 0, sizeof(*o));
  o->struct_size = sizeof(*o);
}

void smodp_limits_stats_init(smodp_limits_stats* s) {
  if (!s) return;
  std::memset(s, 0, sizeof(*s));
  s->struct_size = sizeof(*s);
}

smodp_status smodp_limits_create(const smodp_limits_options* options, smodp_limits** out) {
  smodp::capi::thread_error().clear();
  if (!out) return fail_create("smodp_limits_create", "null out");
  *out = nullptr;
  smodp_limits_options o;
  smodp_limits_options_init(&o);
  if (!options || !read_versioned(options, &o))
    return fail_create("smodp_limits_create", "null options or bad struct_size");
  smodp::sdk::LimitsOptions lo;
  lo.action_dim = o.action_dim;
  lo.min = copy_or_empty(o.min, o.action_dim);
  lo.max = copy_or_empty(o.max, o.action_dim);
  lo.max_step = copy_or_empty(o.max_step, o.action_dim);
  lo.hold = hold_rule(o.hold_value, o.hold_keep_last, o.n_hold_keep_last, o.action_dim);
  if (std::string e = smodp::sdk::validate(lo); !e.empty())
    return fail_create("smodp_limits_create", e);
  auto* l = new (std::nothrow) smodp_limits;
  if (!l) return fail_create("smodp_limits_create", "out of memory");
  l->impl = std::make_unique<smodp::sdk::ActionLimits>(lo);
  *out = l;
  return SMODP_OK;
}

smodp_status smodp_limits_apply(smodp_limits* l, const float* in, float* out, int* result) {
  if (!l || !in || !out) return SMODP_ERR_INVALID_ARGUMENT;
  const auto r = l->impl->apply(in, out);
  if (result) *result = static_cast<int>(r);
  return SMODP_OK;
}

smodp_status smodp_limits_reset(smodp_limits* l, const float* current) {
  if (!l) return SMODP_ERR_INVALID_ARGUMENT;
  l->impl->reset(current);
  return SMODP_OK;
}

smodp_status smodp_limits_get_stats(const smodp_limits* l, smodp_limits_stats* out) {
  if (!l || !out) return SMODP_ERR_INVALID_ARGUMENT;
  const auto& s = l->impl->stats();
  smodp_limits_stats full;
  smodp_limits_stats_init(&full);
  full.actions = s.actions;
  full.clipped = s.clipped;
  full.clipped_bounds = s.clipped_bounds;
  full.clipped_rate = s.clipped_rate;
  full.nonfinite = s.nonfinite;
  full.holds = s.holds;
  return write_versioned(full, out) ? SMODP_OK : SMODP_ERR_INVALID_ARGUMENT;
}

void smodp_limits_destroy(smodp_limits* l) {
  delete l;
}

void smodp_scheduler_options_init(smodp_scheduler_options* o) {
  if (!o) return;
  std::memset(o, 0, sizeof(*o));
  o->struct_size = sizeof(*o);
  const smodp::sdk::SchedulerOptions d;
  o->dt = d.dt;
  o->latency_aware = d.latency_aware;
  o->merge = static_cast<int>(d.merge);
  o->ensemble_k = d.ensemble_k;
  o->blend_steps = d.blend_steps;
}

void smodp_scheduler_stats_init(smodp_scheduler_stats* s) {
  if (!s) return;
  std::memset(s, 0, sizeof(*s));
  s->struct_size = sizeof(*s);
}

smodp_status smodp_scheduler_create(const smodp_scheduler_options* options, smodp_scheduler** out) {
  smodp::capi::thread_error().clear();
  if (!out) return fail_create("smodp_scheduler_create", "null out");
  *out = nullptr;
  smodp_scheduler_options o;
  smodp_scheduler_options_init(&o);
  if (!options || !read_versioned(options, &o))
    return fail_create("smodp_scheduler_create", "null options or bad struct_size");
  if (o.merge < SMODP_MERGE_REPLACE || o.merge > SMODP_MERGE_BLEND)
    return fail_create("smodp_scheduler_create", "merge must be a smodp_merge value");
  smodp::sdk::SchedulerOptions so;
  so.action_dim = o.action_dim;
  so.max_horizon = o.max_horizon;
  so.dt = o.dt;
  so.threshold_actions = o.threshold_actions;
  so.threshold_seconds = o.threshold_seconds;
  so.latency_aware = o.latency_aware != 0;
  so.request_timeout = o.request_timeout;
  so.merge = static_cast<smodp::sdk::MergePolicy>(o.merge);
  so.ensemble_k = o.ensemble_k;
  so.blend_steps = o.blend_steps;
  so.hold = hold_rule(o.hold_value, o.hold_keep_last, o.n_hold_keep_last, o.action_dim);
  if (std::string e = smodp::sdk::validate(so); !e.empty())
    return fail_create("smodp_scheduler_create", e);
  auto* s = new (std::nothrow) smodp_scheduler;
  if (!s) return fail_create("smodp_scheduler_create", "out of memory");
  s->impl = std::make_unique<smodp::sdk::ActionScheduler>(so);
  *out = s;
  return SMODP_OK;
}

smodp_status smodp_scheduler_reset(smodp_scheduler* s, int64_t now_ns) {
  if (!s) return SMODP_ERR_INVALID_ARGUMENT;
  s->impl->reset(now_ns);
  return SMODP_OK;
}

smodp_status smodp_scheduler_should_request(smodp_scheduler* s, int64_t now_ns, int* out) {
  if (!s || !out) return SMODP_ERR_INVALID_ARGUMENT;
  *out = s->impl->should_request(now_ns) ? 1 : 0;
  return SMODP_OK;
}

smodp_status smodp_scheduler_on_request(smodp_scheduler* s, int64_t stamp_ns) {
  if (!s) return SMODP_ERR_INVALID_ARGUMENT;
  s->impl->on_request(stamp_ns);
  return SMODP_OK;
}

smodp_status smodp_scheduler_add_chunk(smodp_scheduler* s, const float* actions, int horizon,
                                       int64_t stamp_ns, int64_t now_ns, int* result) {
  if (!s || !actions || horizon <= 0) return SMODP_ERR_INVALID_ARGUMENT;
  const auto r = s->impl->add_chunk(actions, horizon, stamp_ns, now_ns);
  if (result) *result = static_cast<int>(r);
  return SMODP_OK;
}

smodp_status smodp_scheduler_tick(smodp_scheduler* s, int64_t now_ns, float* out, int* held) {
  if (!s || !out) return SMODP_ERR_INVALID_ARGUMENT;
  const auto r = s->impl->tick(now_ns, out);
  if (held) *held = r == smodp::sdk::TickResult::kHold ? 1 : 0;
  return SMODP_OK;
}

smodp_status smodp_scheduler_get_stats(const smodp_scheduler* s, smodp_scheduler_stats* out) {
  if (!s || !out) return SMODP_ERR_INVALID_ARGUMENT;
  const auto& st = s->impl->stats();
  smodp_scheduler_stats full;
  smodp_scheduler_stats_init(&full);
  full.ticks = st.ticks;
  full.holds = st.holds;
  full.requests = st.requests;
  full.request_timeouts = st.request_timeouts;
  full.chunks = st.chunks;
  full.stale_chunks = st.stale_chunks;
  full.rejected_chunks = st.rejected_chunks;
  full.stale_actions = st.stale_actions;
  full.latency_ms_last = st.latency_ms_last;
  full.latency_ms_smoothed = st.latency_ms_smoothed;
  return write_versioned(full, out) ? SMODP_OK : SMODP_ERR_INVALID_ARGUMENT;
}

void smodp_scheduler_destroy(smodp_scheduler* s) {
  delete s;
}

}  // extern "C"
