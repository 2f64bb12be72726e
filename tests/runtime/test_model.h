// Test models for the runtime without a model file: every tensor of a config in memory, float32,
// int8 (quantised here, per output row) or int4 (per row and group of 32 inputs), exposed as
// runtime::PolicyWeights. Needs only the
// models core library, so it works in the runtime-only build.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "smodp/models/diffusion.h"
#include "smodp/models/int4_layout.h"
#include "smodp/models/int8_layout.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/memory_plan.h"
#include "smodp/runtime/policy.h"

namespace smodp::testing {

// kExpertsInt4: the experts' linear weights int4, everything else float32.
enum class Quant { kNone, kExperts, kAll, kExpertsInt4 };

struct AlignedFree {
  void operator()(void* p) const { std::free(p); }
};
using AlignedBytes = std::unique_ptr<uint8_t, AlignedFree>;

inline AlignedBytes aligned_bytes(size_t n) {
  void* p = std::aligned_alloc(64, (n + 63) / 64 * 64);
  std::memset(p, 0, (n + 63) / 64 * 64);
  return AlignedBytes(static_cast<uint8_t*>(p));
}

// Deterministic values in [-1, 1) from the models' counter-based generator.
inline float unit_value(uint64_t seed, uint64_t n) {
  return static_cast<float>(static_cast<double>(models::noise_word(seed, n) >> 11) * 0x1p-52 - 1.0);
}

// Values like the trainer's initialisation, with non-trivial statistics so normalisation and
// de-normalisation are exercised.
inline std::vector<float> init_values(const models::TensorSpec& s, uint64_t seed, int index) {
  std::vector<float> v(static_cast<size_t>(s.numel()));
  const uint64_t base = seed * 1000003ull + static_cast<uint64_t>(index) * 7919ull;
  int64_t fan_in = 1;
  if (s.role == models::TensorRole::kLinearWeight) fan_in = s.shape[1];
  if (s.role == models::TensorRole::kConvWeight) fan_in = s.shape[1] * 9;
  for (size_t i = 0; i < v.size(); ++i) {
    const float u = unit_value(base, i);
    switch (s.role) {
      case models::TensorRole::kLinearWeight:
      case models::TensorRole::kConvWeight:
        v[i] = u / std::sqrt(static_cast<float>(fan_in));
        break;
      case models::TensorRole::kBias:
        v[i] = 0.1f * u;
        break;
      case models::TensorRole::kNormWeight:
        v[i] = 1.0f + 0.1f * u;
        break;
      case models::TensorRole::kNormBias:
        v[i] = 0.05f * u;
        break;
      case models::TensorRole::kEmbedding:
        v[i] = 0.3f * u;
        break;
      case models::TensorRole::kStatistic:
        v[i] = 0.0f;
        break;
    }
  }
  if (s.role == models::TensorRole::kStatistic) {
    const std::string n = s.name;
    for (size_t i = 0; i < v.size(); ++i) {
      if (n == "norm.image_mean") v[i] = 0.45f + 0.02f * i;
      if (n == "norm.image_std") v[i] = 0.22f + 0.01f * i;
      if (n == "norm.proprio_mean") v[i] = 0.1f * i;
      if (n == "norm.proprio_std") v[i] = 0.5f + 0.1f * i;
      if (n == "norm.action_min") v[i] = -1.0f - 0.5f * i;
      if (n == "norm.action_max") v[i] = (i == 3) ? v[i] : 1.0f + 0.25f * i;
    }
    if (n == "norm.action_max") v[3] = -2.5f + 1e-5f;  // a constant dimension: centred only
  }
  return v;
}

class TestModel {
 public:
  using Values = std::function<std::vector<float>(const models::TensorSpec&, int index)>;

