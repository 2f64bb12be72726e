#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <string>
#include <vector>

#include "capi_internal.h"
#include "smodp/runtime/model_file.h"
#include "smodp/sdk/policy_runner.h"
#include "smodp/smodp.h"
#if SMODP_HAVE_PREPROCESS
#include "smodp/sdk/preprocess.h"
#endif

using smodp::runtime::ErrorCode;

struct smodp_policy {
  std::unique_ptr<smodp::sdk::PolicyRunner> runner;
  std::string error;
  // Images resized to the model's size, kept between calls so steady-state acts reuse them.
  std::vector<std::vector<uint8_t>> resized;
  std::vector<const uint8_t*> ptrs;
#if SMODP_HAVE_PREPROCESS
  std::unique_ptr<smodp::sdk::Preprocessor> pre;
#endif
};

namespace {

thread_local std::string g_open_error;

using smodp::capi::read_versioned;
using smodp::capi::write_versioned;

smodp_status from_code(ErrorCode c) {
  switch (c) {
    case ErrorCode::kOk:
      return SMODP_OK;
    case ErrorCode::kInvalidArgument:
      return SMODP_ERR_INVALID_ARGUMENT;
    case ErrorCode::kCorruptModel:
      return SMODP_ERR_CORRUPT_MODEL;
    case ErrorCode::kChecksumMismatch:
      return SMODP_ERR_CHECKSUM;
    case ErrorCode::kUnsupportedModel:
      return SMODP_ERR_UNSUPPORTED_MODEL;
    case ErrorCode::kArenaTooSmall:
      return SMODP_ERR_ARENA_TOO_SMALL;
    case ErrorCode::kBadObservation:
      return SMODP_ERR_BAD_OBSERVATION;
    case ErrorCode::kUnknownTask:
      return SMODP_ERR_UNKNOWN_TASK;
    case ErrorCode::kInternal:
      return SMODP_ERR_INTERNAL;
    case ErrorCode::kIo:
      return SMODP_ERR_IO;
  }
  return SMODP_ERR_INTERNAL;
}

smodp_status fail(smodp_policy* p, smodp_status s, const std::string& msg) {
  p->error = msg;
  return s;
}

}  // namespace

std::string& smodp::capi::thread_error() {
  return g_open_error;
}

