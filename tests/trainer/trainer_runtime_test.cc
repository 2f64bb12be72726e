// The trainer's forward and the runtime's float32 forward compute the same denoiser: on the
// same weights and inputs, eps_hat at the first DDIM step and z_hat agree.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <vector>

#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/diffusion.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/memory_plan.h"
#include "smodp/runtime/policy.h"
#include "smodp/trainer/model.h"

namespace smodp {
namespace {

struct Capture {
  std::vector<float> noise, z_hat, eps0;
  int timestep0 = -1;
};

double rel_error(const std::vector<float>& a, const std::vector<float>& b) {
  double err = 0, scale = 1e-12;
  for (size_t i = 0; i < a.size(); ++i) {
    err = std::max(err, std::fabs(static_cast<double>(a[i]) - b[i]));
    scale = std::max(scale, std::fabs(static_cast<double>(b[i])));
  }
  return err / scale;
}

void check_mode(const char* attention, const char* routing) {
  auto cfg = models::load_config("tiny");
  models::parse_attention(attention, &cfg.attention);
  models::parse_routing(routing, &cfg.routing);
  auto ck = models::init_checkpoint(cfg, 11);
  // Non-neutral statistics, so both sides' normalisation is exercised.
  ck.at("norm.image_mean") = {0.4f, 0.5f, 0.45f};
  ck.at("norm.image_std") = {0.2f, 0.25f, 0.3f};
  for (auto& v : ck.at("norm.proprio_std")) v = 0.5f;
  for (auto& v : ck.at("norm.action_min")) v = -0.3f;

  std::vector<runtime::TensorRef> refs;
  models::for_each_tensor(cfg, [&](const models::TensorSpec& s) {
    runtime::TensorRef r{};
    const auto& v = ck.at(s.name);
    r.name = s.name;
    r.type = runtime::TensorType::kF32;
    r.rank = s.rank;
    for (int i = 0; i < 4; ++i) r.shape[i] = s.shape[i];
    r.data = reinterpret_cast<const uint8_t*>(v.data());
    r.data_bytes = v.size() * 4;
    refs.push_back(r);
  });
  // TensorRef holds the name pointer; keep the specs alive alongside.
  const auto specs = models::tensor_list(cfg);
  for (size_t i = 0; i < refs.size(); ++i) refs[i].name = specs[i].name;

  runtime::PolicyWeights w;
  w.config = cfg;
  w.tensors = refs.data();
  w.tensor_count = static_cast<int>(refs.size());
  runtime::MemoryPlan plan;
  ASSERT_TRUE(runtime::plan_memory(cfg, &plan).ok());
  void* arena = std::aligned_alloc(64, (plan.arena_bytes + 63) / 64 * 64);
  Capture cap;
  runtime::TraceSink sink;
  sink.user = &cap;
  sink.on_noise = [](void* u, const float* x, int h, int a) {
    static_cast<Capture*>(u)->noise.assign(x, x + h * a);
  };
  sink.on_skill = [](void* u, const float* z, int n) {
    static_cast<Capture*>(u)->z_hat.assign(z, z + n);
  };
  sink.on_step = [](void* u, int step, int timestep, const float* eps, const float*, int h, int a) {
    auto* c = static_cast<Capture*>(u);
    if (step == 0) c->eps0.assign(eps, eps + h * a), c->timestep0 = timestep;
  };
  runtime::PolicyOptions opts;
  opts.fp32 = true;
  opts.trace = &sink;
  runtime::Policy policy;
  const auto st = runtime::Policy::create(w, arena, plan.arena_bytes, opts, &policy);
  ASSERT_TRUE(st.ok()) << st.message;

  const int n_img = cfg.n_views * cfg.n_frames, S = cfg.image_size;
  std::vector<std::vector<uint8_t>> images(n_img, std::vector<uint8_t>(S * S * 3));
  std::vector<const uint8_t*> ptrs;
  uint64_t k = 1;
  for (auto& img : images) {
    for (auto& p : img) p = static_cast<uint8_t>(models::noise_word(7, k++) & 0xff);
    ptrs.push_back(img.data());
  }
  std::vector<float> proprio(cfg.proprio_dim), goal(cfg.text_dim);
  models::initial_noise(21, proprio.data(), cfg.proprio_dim);
  models::initial_noise(22, goal.data(), cfg.text_dim);
  runtime::Observation obs;
  obs.images = ptrs.data();
  obs.image_count = n_img;
  obs.image_width = obs.image_height = S;
  obs.proprio = proprio.data();
  obs.proprio_dim = cfg.proprio_dim;
  runtime::ActResult res;
  const auto as = policy.act(obs, runtime::Goal::raw(goal.data(), cfg.text_dim), 5, &res);
  ASSERT_TRUE(as.ok()) << as.message;
  std::free(arena);
  ASSERT_EQ(cap.timestep0, (cfg.infer_steps - 1) * (cfg.train_steps / cfg.infer_steps));

  // The same x_t on the trainer's side: x0 = 0 and eps = x_S / sqrt(1 - abar_t).
  std::vector<double> ab(cfg.train_steps);
  models::alphas_cumprod(cfg, ab.data());
  trainer::Batch b;
  b.size = 1;
  for (const auto& img : images) b.images.insert(b.images.end(), img.begin(), img.end());
  b.proprio = proprio;
  b.goal = goal;
  b.x0.assign(cap.noise.size(), 0.0f);
  for (float x : cap.noise)
    b.eps.push_back(static_cast<float>(x / std::sqrt(1.0 - ab[cap.timestep0])));
  b.t = {cap.timestep0};
  b.skill.assign(cfg.text_dim, 0.0f);
  b.skill[0] = 1.0f;
  trainer::TrainModel model(cfg);
  std::vector<float> z_hat;
  const auto eps_hat = model.predict_eps(ck.tensors, b, &z_hat);
  EXPECT_LT(rel_error(z_hat, cap.z_hat), 1e-5) << attention << "/" << routing;
  EXPECT_LT(rel_error(eps_hat, cap.eps0), 1e-4) << attention << "/" << routing;
}

TEST(TrainerRuntime, SameDenoiserBlockSkill) {
  check_mode("block", "skill");
}
TEST(TrainerRuntime, SameDenoiserCausalNoise) {
  check_mode("causal", "noise");
}
TEST(TrainerRuntime, SameDenoiserFullDense) {
  check_mode("full", "dense");
}

}  // namespace
}  // namespace smodp
