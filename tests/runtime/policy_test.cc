// Policy API behaviour: outputs, determinism, input validation, arena checks, options, trace.
#include "smodp/runtime/policy.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "smodp/models/normalize.h"
#include "test_model.h"

namespace smodp::runtime {
namespace {

using testing::Quant;
using testing::TestModel;
using testing::TestObservation;

struct Runner {
  TestModel model;
  testing::AlignedBytes arena;
  Policy policy;
  Status status;

  Runner(const models::ModelConfig& c, Quant q, PolicyOptions o = {}, bool skills = true)
      : model(c, q), arena(testing::aligned_bytes(model.arena_bytes())) {
    status = Policy::create(model.weights(skills), arena.get(), model.arena_bytes(), o, &policy);
  }

  std::vector<float> chunk(const Observation& obs, Goal g, uint64_t seed, ActResult* r = nullptr) {
    ActResult res;
    Status s = policy.act(obs, g, seed, &res);
    EXPECT_TRUE(s.ok()) << s.message;
    if (r) *r = res;
    if (!s.ok()) return {};
    return std::vector<float>(res.actions, res.actions + res.horizon * res.action_dim);
  }
};

models::ModelConfig with(models::AttentionMode a, models::RoutingMode r) {
  models::ModelConfig c = testing::tiny_config();
  c.attention = a;
  c.routing = r;
  return c;
}

TEST(Policy, ActsWithinTheActionRangeAndReportsItsDecisions) {
  const auto c = testing::tiny_config();
  Runner run(c, Quant::kExperts);
  ASSERT_TRUE(run.status.ok()) << run.status.message;
  TestObservation obs(c);
  ActResult r;
  const auto a = run.chunk(obs.view(c), Goal::task(1), 42, &r);
  ASSERT_EQ(a.size(), static_cast<size_t>(c.horizon * c.action_dim));
  const auto& lo = run.model.floats(4);  // norm.action_min
  const auto& hi = run.model.floats(5);
  for (int i = 0; i < c.horizon; ++i)
    for (int j = 0; j < c.action_dim; ++j) {
      const float v = a[i * c.action_dim + j];
      ASSERT_TRUE(std::isfinite(v));
      if (hi[j] - lo[j] < models::kMinActionRange) {
        // A constant dimension is centred: x in [-1, 1] around the centre.
        EXPECT_LE(std::fabs(v - 0.5f * (lo[j] + hi[j])), 1.0f + 1e-5f);
      } else {
        EXPECT_GE(v, lo[j] - 1e-5f);
        EXPECT_LE(v, hi[j] + 1e-5f);
      }
    }
  ASSERT_EQ(r.text_dim, c.text_dim);
  for (int i = 0; i < c.text_dim; ++i) EXPECT_TRUE(std::isfinite(r.z_hat[i]));
  ASSERT_GE(r.skill_index, 0);
  ASSERT_LT(r.skill_index, 4);
  EXPECT_NE(r.skill_label, nullptr);
  EXPECT_GE(r.skill_cosine, -1.0f);
  EXPECT_LE(r.skill_cosine, 1.0f);
  ASSERT_EQ(r.n_layers, c.n_layers);
  ASSERT_EQ(r.top_k, c.top_k);
  for (int l = 0; l < c.n_layers; ++l) {
    float sum = 0;
    for (int j = 0; j < c.top_k; ++j) {
      EXPECT_GE(r.experts[l * c.top_k + j], 0);
      EXPECT_LT(r.experts[l * c.top_k + j], c.n_experts);
      if (j) {
        EXPECT_LT(r.experts[l * c.top_k + j - 1], r.experts[l * c.top_k + j]);
      }
      EXPECT_GT(r.gates[l * c.top_k + j], 0.0f);
      sum += r.gates[l * c.top_k + j];
    }
    EXPECT_LE(sum, 1.0f + 1e-6f);  // softmax probabilities, not renormalised
  }
  EXPECT_EQ(run.policy.chunks(), 1u);
}

TEST(Policy, SkillReadoutIsTheNearestSkillByCosine) {
  const auto c = testing::tiny_config();
  Runner run(c, Quant::kNone);
  ASSERT_TRUE(run.status.ok());
  TestObservation obs(c);
  ActResult r;
  run.chunk(obs.view(c), Goal::task(0), 1, &r);
  const auto w = run.model.weights();
  double best = -2;
  int arg = -1;
  for (int k = 0; k < w.skill_count; ++k) {
    double dot = 0, zn = 0;
    for (int i = 0; i < c.text_dim; ++i) {
      dot += r.z_hat[i] * w.skills[k].embedding[i];
      zn += r.z_hat[i] * r.z_hat[i];
    }
    const double cs = dot / std::sqrt(zn);  // skill embeddings are unit length
    if (cs > best) best = cs, arg = k;
  }
  EXPECT_EQ(r.skill_index, arg);
  EXPECT_NEAR(r.skill_cosine, best, 1e-5);
  EXPECT_STREQ(r.skill_label, w.skills[arg].label);
}

TEST(Policy, EmptySkillTableGivesNoSkill) {
  const auto c = testing::tiny_config();
  Runner run(c, Quant::kNone, {}, /*skills=*/false);
  ASSERT_TRUE(run.status.ok());
  TestObservation obs(c);
  ActResult r;
  run.chunk(obs.view(c), Goal::task(0), 1, &r);
  EXPECT_EQ(r.skill_index, -1);
  EXPECT_EQ(r.skill_label, nullptr);
}

TEST(Policy, SameSeedSameChunkBitForBitDifferentSeedDifferentChunk) {
  const auto c = testing::tiny_config();
  Runner a(c, Quant::kExperts), b(c, Quant::kExperts);
  ASSERT_TRUE(a.status.ok() && b.status.ok());
  TestObservation obs(c);
  const auto x1 = a.chunk(obs.view(c), Goal::task(0), 7);
  const auto x2 = a.chunk(obs.view(c), Goal::task(0), 7);
  const auto x3 = b.chunk(obs.view(c), Goal::task(0), 7);
  ASSERT_EQ(0, std::memcmp(x1.data(), x2.data(), x1.size() * 4));
  ASSERT_EQ(0, std::memcmp(x1.data(), x3.data(), x1.size() * 4));
  const auto y = a.chunk(obs.view(c), Goal::task(0), 8);
  EXPECT_NE(0, std::memcmp(x1.data(), y.data(), x1.size() * 4));
  // A different observation or goal changes the chunk too.
  TestObservation other(c, 99);
  EXPECT_NE(x1, a.chunk(other.view(c), Goal::task(0), 7));
  EXPECT_NE(x1, a.chunk(obs.view(c), Goal::task(2), 7));
}

TEST(Policy, RawGoalEmbeddingEqualsTheTaskItNames) {
  const auto c = testing::tiny_config();
  Runner run(c, Quant::kNone);
  ASSERT_TRUE(run.status.ok());
  TestObservation obs(c);
  const auto w = run.model.weights();
  const auto by_task = run.chunk(obs.view(c), Goal::task(2), 3);
  const auto by_emb = run.chunk(obs.view(c), Goal::raw(w.tasks[2].embedding, c.text_dim), 3);
  EXPECT_EQ(by_task, by_emb);
}

TEST(Policy, BadInputsFailAndLeaveThePolicyUsable) {
  const auto c = testing::tiny_config();
  Runner run(c, Quant::kExperts);
  ASSERT_TRUE(run.status.ok());
  TestObservation obs(c);
  const auto good = run.chunk(obs.view(c), Goal::task(0), 11);
  ActResult r;
  auto expect = [&](const Observation& o, const Goal& g, ErrorCode code) {
    const Status s = run.policy.act(o, g, 11, &r);
    EXPECT_EQ(s.code, code) << s.message;
    EXPECT_NE(s.message[0], '\0');
    EXPECT_EQ(good, run.chunk(obs.view(c), Goal::task(0), 11));
  };
  Observation o = obs.view(c);
  o.image_count = 1;
  expect(o, Goal::task(0), ErrorCode::kBadObservation);
  o = obs.view(c);
  o.image_width = 32;
  expect(o, Goal::task(0), ErrorCode::kBadObservation);
  std::vector<const uint8_t*> with_null = {obs.ptrs[0], nullptr};
  o = obs.view(c);
  o.images = with_null.data();
  expect(o, Goal::task(0), ErrorCode::kBadObservation);
  auto proprio = obs.proprio;
  proprio[3] = std::nanf("");
  o = obs.view(c);
  o.proprio = proprio.data();
  expect(o, Goal::task(0), ErrorCode::kBadObservation);
  proprio[3] = INFINITY;
  expect(o, Goal::task(0), ErrorCode::kBadObservation);
  o = obs.view(c);
  o.proprio_dim = c.proprio_dim - 1;
  expect(o, Goal::task(0), ErrorCode::kBadObservation);
  expect(obs.view(c), Goal::task(3), ErrorCode::kUnknownTask);
  expect(obs.view(c), Goal::task(-1), ErrorCode::kUnknownTask);
  std::vector<float> g(c.text_dim, 0.1f);
  expect(obs.view(c), Goal::raw(g.data(), c.text_dim - 1), ErrorCode::kInvalidArgument);
  g[5] = -INFINITY;
  expect(obs.view(c), Goal::raw(g.data(), c.text_dim), ErrorCode::kInvalidArgument);
  EXPECT_EQ(run.policy.act(obs.view(c), Goal::task(0), 1, nullptr).code,
            ErrorCode::kInvalidArgument);
}

TEST(Policy, ArenaMustBeLargeEnoughAndAligned) {
  const auto c = testing::tiny_config();
  TestModel m(c, Quant::kExperts);
  const size_t need = m.arena_bytes();
  auto arena = testing::aligned_bytes(need + 64);
  Policy p;
  Status s = Policy::create(m.weights(), arena.get(), need - 1, {}, &p);
  EXPECT_EQ(s.code, ErrorCode::kArenaTooSmall) << s.message;
  EXPECT_FALSE(p.ready());
  s = Policy::create(m.weights(), arena.get() + 8, need, {}, &p);
  EXPECT_EQ(s.code, ErrorCode::kInvalidArgument) << s.message;
  s = Policy::create(m.weights(), nullptr, need, {}, &p);
  EXPECT_EQ(s.code, ErrorCode::kInvalidArgument);
  ActResult r;
  TestObservation obs(c);
  EXPECT_EQ(p.act(obs.view(c), Goal::task(0), 1, &r).code, ErrorCode::kInvalidArgument);
  s = Policy::create(m.weights(), arena.get(), need, {}, &p);
  EXPECT_TRUE(s.ok()) << s.message;
}

TEST(Policy, WeightsMustMatchTheConfig) {
  const auto c = testing::tiny_config();
  TestModel m(c, Quant::kNone);
  auto arena = testing::aligned_bytes(m.arena_bytes());
  Policy p;
  auto w = m.weights();
  w.tensor_count -= 1;
  EXPECT_EQ(Policy::create(w, arena.get(), m.arena_bytes(), {}, &p).code, ErrorCode::kCorruptModel);
  std::vector<TensorRef> refs(m.weights().tensors, m.weights().tensors + m.weights().tensor_count);
  refs[10].shape[0] += 1;
  w = m.weights();
  w.tensors = refs.data();
  EXPECT_EQ(Policy::create(w, arena.get(), m.arena_bytes(), {}, &p).code, ErrorCode::kCorruptModel);
}

TEST(Policy, Fp32PathNeedsFloatLinears) {
  const auto c = testing::tiny_config();
  PolicyOptions o;
  o.fp32 = true;
  Runner q(c, Quant::kExperts, o);
  EXPECT_EQ(q.status.code, ErrorCode::kUnsupportedModel) << q.status.message;
  Runner q4(c, Quant::kExpertsInt4, o);
  EXPECT_EQ(q4.status.code, ErrorCode::kUnsupportedModel) << q4.status.message;
  Runner f(c, Quant::kNone, o);
  EXPECT_TRUE(f.status.ok()) << f.status.message;
}

TEST(Policy, EveryKernelPathGivesTheSameChunk) {
  const auto c = testing::tiny_config();
  for (Quant q : {Quant::kNone, Quant::kExperts, Quant::kAll, Quant::kExpertsInt4}) {
    PolicyOptions o;
    o.kernel = KernelPath::kScalar;
    Runner ref(c, q, o);
    ASSERT_TRUE(ref.status.ok());
    TestObservation obs(c);
    const auto want = ref.chunk(obs.view(c), Goal::task(0), 5);
    for (KernelPath p : {KernelPath::kAuto, KernelPath::kAvx2, KernelPath::kAvxVnni,
                         KernelPath::kAvx512Vnni, KernelPath::kNeonDot}) {
      if (!kernel_path_supported(p)) continue;
      o.kernel = p;
      Runner run(c, q, o);
      ASSERT_TRUE(run.status.ok());
      const auto got = run.chunk(obs.view(c), Goal::task(0), 5);
      EXPECT_EQ(0, std::memcmp(want.data(), got.data(), want.size() * 4)) << to_string(p);
    }
  }
}

TEST(Policy, AnyThreadCountGivesTheSameChunk) {
  auto c = testing::tiny_config();
  // Wide enough that the linears are split between threads too (a 10-row int8 expert layer is
  // 10 x 256 x 1024 MACs, above the runtime's int8 threshold), not only the convolutions.
  c.d_model = 256;
  c.expert_hidden = 1024;
  for (auto a : {models::AttentionMode::kBlock, models::AttentionMode::kFull})
    for (Quant q : {Quant::kNone, Quant::kExperts, Quant::kAll, Quant::kExpertsInt4}) {
      c.attention = a;
      PolicyOptions o;
      Runner ref(c, q, o);
      ASSERT_TRUE(ref.status.ok());
      EXPECT_EQ(ref.policy.threads(), 1);
      TestObservation obs(c);
      const auto want = ref.chunk(obs.view(c), Goal::task(1), 9);
      for (int threads : {2, 3, 4}) {
        o.threads = threads;
        Runner run(c, q, o);
        ASSERT_TRUE(run.status.ok()) << run.status.message;
        EXPECT_EQ(run.policy.threads(), threads);
        for (int rep = 0; rep < 3; ++rep) {
          const auto got = run.chunk(obs.view(c), Goal::task(1), 9);
          ASSERT_EQ(want.size(), got.size());
          EXPECT_EQ(0, std::memcmp(want.data(), got.data(), want.size() * 4))
              << threads << " threads, " << models::to_string(a);
        }
      }
    }
}

TEST(Policy, ThreadCountMustBeSane) {
  const auto c = testing::tiny_config();
  for (int bad : {0, -1, 1000}) {
    PolicyOptions o;
    o.threads = bad;
    Runner run(c, Quant::kExperts, o);
    EXPECT_EQ(run.status.code, ErrorCode::kInvalidArgument) << bad;
  }
}

TEST(Policy, SparseDispatchEqualsDenseWithZeroedGates) {
  for (auto a : {models::AttentionMode::kBlock, models::AttentionMode::kCausal,
                 models::AttentionMode::kFull})
    for (auto rt : {models::RoutingMode::kSkill, models::RoutingMode::kNoise})
      for (Quant q : {Quant::kNone, Quant::kExperts, Quant::kExpertsInt4}) {
        const auto c = with(a, rt);
        PolicyOptions o;
        Runner sparse(c, q, o);
        o.dense_experts = true;
        Runner dense(c, q, o);
        ASSERT_TRUE(sparse.status.ok() && dense.status.ok());
        TestObservation obs(c);
        const auto s = sparse.chunk(obs.view(c), Goal::task(1), 9);
        const auto d = dense.chunk(obs.view(c), Goal::task(1), 9);
        EXPECT_EQ(0, std::memcmp(s.data(), d.data(), s.size() * 4))
            << models::to_string(a) << "/" << models::to_string(rt);
      }
}

struct Recorder {
  std::vector<float> noise, z_hat, last_x;
  int routing_calls = 0, steps = 0, fixed_routing = 0;
  std::vector<int> timesteps;
};

TraceSink recorder_sink(Recorder* rec) {
  TraceSink t;
  t.user = rec;
  t.on_noise = [](void* u, const float* x, int h, int a) {
    static_cast<Recorder*>(u)->noise.assign(x, x + h * a);
  };
  t.on_skill = [](void* u, const float* z, int n) {
    static_cast<Recorder*>(u)->z_hat.assign(z, z + n);
  };
  t.on_routing = [](void* u, int step, int, const float*, int, const int32_t*, const float*, int) {
    auto* r = static_cast<Recorder*>(u);
    ++r->routing_calls;
    if (step < 0) ++r->fixed_routing;
  };
  t.on_step = [](void* u, int, int timestep, const float*, const float* x, int h, int a) {
    auto* r = static_cast<Recorder*>(u);
    ++r->steps;
    r->timesteps.push_back(timestep);
    r->last_x.assign(x, x + h * a);
  };
  return t;
}

TEST(Policy, TraceSeesNoiseSkillRoutingAndEveryStep) {
  for (auto rt :
       {models::RoutingMode::kSkill, models::RoutingMode::kNoise, models::RoutingMode::kDense}) {
    const auto c = with(models::AttentionMode::kBlock, rt);
    Recorder rec;
    const TraceSink sink = recorder_sink(&rec);
    PolicyOptions o;
    o.trace = &sink;
    Runner run(c, Quant::kExperts, o);
    ASSERT_TRUE(run.status.ok());
    TestObservation obs(c);
    ActResult r;
    const auto a = run.chunk(obs.view(c), Goal::task(0), 123, &r);
    std::vector<float> want(c.horizon * c.action_dim);
    models::initial_noise(123, want.data(), static_cast<int>(want.size()));
    EXPECT_EQ(rec.noise, want);
    EXPECT_EQ(rec.z_hat, std::vector<float>(r.z_hat, r.z_hat + c.text_dim));
    EXPECT_EQ(rec.steps, c.infer_steps);
    EXPECT_EQ(rec.timesteps.front(), 90);
    EXPECT_EQ(rec.timesteps.back(), 0);
    if (rt == models::RoutingMode::kSkill) {
      EXPECT_EQ(rec.routing_calls, c.n_layers);
      EXPECT_EQ(rec.fixed_routing, c.n_layers);
    } else if (rt == models::RoutingMode::kNoise) {
      EXPECT_EQ(rec.routing_calls, c.n_layers * c.infer_steps);
      EXPECT_EQ(rec.fixed_routing, 0);
    } else {
      EXPECT_EQ(rec.routing_calls, 0);
      EXPECT_EQ(r.top_k, 0);
    }
    // The result is the last step's sample, de-normalised.
    const auto& lo = run.model.floats(4);
    const auto& hi = run.model.floats(5);
    for (int i = 0; i < c.horizon * c.action_dim; ++i) {
      const int j = i % c.action_dim;
      EXPECT_EQ(a[i], models::denormalize_action(rec.last_x[i], lo[j], hi[j]));
    }
  }
}

TEST(Policy, ResetClearsOutputsAndKeepsThePolicyUsable) {
  const auto c = testing::tiny_config();
  Runner run(c, Quant::kExperts);
  ASSERT_TRUE(run.status.ok());
  TestObservation obs(c);
  ActResult r;
  const auto a = run.chunk(obs.view(c), Goal::task(0), 4, &r);
  run.policy.reset();
  EXPECT_EQ(run.policy.chunks(), 0u);
  for (int i = 0; i < c.horizon * c.action_dim; ++i) EXPECT_EQ(r.actions[i], 0.0f);
  EXPECT_EQ(a, run.chunk(obs.view(c), Goal::task(0), 4));
}

TEST(Policy, EveryAttentionAndRoutingModeRuns) {
  for (auto a : {models::AttentionMode::kBlock, models::AttentionMode::kCausal,
                 models::AttentionMode::kFull})
    for (auto rt :
         {models::RoutingMode::kSkill, models::RoutingMode::kNoise, models::RoutingMode::kDense}) {
      auto c = with(a, rt);
      c.renormalize_gates = true;
      Runner run(c, Quant::kAll);
      ASSERT_TRUE(run.status.ok()) << run.status.message;
      TestObservation obs(c);
      ActResult r;
      const auto x = run.chunk(obs.view(c), Goal::task(0), 2, &r);
      for (float v : x) ASSERT_TRUE(std::isfinite(v));
      if (c.has_moe())
        for (int l = 0; l < c.n_layers; ++l) {
          float s = 0;
          for (int j = 0; j < c.top_k; ++j) s += r.gates[l * c.top_k + j];
          EXPECT_NEAR(s, 1.0f, 1e-6f);  // renormalised
        }
    }
}

}  // namespace
}  // namespace smodp::runtime