  TestModel(const models::ModelConfig& cfg, Quant quant, const Values& values) : cfg_(cfg) {
    int index = 0;
    models::for_each_tensor(cfg, [&](const models::TensorSpec& s) {
      add(s, values(s, index), quant);
      ++index;
    });
    for (int t = 0; t < 3; ++t) {
      std::vector<float> e(cfg.text_dim);
      for (int i = 0; i < cfg.text_dim; ++i) e[i] = unit_value(77 + t, i);
      task_emb_.push_back(e);
    }
    for (int k = 0; k < 4; ++k) {
      std::vector<float> e(cfg.text_dim);
      double n = 0;
      for (int i = 0; i < cfg.text_dim; ++i) n += (e[i] = unit_value(99 + k, i)) * e[i];
      for (float& x : e) x = static_cast<float>(x / std::sqrt(n));
      skill_emb_.push_back(e);
    }
    static const char* kTasks[] = {"pick", "place", "open"};
    static const char* kSkills[] = {"reach", "grasp", "lift", "release"};
    for (int t = 0; t < 3; ++t) tasks_.push_back({kTasks[t], kTasks[t], task_emb_[t].data()});
    for (int k = 0; k < 4; ++k) skills_.push_back({kSkills[k], skill_emb_[k].data()});
  }

  TestModel(const models::ModelConfig& cfg, Quant quant, uint64_t seed = 1)
      : TestModel(cfg, quant,
                  [seed](const models::TensorSpec& s, int i) { return init_values(s, seed, i); }) {}

  runtime::PolicyWeights weights(bool with_skills = true) const {
    runtime::PolicyWeights w;
    w.config = cfg_;
    w.tensors = refs_.data();
    w.tensor_count = static_cast<int>(refs_.size());
    w.tasks = tasks_.data();
    w.task_count = static_cast<int>(tasks_.size());
    w.skills = with_skills ? skills_.data() : nullptr;
    w.skill_count = with_skills ? static_cast<int>(skills_.size()) : 0;
    return w;
  }
  const models::ModelConfig& config() const { return cfg_; }
  uint64_t arena_bytes() const {
    runtime::MemoryPlan p;
    runtime::plan_memory(cfg_, &p);
    return p.arena_bytes;
  }
  std::vector<float>& floats(int index) { return f32_[index]; }

 private:
  void add(const models::TensorSpec& s, std::vector<float> v, Quant quant) {
    names_.push_back(std::make_unique<std::string>(s.name));
    runtime::TensorRef r{};
    r.name = names_.back()->c_str();
    r.rank = s.rank;
    for (int i = 0; i < 4; ++i) r.shape[i] = s.shape[i];
    const bool q =
        s.is_linear() && (quant == Quant::kAll || (quant == Quant::kExperts && s.is_expert()));
    if (s.is_linear() && s.is_expert() && quant == Quant::kExpertsInt4) {
      add_i4(s, &r, v);
    } else if (!q) {
      auto bytes = aligned_bytes(v.size() * 4);
      std::memcpy(bytes.get(), v.data(), v.size() * 4);
      r.type = runtime::TensorType::kF32;
      r.data = bytes.get();
      r.data_bytes = v.size() * 4;
      blobs_.push_back(std::move(bytes));
    } else {
      const int64_t out = s.shape[0], in = s.shape[1];
      const uint32_t stride = models::i8_row_stride(in);
      const size_t n = static_cast<size_t>(models::i8_data_bytes(out, stride));
      auto bytes = aligned_bytes(n);
      std::memset(bytes.get(), 0, n);
      scales_.push_back(std::vector<float>(out));
      auto& sc = scales_.back();
      auto* q = reinterpret_cast<int8_t*>(bytes.get());
      for (int64_t o = 0; o < out; ++o) {
        float mx = 0;
        for (int64_t i = 0; i < in; ++i) mx = std::fmax(mx, std::fabs(v[o * in + i]));
        sc[o] = mx > 0 ? mx / 127.0f : 1.0f;
        for (int64_t i = 0; i < in; ++i)
          q[models::i8_offset(o, i, stride)] =
              static_cast<int8_t>(std::nearbyint(v[o * in + i] / sc[o]));
      }
      r.type = runtime::TensorType::kI8;
      r.data = bytes.get();
      r.data_bytes = n;
      r.scales = sc.data();
      r.row_stride = stride;
      blobs_.push_back(std::move(bytes));
    }
    refs_.push_back(r);
    f32_.push_back(std::move(v));
  }

