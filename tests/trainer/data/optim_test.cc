// AdamW against hand-computed values, the learning-rate schedule, clipping, EMA, freezing.
#include "smodp/trainer/optim.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>

#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"

namespace smodp::trainer {
namespace {

TensorMap zeros_like(const TensorMap& m) {
  TensorMap z;
  for (const auto& [k, v] : m) z[k].assign(v.size(), 0.0f);
  return z;
}

TEST(AdamW, MatchesHandComputedSteps) {
  const auto cfg = models::load_config("tiny");
  TensorMap p = models::init_checkpoint(cfg, 0).tensors;
  const TensorMap p0 = p;
  TensorMap g = zeros_like(p);
  const std::string w = "head.out.weight", b = "head.out.bias", q = "skill.query";
  p[w][0] = 1.0f;
  p[b][0] = 1.0f;
  g[w][0] = 0.5f;
  g[b][0] = 0.5f;
  AdamWOptions o;
  o.beta1 = 0.9;
  o.beta2 = 0.999;
  o.eps = 1e-8;
  o.weight_decay = 0.01;
  AdamW opt(cfg, FreezeMode::kNone, o);
  opt.step(&p, g, 0.1);
  // Step 1: m = 0.05, v = 0.00025, m^ = 0.5, v^ = 0.25, update = 0.5 / (0.5 + 1e-8).
  // Weight: 1 * (1 - 0.1 * 0.01) - 0.1 * 0.99999998 = 0.899000002; bias (no decay): 0.9.
  EXPECT_NEAR(p[w][0], 0.899000002, 1e-6);
  EXPECT_NEAR(p[b][0], 0.9, 1e-6);
  // Zero gradient: weights only decay, biases and embeddings stay.
  EXPECT_NEAR(p[w][1], p0.at(w)[1] * (1 - 0.001), 1e-7);
  EXPECT_EQ(p[b][1], p0.at(b)[1]);
  EXPECT_EQ(p[q], p0.at(q));
  EXPECT_EQ(p["layers.0.norm1.weight"], p0.at("layers.0.norm1.weight"));
  EXPECT_EQ(p["norm.image_std"], p0.at("norm.image_std"));

  // Step 2 with g = -0.25: m = 0.9*0.05 - 0.025 = 0.02, v = 0.999*0.00025 + 0.001*0.0625
  // = 0.00031225; m^ = 0.02 / 0.19, v^ = 0.00031225 / 0.001999.
  g[w][0] = -0.25f;
  g[b][0] = -0.25f;
  opt.step(&p, g, 0.05);
  const double mh = 0.02 / 0.19, vh = 0.00031225 / (1 - 0.999 * 0.999);
  const double upd = mh / (std::sqrt(vh) + 1e-8);
  EXPECT_NEAR(p[b][0], 0.9 - 0.05 * upd, 2e-6);
  EXPECT_NEAR(p[w][0], 0.899000002 * (1 - 0.05 * 0.01) - 0.05 * upd, 2e-6);
  EXPECT_EQ(opt.steps(), 2);
}

// The tensors one step of `opt` changes, from smodp init's weights and a uniform gradient.
std::set<std::string> moved_by_one_step(const models::ModelConfig& cfg, AdamW* opt) {
  TensorMap p = models::init_checkpoint(cfg, 3).tensors;
  const TensorMap p0 = p;
  TensorMap g = zeros_like(p);
  for (auto& [k, v] : g)
    for (auto& x : v) x = 0.1f;
  opt->step(&p, g, 0.01);
  std::set<std::string> moved;
  for (const auto& [name, v] : p)
    if (v != p0.at(name)) moved.insert(name);
  return moved;
}

TEST(AdamW, FreezeExpertsTrainsOnlySkillPredictorAndRouters) {
  const auto cfg = models::load_config("tiny");
  AdamW all(cfg, FreezeMode::kNone, {});
  AdamW few(cfg, FreezeMode::kExperts, {});
  EXPECT_EQ(all.trainable_parameters(), models::parameter_count(cfg));
  EXPECT_EQ(all.total_parameters(), models::parameter_count(cfg));
  EXPECT_EQ(few.total_parameters(), models::parameter_count(cfg));
  int64_t expect = 0;
  for (const auto& s : models::tensor_list(cfg))
    if (s.module == models::Module::kSkill || s.module == models::Module::kRouter)
      expect += s.numel();
  EXPECT_EQ(few.trainable_parameters(), expect);
  EXPECT_GT(expect, 0);
  for (const auto& n : few.trainable())
    EXPECT_TRUE(n.rfind("skill.", 0) == 0 || n.find(".router.") != std::string::npos) << n;

  const std::set<std::string> moved = moved_by_one_step(cfg, &few);
  for (const auto& s : models::tensor_list(cfg))
    EXPECT_EQ(moved.count(s.name) > 0, is_trainable(s, FreezeMode::kExperts)) << s.name;
  FreezeMode m;
  EXPECT_TRUE(parse_freeze("experts", &m));
  EXPECT_EQ(m, FreezeMode::kExperts);
  EXPECT_TRUE(parse_freeze("vision", &m));
  EXPECT_EQ(m, FreezeMode::kVision);
  EXPECT_STREQ(to_string(FreezeMode::kVision), "vision");
  EXPECT_FALSE(parse_freeze("everything", &m));
}

// A pretrained encoder stays as loaded; everything it feeds learns.
TEST(AdamW, FreezeVisionKeepsEveryEncoderTensorAndTrainsTheRest) {
  const auto cfg = models::load_config("tiny");
  AdamW opt(cfg, FreezeMode::kVision, {});
  const std::set<std::string> moved_names = moved_by_one_step(cfg, &opt);
  int64_t frozen = 0;
  for (const auto& s : models::tensor_list(cfg)) {
    const bool moved = moved_names.count(s.name) > 0;
    const bool vision = std::string(s.name).rfind("vision.", 0) == 0;
    const bool statistic = s.role == models::TensorRole::kStatistic;
    EXPECT_EQ(moved, !vision && !statistic) << s.name;
    if (vision) frozen += s.numel();
  }
  EXPECT_GT(frozen, 0);
  EXPECT_EQ(opt.trainable_parameters() + frozen, opt.total_parameters());
}

TEST(LrSchedule, WarmupThenCosine) {
  LrSchedule s;
  s.peak = 1e-3;
  s.min_lr = 1e-5;
  s.warmup = 10;
  s.total = 110;
  EXPECT_DOUBLE_EQ(s.at(0), 1e-4);
  EXPECT_DOUBLE_EQ(s.at(4), 5e-4);
  EXPECT_DOUBLE_EQ(s.at(9), 1e-3);
  EXPECT_DOUBLE_EQ(s.at(10), 1e-3);
  EXPECT_NEAR(s.at(60), 1e-5 + 0.5 * (1e-3 - 1e-5), 1e-15);
  EXPECT_NEAR(s.at(35), 1e-5 + 0.5 * (1e-3 - 1e-5) * (1 + std::cos(M_PI / 4)), 1e-15);
  EXPECT_NEAR(s.at(110), 1e-5, 1e-15);
  for (int k = 11; k < 110; ++k) EXPECT_LT(s.at(k), s.at(k - 1));
  LrSchedule flat;
  flat.peak = 0.5;
  flat.total = 1;
  EXPECT_DOUBLE_EQ(flat.at(0), 0.5);
}

TEST(Clip, GlobalNorm) {
  TensorMap g = {{"a", {3.0f, 0.0f}}, {"b", {4.0f}}, {"frozen", {100.0f}}};
  EXPECT_DOUBLE_EQ(grad_norm(g, {"a", "b"}), 5.0);
  EXPECT_DOUBLE_EQ(clip_grad_norm(&g, {"a", "b"}, 10.0), 5.0);
  EXPECT_EQ(g["a"][0], 3.0f);  // under the limit: untouched
  EXPECT_DOUBLE_EQ(clip_grad_norm(&g, {"a", "b"}, 1.0), 5.0);
  EXPECT_NEAR(g["a"][0], 0.6, 1e-6);
  EXPECT_NEAR(g["b"][0], 0.8, 1e-6);
  EXPECT_EQ(g["frozen"][0], 100.0f);
  EXPECT_NEAR(grad_norm(g, {"a", "b"}), 1.0, 1e-6);
}

TEST(Ema, WarmsUpAndAverages) {
  TensorMap p = {{"w", {1.0f}}, {"norm.action_min", {-2.0f}}};
  Ema e(p, 0.99);
  EXPECT_DOUBLE_EQ(e.decay_at(1), 2.0 / 11.0);
  EXPECT_DOUBLE_EQ(e.decay_at(1000), 0.99);
  p["w"][0] = 3.0f;
  p["norm.action_min"][0] = -5.0f;
  e.update(p, 1);
  const double d1 = 2.0 / 11.0;
  EXPECT_NEAR(e.weights()["w"][0], d1 * 1 + (1 - d1) * 3, 1e-6);
  EXPECT_EQ(e.weights()["norm.action_min"][0], -5.0f);  // statistics copied
  const double w1 = e.weights()["w"][0];
  p["w"][0] = 0.0f;
  e.update(p, 2000);
  EXPECT_NEAR(e.weights()["w"][0], 0.99 * w1, 1e-6);
}

// A frozen tensor (not in the averaged list) leaves training bit for bit as it went in: the
// average d * w + (1 - d) * w of an unchanged w drifts by rounding, which showed as changed
// expert biases after a --freeze experts transfer.
TEST(Ema, FrozenTensorsStayBitIdentical) {
  TensorMap p = {{"trained", {0.1f, -0.3f}}, {"frozen", {0.1f, 0.7f, -1.3f}}};
  Ema all(p, 0.999), some(p, 0.999, {"trained"});
  for (int64_t k = 1; k <= 200; ++k) {
    p["trained"][0] += 0.01f;
    all.update(p, k);
    some.update(p, k);
  }
  EXPECT_EQ(some.weights()["frozen"], p["frozen"]);
  EXPECT_NE(some.weights()["trained"], p["trained"]);  // still averaged
  EXPECT_EQ(some.weights()["trained"], all.weights()["trained"]);
  // Without the list every tensor is averaged, the old behaviour this guards against.
  EXPECT_NE(all.weights()["frozen"], p["frozen"]);
}

}  // namespace
}  // namespace smodp::trainer
