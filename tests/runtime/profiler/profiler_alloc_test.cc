// Profiling must keep act() allocation-free: this binary counts every heap allocation (malloc
// and operator new are replaced) while profiled chunks run, in every routing mode.
#include <gtest/gtest.h>

#include <cstdlib>
#include <vector>

#include "common/alloc_counter.h"
#include "smodp/runtime/policy.h"
#include "smodp/runtime/profiler.h"
#include "test_model.h"

namespace smodp::runtime {
namespace {

TEST(ProfilerAlloc, CounterCounts) {
  if (!SMODP_COUNT_ALLOCS) GTEST_SKIP() << "not counted under AddressSanitizer";
  g_allocs = 0;
  g_counting = true;
  auto* v = new std::vector<int>(10);
  g_counting = false;
  delete v;
  EXPECT_GE(g_allocs.load(), 2);
}

TEST(ProfilerAlloc, ProfiledActNeverAllocates) {
  if (!SMODP_COUNT_ALLOCS) GTEST_SKIP() << "not counted under AddressSanitizer";
  for (auto rt :
       {models::RoutingMode::kSkill, models::RoutingMode::kNoise, models::RoutingMode::kDense})
    for (auto a : {models::AttentionMode::kBlock, models::AttentionMode::kFull}) {
      auto c = testing::tiny_config();
      c.routing = rt;
      c.attention = a;
      testing::TestModel m(c, testing::Quant::kExperts);
      std::vector<uint64_t> mem(Profiler::required_bytes(c, 2) / 8 + 1);
      Profiler prof;
      ASSERT_TRUE(prof.init(c, 2, mem.data(), mem.size() * 8).ok());
      auto arena = testing::aligned_bytes(m.arena_bytes());
      PolicyOptions o;
      o.profiler = &prof;
      Policy p;
      ASSERT_TRUE(Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &p).ok());
      testing::TestObservation obs(c);
      const Observation ov = obs.view(c);
      ActResult r;
      Status s;
      g_allocs = 0;
      g_counting = true;
      for (int i = 0; i < 5 && s.ok(); ++i)  // past the log's capacity: dropping is free too
        s = p.act(ov, Goal::task(i % 3), static_cast<uint64_t>(i), &r);
      prof.clear();
      g_counting = false;
      ASSERT_TRUE(s.ok()) << s.message;
      EXPECT_GT(prof.ready(), 0);
      EXPECT_EQ(g_allocs.load(), 0) << models::to_string(rt) << "/" << models::to_string(a);
    }
}

}  // namespace
}  // namespace smodp::runtime
