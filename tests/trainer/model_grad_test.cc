// The whole model: finite-difference checks of every parameter tensor with all four loss terms
// on (in double), for each routing and attention mode, plus determinism across thread counts,
// float/double agreement and the attention mask's independence guarantees.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "grad_check.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/tensors.h"
#include "smodp/trainer/model.h"
#include "smodp/trainer/ops_model.h"

namespace smodp::trainer {
namespace {

models::ModelConfig small_config(models::RoutingMode routing, models::AttentionMode attention,
                                 bool renorm,
                                 models::LoadBalance balance = models::LoadBalance::kTokens) {
  models::ModelConfig c;
  std::snprintf(c.name, sizeof(c.name), "gradcheck");
  c.d_model = 16;
  c.n_layers = 2;
  c.n_heads = 2;
  c.n_experts = 4;
  c.top_k = 2;
  c.expert_hidden = 12;
  c.router_hidden = 8;
  c.router_temperature = 0.8f;
  c.renormalize_gates = renorm;
  c.load_balance = balance;
  c.attention = attention;
  c.routing = routing;
  c.horizon = 3;
  c.action_dim = 2;
  c.proprio_dim = 3;
  c.n_exec = 2;
  c.n_views = 2;
  c.n_frames = 1;
  c.image_size = 8;
  c.tokens_per_view = 4;
  c.cnn_stages = 2;
  c.cnn_channels[0] = 4;
  c.cnn_channels[1] = 8;
  c.gn_groups = 2;
  c.text_dim = 6;
  c.skill_hidden = 10;
  c.lambda_lb = 0.5f;
  c.lambda_inter = 0.5f;
  c.lambda_intra = 0.5f;
  c.contrastive_temperature = 0.5f;
  c.keep_ratio = 0.5f;
  return c;
}

std::vector<float> unit(std::mt19937_64& rng, int n) {
  std::normal_distribution<float> d;
  std::vector<float> v(n);
  float s = 0;
  for (auto& x : v) {
    x = d(rng);
    s += x * x;
  }
  for (auto& x : v) x /= std::sqrt(s);
  return v;
}

Batch make_batch(const models::ModelConfig& c, int B, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> px(0.f, 255.f), act(-1.f, 1.f);
  std::normal_distribution<float> nd;
  Batch b;
  b.size = B;
  b.images.resize(static_cast<size_t>(B) * c.n_views * c.n_frames * c.image_size * c.image_size *
                  3);
  for (auto& v : b.images) v = std::round(px(rng));
  for (int i = 0; i < B * c.proprio_dim; ++i) b.proprio.push_back(nd(rng));
  const int HA = c.horizon * c.action_dim;
  for (int i = 0; i < B * HA; ++i) b.x0.push_back(act(rng));
  for (int i = 0; i < B * HA; ++i) b.eps.push_back(nd(rng));
  for (int i = 0; i < B; ++i) b.t.push_back(static_cast<int>(rng() % c.train_steps));
  // Skills: samples 0/1 and 2/3 share a label family, so every row has positive weights.
  std::vector<float> base0 = unit(rng, c.text_dim), base1 = unit(rng, c.text_dim);
  for (int i = 0; i < B; ++i) {
    const auto& base = (i / 2) % 2 ? base1 : base0;
    auto noise = unit(rng, c.text_dim);
    std::vector<float> u(c.text_dim);
    float s = 0;
    for (int j = 0; j < c.text_dim; ++j) s += (u[j] = base[j] + 0.3f * noise[j]) * u[j];
    for (auto& x : u) b.skill.push_back(x / std::sqrt(s));
    auto g = unit(rng, c.text_dim);
    b.goal.insert(b.goal.end(), g.begin(), g.end());
  }
  return b;
}

template <class T>
std::map<std::string, std::vector<T>> params_for(const models::ModelConfig& c, uint64_t seed) {
  const models::Checkpoint ck = models::init_checkpoint(c, seed);
  std::map<std::string, std::vector<T>> p;
  std::mt19937_64 rng(seed + 1);
  std::normal_distribution<double> nd(0.0, 0.1);
  for (const auto& [name, v] : ck.tensors) {
    auto& dst = p[name];
    dst.assign(v.begin(), v.end());
    // Non-trivial norm affines and embeddings, so their gradients are exercised.
    const bool jitter =
        name.find("norm") != std::string::npos || name.find("pos") != std::string::npos ||
        name.find("embed") != std::string::npos || name.find("query") != std::string::npos ||
        name.find("film") != std::string::npos;  // zero at init: the identity scaling
    if (jitter && name.rfind("norm.", 0) != 0) {
      for (auto& x : dst) x += T(nd(rng));
    }
  }
  return p;
}

struct Mode {
  models::RoutingMode routing;
  models::AttentionMode attention;
  bool renorm;
  models::LoadBalance balance = models::LoadBalance::kTokens;
  bool one_token_per_view = false;  // the 2 x 2 cells side by side in one token
  // Seed of the parameters. With one token per view, seed 7 puts a ReLU of the stem within
  // 1e-5 of its kink, so the central difference at h = 1e-5 straddles it (it matches the
  // analytic gradient at h = 1e-6 and 1e-7); seed 8 is an ordinary point.
  uint64_t param_seed = 7;
  bool goal_film = false;  // the vision tokens scaled by 1 + ctx.film(goal)
};

class ModelGrad : public ::testing::TestWithParam<Mode> {};

TEST_P(ModelGrad, EveryParameterTensorMatchesFiniteDifferences) {
  const Mode m = GetParam();
  models::ModelConfig cfg = small_config(m.routing, m.attention, m.renorm, m.balance);
  if (m.one_token_per_view) {
    cfg.pool_cells = cfg.tokens_per_view;
    cfg.tokens_per_view = 1;
  }
  cfg.goal_film = m.goal_film;
  auto params = params_for<double>(cfg, m.param_seed);
  const Batch batch = make_batch(cfg, 4, 11);
  ModelCore<double> core(cfg);
  ModelCore<double>::Params grads;
  const LossTerms l = core.forward_backward(params, batch, &grads, 2);
  EXPECT_GT(l.diff, 0.0);
  EXPECT_GT(l.inter, 0.0);
  if (cfg.has_moe()) {
    EXPECT_GT(l.lb, 0.0);
    EXPECT_GT(l.intra, 0.0);
  } else {
    EXPECT_EQ(l.lb, 0.0);
    EXPECT_EQ(l.intra, 0.0);
  }
  EXPECT_NEAR(l.total, l.diff + 0.5 * (l.lb + l.inter + l.intra), 1e-12);

  std::mt19937_64 rng(3);
  int checked = 0;
  for (const auto& spec : models::tensor_list(cfg)) {
    if (spec.role == models::TensorRole::kStatistic) {
      EXPECT_EQ(grads.count(spec.name), 0u) << spec.name;
      continue;
    }
    ASSERT_EQ(grads.count(spec.name), 1u) << spec.name;
    auto& x = params[spec.name];
    std::vector<size_t> which;
    for (int k = 0; k < 4; ++k) which.push_back(rng() % x.size());
    // Experts not chosen by any token have zero gradient; their check would be vacuous.
    double mx = 0;
    for (double g : grads[spec.name]) mx = std::max(mx, std::abs(g));
    if (spec.is_expert() && mx == 0) continue;
    // cond.z feeds only the skill router; attention key biases shift a whole score row, which
    // softmax ignores. Both have an exactly vanishing gradient, not one to difference.
    const std::string name = spec.name;
    if ((name.rfind("cond.z.", 0) == 0 && m.routing != models::RoutingMode::kSkill) ||
        name.find("attn.k.bias") != std::string::npos) {
      EXPECT_LE(mx, 1e-12) << name;
      continue;
    }
    auto f = [&] { return core.forward_backward(params, batch, nullptr, 1).total; };
    testing::expect_gradient(spec.name, f, x, grads[spec.name], which);
    ++checked;
  }
  EXPECT_GT(checked, 40);
}

INSTANTIATE_TEST_SUITE_P(
    Modes, ModelGrad,
    ::testing::Values(Mode{models::RoutingMode::kSkill, models::AttentionMode::kBlock, false},
                      Mode{models::RoutingMode::kNoise, models::AttentionMode::kCausal, true},
                      Mode{models::RoutingMode::kDense, models::AttentionMode::kFull, false},
                      Mode{models::RoutingMode::kSkill, models::AttentionMode::kFull, true},
                      Mode{models::RoutingMode::kSkill, models::AttentionMode::kBlock, false,
                           models::LoadBalance::kContextAndChunks},
                      Mode{models::RoutingMode::kSkill, models::AttentionMode::kBlock, false,
                           models::LoadBalance::kTokens, true, 8},
                      Mode{models::RoutingMode::kSkill, models::AttentionMode::kBlock, false,
                           models::LoadBalance::kContextAndChunks, true, 8, true}));

TEST(TrainModel, ResultDoesNotDependOnThreadCount) {
  const models::ModelConfig cfg =
      small_config(models::RoutingMode::kSkill, models::AttentionMode::kBlock, false);
  const auto params = params_for<float>(cfg, 5);
  const Batch batch = make_batch(cfg, 5, 9);
  TrainModel model(cfg);
  TensorMap g1, g2;
  const LossTerms l1 = model.forward_backward(params, batch, &g1, 1);
  const LossTerms l2 = model.forward_backward(params, batch, &g2, 2);
  EXPECT_EQ(l1.total, l2.total);
  EXPECT_EQ(g1, g2);  // bit-identical
}

TEST(TrainModel, FloatAgreesWithDouble) {
  const models::ModelConfig cfg =
      small_config(models::RoutingMode::kSkill, models::AttentionMode::kBlock, false);
  const Batch batch = make_batch(cfg, 4, 21);
  TrainModel fm(cfg);
  ModelCore<double> dm(cfg);
  TensorMap gf;
  ModelCore<double>::Params gd;
  const LossTerms lf = fm.forward_backward(params_for<float>(cfg, 2), batch, &gf);
  const LossTerms ld = dm.forward_backward(params_for<double>(cfg, 2), batch, &gd);
  EXPECT_NEAR(lf.total, ld.total, 1e-4 * std::abs(ld.total));
  EXPECT_NEAR(lf.intra, ld.intra, 1e-4 * std::abs(ld.intra));
  for (const auto& [name, g] : gd) {
    double num = 0, den = 0;
    for (size_t j = 0; j < g.size(); ++j) {
      num += (gf[name][j] - g[j]) * (gf[name][j] - g[j]);
      den += g[j] * g[j];
    }
    EXPECT_LE(std::sqrt(num), 1e-3 * std::sqrt(den) + 1e-7) << name;
  }
}

TEST(TrainModel, PredictMatchesTheDiffusionLoss) {
  const models::ModelConfig cfg =
      small_config(models::RoutingMode::kNoise, models::AttentionMode::kCausal, false);
  const auto params = params_for<float>(cfg, 4);
  const Batch batch = make_batch(cfg, 3, 5);
  TrainModel model(cfg);
  std::vector<float> z;
  std::vector<std::vector<float>> logits;
  const std::vector<float> eps = model.predict_eps(params, batch, &z, &logits);
  ASSERT_EQ(eps.size(), batch.eps.size());
  EXPECT_EQ(z.size(), static_cast<size_t>(3 * cfg.text_dim));
  ASSERT_EQ(logits.size(), static_cast<size_t>(cfg.n_layers));
  EXPECT_EQ(logits[0].size(), static_cast<size_t>(3 * cfg.total_tokens() * cfg.n_experts));
  double sq = 0;
  for (size_t j = 0; j < eps.size(); ++j) sq += (eps[j] - batch.eps[j]) * (eps[j] - batch.eps[j]);
  EXPECT_NEAR(model.forward_backward(params, batch, nullptr).diff, sq / eps.size(), 1e-6);
  // Chunk-consistent routing: every action token carries the chunk row's logits.
  const int Tc = cfg.context_tokens(), E = cfg.n_experts;
  for (int t = Tc; t < cfg.total_tokens(); ++t) {
    for (int e = 0; e < E; ++e) EXPECT_EQ(logits[1][t * E + e], logits[1][Tc * E + e]);
  }
}

// With block (and causal) attention no context row depends on the noisy actions or the step;
// with full attention they do. The skill prediction never does.
TEST(TrainModel, BlockMaskKeepsContextIndependentOfActions) {
  for (auto mode : {models::AttentionMode::kBlock, models::AttentionMode::kFull}) {
    const models::ModelConfig cfg = small_config(models::RoutingMode::kSkill, mode, false);
    const auto params = params_for<float>(cfg, 8);
    Batch a = make_batch(cfg, 2, 13), b = a;
    for (auto& v : b.x0) v = -v;
    b.t[0] = (b.t[0] + 37) % cfg.train_steps;
    TrainModel model(cfg);
    std::vector<float> za, zb;
    std::vector<std::vector<float>> la, lb;
    model.predict_eps(params, a, &za, &la);
    model.predict_eps(params, b, &zb, &lb);
    EXPECT_EQ(za, zb);
    const int Tc = cfg.context_tokens(), E = cfg.n_experts;
    const std::vector<float> ctx_a(la[1].begin(), la[1].begin() + Tc * E);
    const std::vector<float> ctx_b(lb[1].begin(), lb[1].begin() + Tc * E);
    if (mode == models::AttentionMode::kBlock) {
      EXPECT_EQ(ctx_a, ctx_b);
    } else {
      EXPECT_NE(ctx_a, ctx_b);
    }
  }
}

TEST(TrainModel, RejectsMissingTensorsAndBadBatches) {
  const models::ModelConfig cfg =
      small_config(models::RoutingMode::kSkill, models::AttentionMode::kBlock, false);
  auto params = params_for<float>(cfg, 1);
  Batch batch = make_batch(cfg, 2, 1);
  TrainModel model(cfg);
  params.erase("head.out.weight");
  EXPECT_THROW(model.forward_backward(params, batch, nullptr), std::invalid_argument);
  params = params_for<float>(cfg, 1);
  batch.t[1] = cfg.train_steps;
  EXPECT_THROW(model.forward_backward(params, batch, nullptr), std::invalid_argument);
  batch.t[1] = 0;
  batch.weight = {1.0f};  // one weight for two samples
  EXPECT_THROW(model.forward_backward(params, batch, nullptr), std::invalid_argument);
  batch.weight = {1.0f, NAN};
  EXPECT_THROW(model.forward_backward(params, batch, nullptr), std::invalid_argument);
}

// The batch's weights reach L_diff and nothing else: weights (2, 2) double it and leave the
// other terms as they were.
TEST(TrainModel, SampleWeightsScaleTheDiffusionLossOnly) {
  const models::ModelConfig cfg =
      small_config(models::RoutingMode::kSkill, models::AttentionMode::kBlock, false);
  const auto params = params_for<float>(cfg, 1);
  Batch batch = make_batch(cfg, 2, 1);
  TrainModel model(cfg);
  const LossTerms plain = model.forward_backward(params, batch, nullptr);
  batch.weight = {2.0f, 2.0f};
  const LossTerms doubled = model.forward_backward(params, batch, nullptr);
  EXPECT_NEAR(doubled.diff, 2 * plain.diff, 1e-6 * plain.diff);
  EXPECT_EQ(doubled.lb, plain.lb);
  EXPECT_EQ(doubled.inter, plain.inter);
  EXPECT_EQ(doubled.intra, plain.intra);
}

}  // namespace
}  // namespace smodp::trainer
