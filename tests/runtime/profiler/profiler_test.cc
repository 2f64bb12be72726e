// The runtime's profiling hooks on models with known routing: the router's weights are zero
// and its output bias picks experts 0 and 2 for every token, so every count is known exactly.
#include "smodp/runtime/profiler.h"

#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "smodp/runtime/policy.h"
#include "test_model.h"

namespace smodp::runtime {
namespace {

using models::AttentionMode;
using models::RoutingMode;

// Router fc1/fc2 weights and fc1 bias zero; fc2 bias {3, 0, 2, 0}: logits are the bias for
// every input, so the top-2 experts are 0 and 2 for context tokens and the chunk row alike.
testing::TestModel forced_model(const models::ModelConfig& c, testing::Quant q) {
  return testing::TestModel(c, q, [](const models::TensorSpec& s, int i) {
    std::vector<float> v = testing::init_values(s, 3, i);
    const std::string n = s.name;
    if (n.find(".router.") == std::string::npos) return v;
    std::fill(v.begin(), v.end(), 0.0f);
    if (n.find(".router.fc2.bias") != std::string::npos) {
      v[0] = 3.0f;
      v[2] = 2.0f;
    }
    return v;
  });
}

struct Profiled {
  std::vector<uint64_t> memory;
  Profiler prof;
  Profiled(const models::ModelConfig& c, int max_chunks) {
    memory.resize(Profiler::required_bytes(c, max_chunks) / 8 + 1);
    EXPECT_TRUE(prof.init(c, max_chunks, memory.data(), memory.size() * 8).ok());
  }
};

// Bytes the expert's two linears read: weights (int8 rows and scales, or float32) and biases.
uint64_t expert_bytes(const PolicyWeights& w, const models::ModelConfig& c, int l, int e) {
  uint64_t n = 0;
  int i = 0;
  models::for_each_tensor(c, [&](const models::TensorSpec& s) {
    if (s.layer == l && s.expert == e) {
      const TensorRef& t = w.tensors[i];
      n += t.data_bytes;
      if (t.type == TensorType::kI8) n += static_cast<uint64_t>(t.shape[0]) * 4;
    }
    ++i;
  });
  return n;
}

struct Case {
  AttentionMode attention;
  RoutingMode routing;
  bool dense;
};

class ForcedRouting : public ::testing::TestWithParam<Case> {};

TEST_P(ForcedRouting, ExpertCountsAreExact) {
  auto c = testing::tiny_config();
  c.attention = GetParam().attention;
  c.routing = GetParam().routing;
  auto m = forced_model(c, testing::Quant::kExperts);
  Profiled p(c, 8);
  auto arena = testing::aligned_bytes(m.arena_bytes());
  PolicyOptions o;
  o.profiler = &p.prof;
  o.dense_experts = GetParam().dense;
  Policy pol;
  ASSERT_TRUE(Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &pol).ok());
  testing::TestObservation obs(c);
  const int chunks = 3;
  ActResult r;
  for (int i = 0; i < chunks; ++i) ASSERT_TRUE(pol.act(obs.view(c), Goal::task(i % 3), i, &r).ok());
  ASSERT_EQ(r.experts[0], 0);
  ASSERT_EQ(r.experts[1], 2);