extern "C" {

const char* smodp_version(void) {
  return SMODP_VERSION_STRING;
}

void smodp_options_init(smodp_options* o) {
  if (!o) return;
  std::memset(o, 0, sizeof(*o));
  o->struct_size = sizeof(*o);
  o->kernel = "auto";
  o->fp32 = 0;
  o->verify_checksums = 1;
  o->threads = 1;
}

void smodp_model_info_init(smodp_model_info* info) {
  if (!info) return;
  std::memset(info, 0, sizeof(*info));
  info->struct_size = sizeof(*info);
}

void smodp_observation_init(smodp_observation* obs) {
  if (!obs) return;
  std::memset(obs, 0, sizeof(*obs));
  obs->struct_size = sizeof(*obs);
}

void smodp_act_info_init(smodp_act_info* info) {
  if (!info) return;
  std::memset(info, 0, sizeof(*info));
  info->struct_size = sizeof(*info);
  info->skill_index = -1;
}

smodp_status smodp_arena_bytes(const char* path, size_t* out_bytes) {
  g_open_error.clear();
  if (!path || !out_bytes) {
    g_open_error = "smodp_arena_bytes: null path or out_bytes";
    return SMODP_ERR_INVALID_ARGUMENT;
  }
  smodp::runtime::MappedFile file;
  smodp::runtime::Status s = smodp::runtime::MappedFile::open(path, &file);
  uint64_t bytes = 0;
  if (s.ok()) s = smodp::runtime::peek_arena_bytes(file.data(), file.size(), &bytes);
  if (!s.ok()) {
    g_open_error = std::string("smodp_arena_bytes: ") + path + ": " + s.message;
    return from_code(s.code);
  }
  *out_bytes = static_cast<size_t>(bytes);
  return SMODP_OK;
}

smodp_status smodp_open(const char* path, const smodp_options* options, smodp_policy** out) {
  g_open_error.clear();
  if (!out || !path) {
    g_open_error = "smodp_open: null path or out";
    return SMODP_ERR_INVALID_ARGUMENT;
  }
  *out = nullptr;
  smodp_options o;
  smodp_options_init(&o);
  if (options && !read_versioned(options, &o)) {
    g_open_error = "smodp_open: options.struct_size is not set (call smodp_options_init)";
    return SMODP_ERR_INVALID_ARGUMENT;
  }
  smodp::sdk::RunnerOptions ro;
  ro.policy.fp32 = o.fp32 != 0;
  ro.policy.threads = o.threads;
  ro.verify_checksums = o.verify_checksums != 0;
  ro.arena = o.arena;
  ro.arena_bytes = o.arena_bytes;
  if (o.kernel && !smodp::runtime::parse_kernel_path(o.kernel, &ro.policy.kernel)) {
    g_open_error = std::string("smodp_open: unknown kernel '") + o.kernel + "'";
    return SMODP_ERR_INVALID_ARGUMENT;
  }
  if (o.threads < 1) {
    g_open_error = "smodp_open: threads must be at least 1";
    return SMODP_ERR_INVALID_ARGUMENT;
  }
  smodp_policy* p = new (std::nothrow) smodp_policy;
  if (!p) {
    g_open_error = "smodp_open: out of memory";
    return SMODP_ERR_IO;
  }
  try {
    const smodp::runtime::Status s = smodp::sdk::PolicyRunner::load(path, ro, &p->runner);
    if (!s.ok()) {
      g_open_error = s.message;
      delete p;
      return from_code(s.code);
    }
    const auto& c = p->runner->config();
    const size_t n = static_cast<size_t>(c.n_views) * c.n_frames;
    p->resized.assign(n,
                      std::vector<uint8_t>(static_cast<size_t>(c.image_size) * c.image_size * 3));
    p->ptrs.resize(n);
#if SMODP_HAVE_PREPROCESS
    p->pre = std::make_unique<smodp::sdk::Preprocessor>(smodp::sdk::CameraOptions{c.image_size});
#endif
  } catch (const std::exception& e) {  // allocation failures only; nothing else throws here
    g_open_error = std::string("smodp_open: ") + e.what();
    delete p;
    return SMODP_ERR_IO;
  }
  *out = p;
  return SMODP_OK;
}

smodp_status smodp_info(const smodp_policy* p, smodp_model_info* info) {
  if (!p || !info) return SMODP_ERR_INVALID_ARGUMENT;
  const auto& c = p->runner->config();
  smodp_model_info full;
  smodp_model_info_init(&full);
  smodp_model_info* out = &full;
  out->horizon = c.horizon;
  out->action_dim = c.action_dim;
  out->n_exec = c.n_exec;
  out->n_views = c.n_views;
  out->n_frames = c.n_frames;
  out->image_size = c.image_size;
  out->proprio_dim = c.proprio_dim;
  out->text_dim = c.text_dim;
  out->n_layers = c.n_layers;
  out->n_experts = c.n_experts;
  out->top_k = c.top_k;
  out->task_count = p->runner->view().task_count();
  out->arena_bytes = p->runner->arena_bytes();
  return write_versioned(full, info) ? SMODP_OK : SMODP_ERR_INVALID_ARGUMENT;
}

smodp_status smodp_act(smodp_policy* p, const smodp_observation* observation, uint64_t seed,
                       float* out_actions, size_t out_len, smodp_act_info* out_info) {
  if (!p) return SMODP_ERR_INVALID_ARGUMENT;
  p->error.clear();
  const auto& c = p->runner->config();
  smodp_observation ob;
  smodp_observation_init(&ob);
  if (!observation) return fail(p, SMODP_ERR_INVALID_ARGUMENT, "smodp_act: null observation");
  if (!read_versioned(observation, &ob))
    return fail(p, SMODP_ERR_INVALID_ARGUMENT,
                "smodp_act: observation.struct_size is not set (call smodp_observation_init)");
  if (out_info && out_info->struct_size < sizeof(size_t))
    return fail(p, SMODP_ERR_INVALID_ARGUMENT,
                "smodp_act: out_info.struct_size is not set (call smodp_act_info_init)");
  const uint8_t* const* images = ob.images;
  const int n_images = ob.n_images;
  int width = ob.width, height = ob.height;
  const float* proprio = ob.proprio;
  const char* task = ob.task;
  if (!images || !proprio || !out_actions)
    return fail(p, SMODP_ERR_INVALID_ARGUMENT, "smodp_act: null images, proprio or out_actions");
  const size_t need = static_cast<size_t>(c.horizon) * c.action_dim;
  if (out_len < need)
    return fail(p, SMODP_ERR_BUFFER_TOO_SMALL,
                "smodp_act: out_actions holds " + std::to_string(out_len) + " floats, need " +
                    std::to_string(need));
  if (n_images != static_cast<int>(p->ptrs.size()))
    return fail(p, SMODP_ERR_BAD_OBSERVATION,
                "smodp_act: " + std::to_string(n_images) + " images, the model takes " +
                    std::to_string(p->ptrs.size()) + " (n_views * n_frames)");
  for (int i = 0; i < n_images; ++i)
    if (!images[i]) return fail(p, SMODP_ERR_INVALID_ARGUMENT, "smodp_act: a null image");
  if (width != c.image_size || height != c.image_size) {
#if SMODP_HAVE_PREPROCESS
    for (int i = 0; i < n_images; ++i) {
      smodp::sdk::FrameView fv;
      fv.data = images[i];
      fv.width = width;
      fv.height = height;
      fv.step = width * 3;
      fv.size = width > 0 && height > 0 ? static_cast<size_t>(width) * height * 3 : 0;
      fv.encoding = "rgb8";
      std::string why;
      if (!p->pre->run(fv, p->resized[i].data(), &why))
        return fail(p, SMODP_ERR_BAD_OBSERVATION,
                    "smodp_act: image " + std::to_string(i) + ": " + why);
      p->ptrs[i] = p->resized[i].data();
    }
    width = height = c.image_size;
#else
    return fail(p, SMODP_ERR_BAD_OBSERVATION,
                "smodp_act: images must be " + std::to_string(c.image_size) +
                    " px square (this build has no OpenCV resizing)");
#endif
  } else {
    for (int i = 0; i < n_images; ++i) p->ptrs[i] = images[i];
  }
  smodp::runtime::Goal goal;
  if (task) {
    const int idx = p->runner->find_task(task);
    if (idx < 0)
      return fail(p, SMODP_ERR_UNKNOWN_TASK, std::string("smodp_act: unknown task '") + task + "'");
    goal = smodp::runtime::Goal::task(idx);
  } else {
    if (!ob.embedding)
      return fail(p, SMODP_ERR_INVALID_ARGUMENT, "smodp_act: neither a task nor an embedding");
    goal = smodp::runtime::Goal::raw(ob.embedding, ob.embedding_dim);
  }
  smodp::runtime::Observation obs;
  obs.images = p->ptrs.data();
  obs.image_count = n_images;
  obs.image_width = width;
  obs.image_height = height;
  obs.proprio = proprio;
  obs.proprio_dim = ob.proprio_dim;
  smodp::runtime::ActResult r;
  const smodp::runtime::Status s = p->runner->act(obs, goal, seed, &r);
  if (!s.ok()) return fail(p, from_code(s.code), std::string("smodp_act: ") + s.message);
  std::memcpy(out_actions, r.actions, need * sizeof(float));
  if (out_info) {
    smodp_act_info full;
    smodp_act_info_init(&full);
    smodp_act_info* info = &full;
    info->horizon = r.horizon;
    info->action_dim = r.action_dim;
    info->skill_index = r.skill_index;
    info->skill_cosine = r.skill_cosine;
    if (r.skill_label) std::strncpy(info->skill_label, r.skill_label, SMODP_LABEL_LEN - 1);
    info->n_layers = r.n_layers;
    info->top_k = r.top_k;
    const int slots = r.n_layers * r.top_k;
    for (int i = 0; i < slots && i < SMODP_MAX_EXPERT_SLOTS; ++i) {
      info->experts[i] = r.experts ? r.experts[i] : -1;
      info->gates[i] = r.gates ? r.gates[i] : 0.0f;
    }
    write_versioned(full, out_info);
  }
  return SMODP_OK;
}

smodp_status smodp_reset(smodp_policy* p) {
  if (!p) return SMODP_ERR_INVALID_ARGUMENT;
  p->error.clear();
  p->runner->reset();
  return SMODP_OK;
}

const char* smodp_last_error(const smodp_policy* p) {
  return p ? p->error.c_str() : g_open_error.c_str();
}

const char* smodp_status_string(smodp_status s) {
  switch (s) {
    case SMODP_OK:
      return "ok";
    case SMODP_ERR_INVALID_ARGUMENT:
      return "invalid argument";
    case SMODP_ERR_CORRUPT_MODEL:
      return "corrupt model";
    case SMODP_ERR_CHECKSUM:
      return "checksum mismatch";
    case SMODP_ERR_UNSUPPORTED_MODEL:
      return "unsupported model";
    case SMODP_ERR_ARENA_TOO_SMALL:
      return "arena too small";
    case SMODP_ERR_BAD_OBSERVATION:
      return "bad observation";
    case SMODP_ERR_UNKNOWN_TASK:
      return "unknown task";
    case SMODP_ERR_INTERNAL:
      return "internal error";
    case SMODP_ERR_IO:
      return "i/o error";
    case SMODP_ERR_BUFFER_TOO_SMALL:
      return "buffer too small";
  }
  return "unknown status";
}

void smodp_close(smodp_policy* p) {
  delete p;
}

}  // extern "C"
