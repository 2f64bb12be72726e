// The executor against the naive double-precision reference (tests/reference), on the same
// checkpoint and the same initial noise, for every attention and routing mode; int8 against
// float32; and a converted .smodp file against in-memory weights.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>

#include "reference.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/runtime/model.h"
#include "smodp/runtime/policy.h"
#include "test_model.h"
#ifdef SMODP_HAVE_CONVERTER
#include "smodp/converter/convert.h"
#endif

namespace smodp::runtime {
namespace {

using testing::Quant;

struct Case {
  models::AttentionMode attention;
  models::RoutingMode routing;
  bool renormalize;
  bool one_token_per_view = false;  // tiny's 2 x 2 cells side by side in one token
  bool v_prediction = false;        // the head predicts v instead of eps
  bool goal_film = false;           // the vision tokens scaled by 1 + ctx.film(goal)
};

std::string name_of(const Case& k) {
  return std::string(models::to_string(k.attention)) + "/" + models::to_string(k.routing) +
         (k.renormalize ? "/renorm" : "") + (k.one_token_per_view ? "/cells" : "") +
         (k.v_prediction ? "/v" : "") + (k.goal_film ? "/film" : "");
}

models::Checkpoint checkpoint_for(const Case& k, uint64_t seed = 3) {
  models::ModelConfig c = models::load_config("tiny");
  c.attention = k.attention;
  c.routing = k.routing;
  c.renormalize_gates = k.renormalize;
  if (k.one_token_per_view) {
    c.pool_cells = c.tokens_per_view;
    c.tokens_per_view = 1;
  }
  if (k.v_prediction) c.prediction = models::Prediction::kV;
  c.goal_film = k.goal_film;
  models::Checkpoint ck = models::init_checkpoint(c, seed);
  if (c.goal_film) {
    // ctx.film starts at zero (the identity); gains of order 1 make the scaling matter.
    for (const char* n : {"ctx.film.weight", "ctx.film.bias"}) {
      auto& w = ck.at(n);
      for (size_t i = 0; i < w.size(); ++i) w[i] = 0.5f * testing::unit_value(seed + 11, i);
    }
  }
  // Non-neutral statistics so normalisation and de-normalisation are part of the comparison.
  ck.at("norm.image_mean") = {0.4f, 0.5f, 0.6f};
  ck.at("norm.image_std") = {0.2f, 0.25f, 0.3f};
  for (int i = 0; i < c.proprio_dim; ++i) ck.at("norm.proprio_std")[i] = 0.5f + 0.1f * i;
  for (int i = 0; i < c.action_dim; ++i) {
    ck.at("norm.action_min")[i] = -1.0f - 0.3f * i;
    ck.at("norm.action_max")[i] = 0.5f + 0.2f * i;
  }
  return ck;
}

testing::TestModel model_of(const models::Checkpoint& ck, Quant q) {
  return testing::TestModel(ck.config, q,
                            [&ck](const models::TensorSpec& s, int) { return ck.at(s.name); });
}

struct Chunk {
  std::vector<float> actions, z_hat;
  std::vector<int> experts;
};

Chunk run_policy(const testing::TestModel& m, const reference::Inputs& in, bool dense = false) {
  auto arena = testing::aligned_bytes(m.arena_bytes());
  Policy p;
  PolicyOptions o;
  o.dense_experts = dense;
  Status s = Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &p);
  EXPECT_TRUE(s.ok()) << s.message;
  std::vector<const uint8_t*> ptrs;
  for (auto& im : in.images) ptrs.push_back(im.data());
  const auto& c = m.config();
  Observation obs;
  obs.images = ptrs.data();
  obs.image_count = static_cast<int>(ptrs.size());
  obs.image_width = obs.image_height = c.image_size;
  obs.proprio = in.proprio.data();
  obs.proprio_dim = c.proprio_dim;
  ActResult r;
  s = p.act(obs, Goal::raw(in.goal.data(), c.text_dim), in.seed, &r);
  EXPECT_TRUE(s.ok()) << s.message;
  Chunk out;
  out.actions.assign(r.actions, r.actions + r.horizon * r.action_dim);
  out.z_hat.assign(r.z_hat, r.z_hat + r.text_dim);
  if (r.experts) out.experts.assign(r.experts, r.experts + r.n_layers * r.top_k);
  return out;
}

reference::Inputs inputs_for(const models::ModelConfig& c, uint64_t seed) {
  testing::TestObservation obs(c, seed);
  reference::Inputs in;
  in.images = obs.images;
  in.proprio = obs.proprio;
  in.goal.resize(c.text_dim);
  for (int i = 0; i < c.text_dim; ++i) in.goal[i] = testing::unit_value(seed + 7, i);
  in.seed = seed;
  return in;
}

std::vector<Case> all_cases() {
  std::vector<Case> out;
  for (auto a : {models::AttentionMode::kBlock, models::AttentionMode::kCausal,
                 models::AttentionMode::kFull})
    for (auto r :
         {models::RoutingMode::kSkill, models::RoutingMode::kNoise, models::RoutingMode::kDense})
      out.push_back({a, r, false});
  out.push_back({models::AttentionMode::kBlock, models::RoutingMode::kSkill, true});
  out.push_back({models::AttentionMode::kFull, models::RoutingMode::kNoise, true});
  out.push_back({models::AttentionMode::kBlock, models::RoutingMode::kSkill, false, true});
  out.push_back({models::AttentionMode::kBlock, models::RoutingMode::kSkill, false, true, true});
  out.push_back(
      {models::AttentionMode::kBlock, models::RoutingMode::kSkill, false, true, true, true});
  return out;
}

TEST(Parity, Float32ExecutorMatchesTheReference) {
  for (const Case& k : all_cases()) {
    const auto ck = checkpoint_for(k);
    const auto m = model_of(ck, Quant::kNone);
    for (uint64_t seed : {1u, 2u}) {
      const auto in = inputs_for(ck.config, seed);
      const auto ref = reference::run(ck, in);
      const auto got = run_policy(m, in);
      const double za =
          reference::rel_max_diff(got.z_hat.data(), ref.z_hat.data(), ref.z_hat.size());
      const double aa =
          reference::rel_max_diff(got.actions.data(), ref.actions.data(), ref.actions.size());
      EXPECT_LT(za, 1e-5) << name_of(k);
      EXPECT_LT(aa, 1e-5) << name_of(k);
      if (ck.config.has_moe()) {
        std::vector<int> want;
        for (const auto& l : ref.experts) want.insert(want.end(), l.begin(), l.end());
        EXPECT_EQ(got.experts, want) << name_of(k);
      }
      std::printf("[parity] %-22s seed %llu  z_hat %.2e  actions %.2e\n", name_of(k).c_str(),
                  static_cast<unsigned long long>(seed), za, aa);
    }
  }
}

TEST(Parity, SparseEqualsTheReferencesDenseEvaluation) {
  const Case k{models::AttentionMode::kBlock, models::RoutingMode::kSkill, false};
  const auto ck = checkpoint_for(k);
  const auto in = inputs_for(ck.config, 4);
  reference::Options dense;
  dense.dense_experts = true;
  const auto ref_dense = reference::run(ck, in, dense);
  const auto ref_sparse = reference::run(ck, in);
  EXPECT_EQ(ref_dense.actions, ref_sparse.actions);
  const auto got = run_policy(model_of(ck, Quant::kNone), in);
  EXPECT_LT(reference::rel_max_diff(got.actions.data(), ref_dense.actions.data(),
                                    ref_dense.actions.size()),
            1e-5);
}

// int8 against float32 on the same weights, relative to the chunk's max |action|. Measured
// (tiny, 3 seeds, worst): experts-only 0.9e-2 (block/skill) and 1.4e-2 (causal/noise); all
// linears 4.0e-2 to 5.0e-2. The bounds give about 2x headroom. With dense routing there are
// no experts, so experts-only is exactly float32.
TEST(Parity, Int8StaysCloseToFloat32) {
  struct Bound {
    Case k;
    double experts, all;
  };
  const Bound bounds[] = {
      {{models::AttentionMode::kBlock, models::RoutingMode::kSkill, false}, 0.03, 0.1},
      {{models::AttentionMode::kCausal, models::RoutingMode::kNoise, false}, 0.03, 0.1},
      {{models::AttentionMode::kFull, models::RoutingMode::kDense, false}, 0.03, 0.1},
  };
  for (const Bound& b : bounds) {
    const auto ck = checkpoint_for(b.k);
    const auto f = model_of(ck, Quant::kNone);
    const auto e = model_of(ck, Quant::kExperts);
    const auto a = model_of(ck, Quant::kAll);
    double worst_e = 0, worst_a = 0;
    for (uint64_t seed : {1u, 2u, 3u}) {
      const auto in = inputs_for(ck.config, seed);
      const auto rf = run_policy(f, in), re = run_policy(e, in), ra = run_policy(a, in);
      worst_e = std::max(worst_e, reference::rel_max_diff(re.actions.data(), rf.actions.data(),
                                                          rf.actions.size()));
      worst_a = std::max(worst_a, reference::rel_max_diff(ra.actions.data(), rf.actions.data(),
                                                          rf.actions.size()));
    }
    std::printf("[int8] %-22s experts %.2e  all %.2e\n", name_of(b.k).c_str(), worst_e, worst_a);
    EXPECT_LT(worst_e, b.experts) << name_of(b.k);
    EXPECT_LT(worst_a, b.all) << name_of(b.k);
    EXPECT_GT(worst_a, 0.0) << "int8 must differ from float32 somewhere";
  }
}

#ifdef SMODP_HAVE_CONVERTER
// A converted file runs through the loader's view exactly like the same weights in memory.
TEST(Parity, ConvertedFileMatchesInMemoryWeights) {
  for (auto q :
       {converter::Quantize::kNone, converter::Quantize::kExperts, converter::Quantize::kAll}) {
    const Case k{models::AttentionMode::kBlock, models::RoutingMode::kSkill, false};
    const auto ck = checkpoint_for(k);
    converter::ConvertOptions co;
    co.quantize = q;
    co.created_utc = "2026-01-01T00:00:00Z";
    const auto file = converter::convert(ck, co);
    ModelView view;
    Status s = load_model(file.data(), file.size(), &view);
    ASSERT_TRUE(s.ok()) << s.message;
    auto arena = testing::aligned_bytes(view.arena_bytes());
    Policy p;
    PolicyOptions o;
    o.fp32 = q == converter::Quantize::kNone;
    s = Policy::create(view, arena.get(), view.arena_bytes(), o, &p);
    ASSERT_TRUE(s.ok()) << s.message;
    const auto in = inputs_for(ck.config, 6);
    std::vector<const uint8_t*> ptrs;
    for (auto& im : in.images) ptrs.push_back(im.data());
    Observation obs;
    obs.images = ptrs.data();
    obs.image_count = static_cast<int>(ptrs.size());
    obs.image_width = obs.image_height = ck.config.image_size;
    obs.proprio = in.proprio.data();
    obs.proprio_dim = ck.config.proprio_dim;
    ActResult r;
    s = p.act(obs, Goal::raw(in.goal.data(), ck.config.text_dim), in.seed, &r);
    ASSERT_TRUE(s.ok()) << s.message;
    if (q == converter::Quantize::kNone) {
      const auto want = run_policy(model_of(ck, Quant::kNone), in);
      EXPECT_EQ(0, std::memcmp(want.actions.data(), r.actions, want.actions.size() * 4));
      const auto ref = reference::run(ck, in);
      EXPECT_LT(reference::rel_max_diff(r.actions, ref.actions.data(), ref.actions.size()), 1e-5);
    } else {
      const auto f32 = run_policy(model_of(ck, Quant::kNone), in);
      EXPECT_LT(reference::rel_max_diff(r.actions, f32.actions.data(), f32.actions.size()), 0.1);
    }
  }
}
#endif

}  // namespace
}  // namespace smodp::runtime