  const uint64_t S = c.infer_steps, H = c.horizon, Tc = c.context_tokens(), T = c.total_tokens();
  const bool cached = c.attention != AttentionMode::kFull;
  // Cached: one context pass and S action passes per chunk; full: S passes over all rows.
  const uint64_t passes = cached ? 1 + S : S;
  const uint64_t ctx_tokens = cached ? Tc : S * Tc;
  EXPECT_EQ(p.prof.chunks(), static_cast<uint32_t>(chunks));
  for (int l = 0; l < c.n_layers; ++l)
    for (int e = 0; e < c.n_experts; ++e) {
      const ProfExpertStats& s = p.prof.expert(l, e);
      const bool chosen = e == 0 || e == 2;
      SCOPED_TRACE("layer " + std::to_string(l) + " expert " + std::to_string(e));
      EXPECT_EQ(s.context_tokens, chosen ? chunks * ctx_tokens : 0);
      EXPECT_EQ(s.action_tokens, chosen ? chunks * S * H : 0);
      const uint64_t calls = chosen || GetParam().dense ? chunks * passes : 0;
      EXPECT_EQ(s.calls, calls);
      const uint64_t rows_per_chunk = cached ? Tc + S * H : S * T;  // every row of every pass
      EXPECT_EQ(s.computed_tokens,
                GetParam().dense ? chunks * rows_per_chunk : s.context_tokens + s.action_tokens);
      EXPECT_EQ(s.weight_bytes, calls * expert_bytes(m.weights(), c, l, e));
      if (calls) {
        EXPECT_GT(s.ns, 0u);
      }
    }
}

INSTANTIATE_TEST_SUITE_P(Modes, ForcedRouting,
                         ::testing::Values(Case{AttentionMode::kBlock, RoutingMode::kSkill, false},
                                           Case{AttentionMode::kFull, RoutingMode::kSkill, false},
                                           Case{AttentionMode::kBlock, RoutingMode::kNoise, false},
                                           Case{AttentionMode::kCausal, RoutingMode::kSkill,
                                                true}));

TEST(Profiler, OpCallsAndTimeline) {
  auto c = testing::tiny_config();
  auto m = forced_model(c, testing::Quant::kExperts);
  Profiled p(c, 4);
  auto arena = testing::aligned_bytes(m.arena_bytes());
  PolicyOptions o;
  o.profiler = &p.prof;
  Policy pol;
  ASSERT_TRUE(Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &pol).ok());
  testing::TestObservation obs(c);
  ActResult r;
  const int chunks = 2;
  for (int i = 0; i < chunks; ++i) ASSERT_TRUE(pol.act(obs.view(c), Goal::task(0), i, &r).ok());
  const uint64_t S = c.infer_steps, L = c.n_layers;
  EXPECT_EQ(p.prof.op(ProfOp::kChunk).calls, 2u);
  EXPECT_EQ(p.prof.op(ProfOp::kVision).calls, 2u);
  EXPECT_EQ(p.prof.op(ProfOp::kSkill).calls, 2u);
  EXPECT_EQ(p.prof.op(ProfOp::kStep).calls, chunks * S);
  EXPECT_EQ(p.prof.op(ProfOp::kHead).calls, chunks * S);
  EXPECT_EQ(p.prof.op(ProfOp::kSampler).calls, chunks * (S + 1));  // + the initial noise
  EXPECT_EQ(p.prof.op(ProfOp::kAttention).calls, chunks * L * (1 + S));
  // The chunk row once per layer, plus the context rows' router in every pass.
  EXPECT_EQ(p.prof.op(ProfOp::kRouter).calls, chunks * (L + L * (1 + S)));
  EXPECT_EQ(p.prof.op(ProfOp::kExpert).calls, chunks * L * 2 * (1 + S));
  EXPECT_EQ(p.prof.op(ProfOp::kDenseFfn).calls, 0u);
  EXPECT_EQ(p.prof.dropped_events(), 0u);
  EXPECT_LE(p.prof.event_count(), chunks * Profiler::events_per_chunk(c));