  // Per channel and group of 32 inputs: scale = max|w| / 7 (1 for a zero group).
  void add_i4(const models::TensorSpec& s, runtime::TensorRef* r, const std::vector<float>& v) {
    const int64_t out = s.shape[0], in = s.shape[1], groups = models::i4_groups(in);
    const uint32_t stride = models::i4_row_stride(in);
    const size_t n = static_cast<size_t>(models::i4_data_bytes(out, stride));
    auto bytes = aligned_bytes(n);
    scales_.push_back(std::vector<float>(models::i4_scale_count(out, in), 0.0f));
    auto& sc = scales_.back();
    for (int64_t o = 0; o < out; ++o)
      for (int64_t g = 0; g < groups; ++g) {
        float mx = 0;
        for (int64_t i = 32 * g; i < in && i < 32 * g + 32; ++i)
          mx = std::fmax(mx, std::fabs(v[o * in + i]));
        const float scale = mx > 0 ? mx / 7.0f : 1.0f;
        sc[models::i4_scale_index(o, g, groups)] = scale;
        for (int64_t i = 32 * g; i < in && i < 32 * g + 32; ++i)
          models::i4_store(bytes.get(), o, i, stride,
                           static_cast<int>(std::fmax(
                               -7.0f, std::fmin(7.0f, std::nearbyint(v[o * in + i] / scale)))));
      }
    r->type = runtime::TensorType::kI4;
    r->data = bytes.get();
    r->data_bytes = n;
    r->scales = sc.data();
    r->row_stride = stride;
    blobs_.push_back(std::move(bytes));
  }

  models::ModelConfig cfg_;
  std::vector<std::unique_ptr<std::string>> names_;
  std::vector<AlignedBytes> blobs_;
  std::vector<std::vector<float>> scales_;
  std::vector<std::vector<float>> f32_;
  std::vector<runtime::TensorRef> refs_;
  std::vector<std::vector<float>> task_emb_, skill_emb_;
  std::vector<runtime::TaskRef> tasks_;
  std::vector<runtime::SkillRef> skills_;
};

// A deterministic observation for a config.
struct TestObservation {
  std::vector<std::vector<uint8_t>> images;
  std::vector<const uint8_t*> ptrs;
  std::vector<float> proprio;

  TestObservation(const models::ModelConfig& c, uint64_t seed = 5) {
    const int n = c.n_views * c.n_frames;
    const size_t px = static_cast<size_t>(c.image_size) * c.image_size * 3;
    for (int i = 0; i < n; ++i) {
      std::vector<uint8_t> img(px);
      for (size_t k = 0; k < px; ++k)
        img[k] = static_cast<uint8_t>(models::noise_word(seed + i, k) & 0xff);
      images.push_back(std::move(img));
    }
    for (auto& im : images) ptrs.push_back(im.data());
    for (int i = 0; i < c.proprio_dim; ++i) proprio.push_back(unit_value(seed + 100, i));
  }

  runtime::Observation view(const models::ModelConfig& c) const {
    runtime::Observation o;
    o.images = ptrs.data();
    o.image_count = static_cast<int>(ptrs.size());
    o.image_width = o.image_height = c.image_size;
    o.proprio = proprio.data();
    o.proprio_dim = static_cast<int>(proprio.size());
    return o;
  }
};

// The tiny config without models_io (the JSON loader is not in the runtime-only build).
inline models::ModelConfig tiny_config() {
  models::ModelConfig c;
  std::snprintf(c.name, sizeof(c.name), "tiny");
  return c;  // ModelConfig's defaults are the tiny config
}

}  // namespace smodp::testing
