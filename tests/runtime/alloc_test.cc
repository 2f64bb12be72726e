// act() must not touch the heap: this binary replaces operator new/delete and malloc & co with
// counting versions and runs many chunks of every mode.
#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

#include "common/alloc_counter.h"
#include "smodp/runtime/policy.h"
#include "test_model.h"

namespace smodp::runtime {
namespace {

void noop_noise(void*, const float*, int, int) {}
void noop_step(void*, int, int, const float*, const float*, int, int) {}

TEST(Alloc, CountingReallyCounts) {
  if (!SMODP_COUNT_ALLOCS) GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  g_allocs = 0;
  g_counting = true;
  auto* v = new std::vector<int>(100);
  g_counting = false;
  delete v;
  EXPECT_GE(g_allocs.load(), 2);
}

// Eight chunks and one refused call of a model of `c` and `q`, counted from the first act().
void expect_act_allocation_free(const models::ModelConfig& c, testing::Quant q,
                                const std::string& what) {
  testing::TestModel m(c, q);
  auto arena = testing::aligned_bytes(m.arena_bytes());
  TraceSink sink;
  sink.on_noise = noop_noise;
  sink.on_step = noop_step;
  PolicyOptions o;
  o.trace = &sink;
  // The thread pool is created with the policy; act() then wakes it without allocating.
  o.threads = q == testing::Quant::kExperts || q == testing::Quant::kExpertsInt4 ? 2 : 1;
  Policy p;
  ASSERT_TRUE(Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &p).ok()) << what;
  testing::TestObservation obs(c);
  const Observation ov = obs.view(c);
  ActResult r;
  Status s;
  g_allocs = 0;
  g_counting = true;
  for (int i = 0; i < 8; ++i) {
    s = p.act(ov, Goal::task(i % 3), static_cast<uint64_t>(i), &r);
    if (!s.ok()) break;
  }
  // Errors must not allocate either.
  const Status bad = p.act(ov, Goal::task(7), 1, &r);
  p.reset();
  g_counting = false;
  ASSERT_TRUE(s.ok()) << s.message;
  EXPECT_EQ(bad.code, ErrorCode::kUnknownTask);
  EXPECT_EQ(g_allocs.load(), 0) << what;
}

TEST(Alloc, ActNeverAllocates) {
  if (!SMODP_COUNT_ALLOCS) GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  for (auto a : {models::AttentionMode::kBlock, models::AttentionMode::kFull})
    for (auto rt :
         {models::RoutingMode::kSkill, models::RoutingMode::kNoise, models::RoutingMode::kDense})
      for (bool film : {false, true}) {
        auto c = testing::tiny_config();
        c.attention = a;
        c.routing = rt;
        c.goal_film = film;
        const std::string what = std::string(models::to_string(a)) + "/" + models::to_string(rt) +
                                 (film ? "/goal_film" : "");
        for (auto q : {testing::Quant::kNone, testing::Quant::kExperts, testing::Quant::kAll,
                       testing::Quant::kExpertsInt4})
          expect_act_allocation_free(c, q, what);
      }
}

}  // namespace
}  // namespace smodp::runtime