  // Every event lies inside its chunk's span; steps come in order and do not overlap; the
  // leaf ops of a chunk do not overlap, so their durations sum to at most the chunk's.
  const ProfEvent* ev = p.prof.events();
  const size_t n = p.prof.event_count();
  for (uint32_t k = 0; k < chunks; ++k) {
    const ProfEvent* chunk = nullptr;
    for (size_t i = 0; i < n; ++i)
      if (ev[i].op == ProfOp::kChunk && ev[i].chunk == k) chunk = &ev[i];
    ASSERT_NE(chunk, nullptr);
    uint64_t leaves = 0, last_step_end = 0;
    int next_step = 0;
    for (size_t i = 0; i < n; ++i) {
      if (ev[i].chunk != k || ev[i].op == ProfOp::kChunk) continue;
      EXPECT_GE(ev[i].start_ns, chunk->start_ns);
      EXPECT_LE(ev[i].start_ns + ev[i].dur_ns, chunk->start_ns + chunk->dur_ns);
      if (ev[i].op == ProfOp::kStep) {
        EXPECT_EQ(ev[i].step, next_step++);
        EXPECT_GE(ev[i].start_ns, last_step_end);
        last_step_end = ev[i].start_ns + ev[i].dur_ns;
      } else {
        leaves += ev[i].dur_ns;
      }
    }
    EXPECT_EQ(next_step, static_cast<int>(S));
    EXPECT_LE(leaves, chunk->dur_ns);
  }
}

TEST(Profiler, FullLogDropsEventsButKeepsTotals) {
  auto c = testing::tiny_config();
  auto m = forced_model(c, testing::Quant::kNone);
  Profiled p(c, 1);
  auto arena = testing::aligned_bytes(m.arena_bytes());
  PolicyOptions o;
  o.profiler = &p.prof;
  Policy pol;
  ASSERT_TRUE(Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &pol).ok());
  testing::TestObservation obs(c);
  ActResult r;
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(pol.act(obs.view(c), Goal::task(0), i, &r).ok());
  EXPECT_EQ(p.prof.event_count(), p.prof.event_capacity());
  EXPECT_GT(p.prof.dropped_events(), 0u);
  EXPECT_EQ(p.prof.op(ProfOp::kChunk).calls, 3u);
  EXPECT_EQ(p.prof.expert(0, 0).calls, 3u * (1 + c.infer_steps));
  p.prof.clear();
  EXPECT_EQ(p.prof.event_count(), 0u);
  EXPECT_EQ(p.prof.expert(0, 0).calls, 0u);
}

TEST(Profiler, SameChunkWithAndWithout) {
  auto c = testing::tiny_config();
  testing::TestModel m(c, testing::Quant::kExperts);
  Profiled p(c, 2);
  auto a1 = testing::aligned_bytes(m.arena_bytes());
  auto a2 = testing::aligned_bytes(m.arena_bytes());
  PolicyOptions on;
  on.profiler = &p.prof;
  Policy off_policy, on_policy;
  ASSERT_TRUE(Policy::create(m.weights(), a1.get(), m.arena_bytes(), {}, &off_policy).ok());
  ASSERT_TRUE(Policy::create(m.weights(), a2.get(), m.arena_bytes(), on, &on_policy).ok());
  testing::TestObservation obs(c);
  ActResult r1, r2;
  ASSERT_TRUE(off_policy.act(obs.view(c), Goal::task(1), 9, &r1).ok());
  ASSERT_TRUE(on_policy.act(obs.view(c), Goal::task(1), 9, &r2).ok());
  EXPECT_EQ(0, std::memcmp(r1.actions, r2.actions, sizeof(float) * c.horizon * c.action_dim));
}

TEST(Profiler, RejectsBadSetup) {
  auto c = testing::tiny_config();
  EXPECT_EQ(Profiler::required_bytes(c, 0), 0u);
  Profiler prof;
  std::vector<uint64_t> small(4);
  EXPECT_FALSE(prof.init(c, 1, small.data(), small.size() * 8).ok());
  EXPECT_FALSE(prof.ready());
  // A profiler sized for another config is refused by Policy::create.
  auto other = c;
  other.n_layers = 3;
  Profiled p(other, 1);
  testing::TestModel m(c, testing::Quant::kNone);
  auto arena = testing::aligned_bytes(m.arena_bytes());
  PolicyOptions o;
  o.profiler = &p.prof;
  Policy pol;
  EXPECT_EQ(Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &pol).code,
            ErrorCode::kInvalidArgument);
  o.profiler = &prof;  // not initialised
  EXPECT_FALSE(Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &pol).ok());
}

}  // namespace
}  // namespace smodp::runtime
