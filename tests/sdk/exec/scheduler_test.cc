#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "smodp/sdk/action_scheduler.h"

namespace smodp::sdk {
namespace {

constexpr int64_t kMs = 1000000;
constexpr int64_t kDt = 50 * kMs;  // 20 Hz
constexpr int kDim = 2;            // dimension 0 a motion, dimension 1 a gripper command

SchedulerOptions options(MergePolicy m = MergePolicy::kReplace) {
  SchedulerOptions o;
  o.action_dim = kDim;
  o.max_horizon = 8;
  o.dt = 0.05;
  o.merge = m;
  o.hold.keep_last = {1};
  o.latency_aware = false;
  return o;
}

// Rows (base + i, gripper) for i = 0..h-1.
std::vector<float> chunk(int h, float base, float gripper = 1.0f) {
  std::vector<float> c;
  for (int i = 0; i < h; ++i) {
    c.push_back(base + i);
    c.push_back(gripper);
  }
  return c;
}

// The motion values of the next n ticks, the first at tick `from` (time from * kDt).
std::vector<float> run(ActionScheduler& s, int from, int n, int* holds = nullptr) {
  std::vector<float> out;
  float a[kDim];
  for (int k = from; k < from + n; ++k) {
    if (s.tick(k * kDt, a) == TickResult::kHold && holds) ++*holds;
    out.push_back(a[0]);
  }
  return out;
}

TEST(Scheduler, HandsOutTheChunkInOrderThenHoldsWithoutRepeatingTheMotion) {
  ActionScheduler s(options());
  s.reset(0);
  const auto c = chunk(4, 10.0f, 1.0f);
  ASSERT_EQ(s.add_chunk(c.data(), 4, 0, 2 * kMs), ChunkResult::kMerged);
  int holds = 0;
  EXPECT_EQ(run(s, 0, 4, &holds), (std::vector<float>{10, 11, 12, 13}));
  EXPECT_EQ(holds, 0);
  float a[kDim];
  for (int k = 4; k < 40; ++k) {  // a stalled policy: hold for as long as it lasts
    ASSERT_EQ(s.tick(k * kDt, a), TickResult::kHold);
    EXPECT_EQ(a[0], 0.0f) << "a hold is zero motion, not the last action again";
    EXPECT_EQ(a[1], 1.0f) << "the gripper keeps its last command";
  }
  EXPECT_EQ(s.stats().holds, 36u);
  EXPECT_EQ(s.stats().ticks, 40u);
}

TEST(Scheduler, SkipsTheActionsThatBecameStaleWhileTheChunkWasComputed) {
  ActionScheduler s(options());
  s.reset(0);
  int holds = 0;
  run(s, 0, 3, &holds);  // ticks 0-2 pass with nothing planned
  EXPECT_EQ(holds, 3);
  // Observation at tick 0 (stamped 4 ms late), answered 140 ms later, before tick 3.
  const auto c = chunk(6, 0.0f);
  ASSERT_EQ(s.add_chunk(c.data(), 6, 4 * kMs, 144 * kMs), ChunkResult::kMerged);
  EXPECT_EQ(s.stats().stale_actions, 3u);
  EXPECT_EQ(s.remaining(), 3);
  EXPECT_EQ(run(s, 3, 3), (std::vector<float>{3, 4, 5}));
  EXPECT_NEAR(s.stats().latency_ms_last, 140.0, 1e-9);
}

TEST(Scheduler, DropsAndCountsAChunkWhoseActionsAreAllStale) {
  ActionScheduler s(options());
  s.reset(0);
  const auto first = chunk(8, 100.0f);
  s.add_chunk(first.data(), 8, 0, kMs);
  run(s, 0, 5);
  const auto late = chunk(4, 0.0f);  // observation of tick 0, rows for ticks 0-3: all past
  EXPECT_EQ(s.add_chunk(late.data(), 4, 0, 251 * kMs), ChunkResult::kAllStale);
  EXPECT_EQ(s.stats().stale_chunks, 1u);
  EXPECT_EQ(s.stats().chunks, 1u);
  EXPECT_EQ(run(s, 5, 3), (std::vector<float>{105, 106, 107})) << "the plan is unchanged";
}

TEST(Scheduler, RejectsNonFiniteAndOversizedChunks) {
  ActionScheduler s(options());
  s.reset(0);
  auto c = chunk(4, 0.0f);
  c[3] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(s.add_chunk(c.data(), 4, 0, kMs), ChunkResult::kRejected);
  const auto big = chunk(9, 0.0f);
  EXPECT_EQ(s.add_chunk(big.data(), 9, 0, kMs), ChunkResult::kRejected);
  EXPECT_EQ(s.stats().rejected_chunks, 2u);
  float a[kDim];
  EXPECT_EQ(s.tick(0, a), TickResult::kHold);
}

TEST(Scheduler, ReplaceTakesTheNewChunkFromItsFirstFreshAction) {
  ActionScheduler s(options(MergePolicy::kReplace));
  s.reset(0);
  const auto a = chunk(8, 0.0f), b = chunk(8, 100.0f);
  s.add_chunk(a.data(), 8, 0, kMs);
  run(s, 0, 4);  // executed 0..3
  // b observed at tick 2, arrives before tick 4: its rows 2.. are for ticks 4..
  s.add_chunk(b.data(), 8, 2 * kDt, 2 * kDt + 90 * kMs);
  EXPECT_EQ(s.remaining(), 6);  // ticks 4..9: the new chunk's end
  EXPECT_EQ(run(s, 4, 6), (std::vector<float>{102, 103, 104, 105, 106, 107}));
}

TEST(Scheduler, TemporalEnsembleWeighsEveryPredictionForATickLikeAct) {
  SchedulerOptions o = options(MergePolicy::kTemporalEnsemble);
  o.ensemble_k = 0.5;
  ActionScheduler s(o);
  s.reset(0);
  const auto a = chunk(8, 0.0f), b = chunk(8, 100.0f), c = chunk(8, 200.0f);
  s.add_chunk(a.data(), 8, 0, kMs);            // ticks 0..7
  s.add_chunk(b.data(), 8, 2 * kDt, 2 * kDt);  // ticks 2..9
  s.add_chunk(c.data(), 8, 4 * kDt, 4 * kDt);  // ticks 4..11
  const double w1 = std::exp(-0.5), w2 = std::exp(-1.0);
  const auto got = run(s, 0, 12);
  // Tick 5: a row 5, b row 3, c row 1, weights 1, e^-0.5, e^-1 (the oldest weighs most).
  EXPECT_NEAR(got[5], (5 + w1 * 103 + w2 * 201) / (1 + w1 + w2), 1e-4);
  EXPECT_NEAR(got[3], (3 + w1 * 101) / (1 + w1), 1e-4);  // before c
  EXPECT_FLOAT_EQ(got[1], 1.0f);
  EXPECT_FLOAT_EQ(got[11], 207.0f);  // only c predicted it
}

TEST(Scheduler, BlendFadesToTheNewChunkOverBlendSteps) {
  SchedulerOptions o = options(MergePolicy::kBlend);
  o.blend_steps = 3;
  ActionScheduler s(o);
  s.reset(0);
  const auto a = chunk(8, 0.0f), b = chunk(8, 100.0f);
  s.add_chunk(a.data(), 8, 0, kMs);
  run(s, 0, 2);
  s.add_chunk(b.data(), 8, 2 * kDt, 2 * kDt + kMs);  // overlap from tick 2
  const auto got = run(s, 2, 8);
  EXPECT_NEAR(got[0], 0.75 * 2 + 0.25 * 100, 1e-4);
  EXPECT_NEAR(got[1], 0.5 * 3 + 0.5 * 101, 1e-4);
  EXPECT_NEAR(got[2], 0.25 * 4 + 0.75 * 102, 1e-4);
  EXPECT_FLOAT_EQ(got[3], 103.0f);
  EXPECT_FLOAT_EQ(got[7], 107.0f);
}

TEST(Scheduler, BlendWithoutOverlapTakesTheNewChunkAsIs) {
  ActionScheduler s(options(MergePolicy::kBlend));
  s.reset(0);
  const auto a = chunk(2, 0.0f), b = chunk(4, 100.0f);
  s.add_chunk(a.data(), 2, 0, kMs);
  run(s, 0, 3);  // ticks 0, 1 planned, 2 holds
  s.add_chunk(b.data(), 4, 3 * kDt, 3 * kDt + kMs);
  EXPECT_EQ(run(s, 3, 4), (std::vector<float>{100, 101, 102, 103}));
}

TEST(Scheduler, RequestsWhenFewActionsRemainAndOnlyOneAtATime) {
  SchedulerOptions o = options();
  o.threshold_actions = 3;
  ActionScheduler s(o);
  s.reset(0);
  EXPECT_TRUE(s.should_request(0)) << "nothing planned";
  s.on_request(0);
  EXPECT_FALSE(s.should_request(kMs)) << "one in flight";
  const auto c = chunk(8, 0.0f);
  s.add_chunk(c.data(), 8, 0, 10 * kMs);
  EXPECT_FALSE(s.request_in_flight());
  float a[kDim];
  int k = 0;
  for (; !s.should_request(k * kDt); ++k) s.tick(k * kDt, a);
  EXPECT_EQ(k, 5);  // 8 - 5 = 3 remain
  EXPECT_EQ(s.remaining(), 3);
  EXPECT_EQ(s.stats().requests, 1u);
}

TEST(Scheduler, ThresholdInSecondsAndMeasuredLatency) {
  SchedulerOptions o = options();
  o.threshold_seconds = 0.1;  // 2 actions at 20 Hz
  o.latency_aware = true;
  ActionScheduler s(o);
  s.reset(0);
  EXPECT_EQ(s.threshold(), 2);
  const auto c = chunk(8, 0.0f);
  s.add_chunk(c.data(), 8, 0, 120 * kMs);  // 120 ms: 3 more ticks
  EXPECT_EQ(s.threshold(), 5);
}

TEST(Scheduler, AStalledPolicyIsAskedAgainAfterTheTimeoutAndARestartedOneResumes) {
  SchedulerOptions o = options();
  o.threshold_actions = 2;
  o.request_timeout = 0.5;
  ActionScheduler s(o);
  s.reset(0);
  const auto c = chunk(4, 0.0f);
  ASSERT_TRUE(s.should_request(0));
  s.on_request(0);
  s.add_chunk(c.data(), 4, 0, 10 * kMs);
  float a[kDim];
  int holds = 0;
  int k = 0;
  int64_t asked = -1;
  for (; k < 40; ++k) {
    if (s.should_request(k * kDt)) {
      if (asked >= 0) break;  // the second request: only after the timeout
      s.on_request(k * kDt);
      asked = k;
    }
    if (s.tick(k * kDt, a) == TickResult::kHold) ++holds;
  }
  EXPECT_EQ(asked, 2);   // 2 remain after ticks 0, 1
  EXPECT_EQ(k, 2 + 11);  // 0.5 s later (10 ticks), on the first tick past it
  EXPECT_EQ(s.stats().request_timeouts, 1u);
  EXPECT_EQ(holds, k - 4);
  s.on_request(k * kDt);  // the restarted node answers this one
  const auto d = chunk(4, 50.0f);
  EXPECT_EQ(s.add_chunk(d.data(), 4, k * kDt, k * kDt + 20 * kMs), ChunkResult::kMerged);
  EXPECT_EQ(run(s, k, 4), (std::vector<float>{50, 51, 52, 53}));
}

TEST(Scheduler, ATickCalledLateDropsTheTicksItMissed) {
  ActionScheduler s(options());
  s.reset(0);
  const auto c = chunk(8, 0.0f);
  s.add_chunk(c.data(), 8, 0, kMs);
  float a[kDim];
  s.tick(0, a);
  s.tick(3 * kDt + 10 * kMs, a);  // the controller overran: ticks 1, 2 are gone
  EXPECT_EQ(a[0], 3.0f);
  s.tick(3 * kDt + 20 * kMs, a);  // the same tick again: the next action, not a repeat
  EXPECT_EQ(a[0], 4.0f);
}

TEST(Scheduler, BadOptionsAreRefusedWithTheReason) {
  SchedulerOptions o = options();
  o.max_horizon = 0;
  EXPECT_EQ(validate(o), "max_horizon must be > 0");
  o = options();
  o.dt = 0;
  EXPECT_THROW(ActionScheduler{o}, std::invalid_argument);
  o = options();
  o.hold.keep_last = {5};
  EXPECT_NE(validate(o).find("keep_last"), std::string::npos);
  MergePolicy m;
  EXPECT_TRUE(parse_merge_policy("temporal_ensemble", &m));
  EXPECT_EQ(m, MergePolicy::kTemporalEnsemble);
  EXPECT_FALSE(parse_merge_policy("average", &m));
}

}  // namespace
}  // namespace smodp::sdk
