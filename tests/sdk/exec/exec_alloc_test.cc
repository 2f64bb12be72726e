// The scheduler and the limits run on a robot's control thread: after construction neither may
// touch the heap. This binary counts every malloc and operator new while they run.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <vector>

#include "common/alloc_counter.h"
#include "smodp/sdk/action_limits.h"
#include "smodp/sdk/action_scheduler.h"

namespace smodp::sdk {
namespace {

TEST(ExecAlloc, CountingReallyCounts) {
  if (!SMODP_COUNT_ALLOCS) GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  g_allocs = 0;
  g_counting = true;
  auto* v = new std::vector<int>(100);
  g_counting = false;
  delete v;
  EXPECT_GE(g_allocs.load(), 2);
}

TEST(ExecAlloc, SchedulerAndLimitsNeverAllocateInSteadyState) {
  if (!SMODP_COUNT_ALLOCS) GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  constexpr int H = 16, A = 7;
  constexpr int64_t kDt = 50000000;
  std::vector<float> chunk(H * A), bad(H * A, 0.0f);
  bad[5] = std::nanf("");
  for (auto m : {MergePolicy::kReplace, MergePolicy::kTemporalEnsemble, MergePolicy::kBlend}) {
    SchedulerOptions so;
    so.action_dim = A;
    so.max_horizon = H;
    so.merge = m;
    so.threshold_actions = 8;
    so.hold.keep_last = {6};
    ActionScheduler s(so);
    LimitsOptions lo;
    lo.action_dim = A;
    lo.min.assign(A, -1.0f);
    lo.max.assign(A, 1.0f);
    lo.max_step.assign(A, 0.2f);
    lo.hold.keep_last = {6};
    ActionLimits l(lo);
    float a[A];
    g_allocs = 0;
    g_counting = true;
    s.reset(0);
    int64_t pending = -1;
    int answered = 0;
    for (int k = 0; k < 2000; ++k) {
      const int64_t now = k * kDt;
      // A chunk arrives three ticks after its request; every 5th is late, every 7th bad.
      if (pending >= 0 && now - pending >= 3 * kDt) {
        for (int i = 0; i < H * A; ++i) chunk[i] = 0.01f * ((k + i) % 97) - 0.4f;
        const float* c = ++answered % 7 == 0 ? bad.data() : chunk.data();
        s.add_chunk(c, H, answered % 5 == 0 ? pending - 20 * kDt : pending, now);
        pending = -1;
      }
      if (s.should_request(now)) {
        s.on_request(now);
        pending = now;
      }
      s.tick(now, a);
      l.apply(a, a);
    }
    g_counting = false;
    EXPECT_EQ(g_allocs.load(), 0) << to_string(m);
    EXPECT_GT(s.stats().chunks, 50u);
    EXPECT_GT(s.stats().holds, 0u);
    EXPECT_GT(s.stats().stale_chunks, 0u);
    EXPECT_GT(s.stats().rejected_chunks, 0u);
    EXPECT_GT(l.stats().clipped, 0u);
  }
}

}  // namespace
}  // namespace smodp::sdk
