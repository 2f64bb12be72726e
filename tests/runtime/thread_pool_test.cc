// The thread pool act() splits its linears and convolutions over: every part of every run
// runs exactly once, whichever thread claims it, including when the workers are asleep or
// busy, and workers do take parts while the caller is occupied.
#include "thread_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

namespace smodp::runtime::exec {
namespace {

struct Counts {
  std::vector<std::atomic<int>> runs;
  explicit Counts(int n) : runs(n) {}
};

void count_part(void* ctx, int part, int parts) {
  auto* c = static_cast<Counts*>(ctx);
  ASSERT_EQ(parts, static_cast<int>(c->runs.size()));
  c->runs[part].fetch_add(1, std::memory_order_relaxed);
}

TEST(ThreadPool, EveryPartRunsOncePerRunForAnyThreadCount) {
  for (int threads = 2; threads <= 4; ++threads) {
    ThreadPool pool(threads);
    Counts c(threads);
    pool.begin();
    const int kRuns = 2000;
    for (int i = 0; i < kRuns; ++i) pool.run(count_part, &c);
    pool.end();
    for (int p = 0; p < threads; ++p) EXPECT_EQ(c.runs[p].load(), kRuns) << threads << " " << p;
  }
}

TEST(ThreadPool, RunsWithSleepingWorkersOnTheCallersThread) {
  // Outside begin()/end() the workers sleep and nothing wakes them: the caller claims every
  // part itself instead of waiting for them.
  ThreadPool pool(3);
  Counts c(3);
  for (int i = 0; i < 100; ++i) pool.run(count_part, &c);
  for (int p = 0; p < 3; ++p) EXPECT_EQ(c.runs[p].load(), 100);
}

struct Handoff {
  std::atomic<bool> part1_started{false};
  std::atomic<bool> part1_on_caller{false};
  std::thread::id caller;
};

// Part 0 (always the caller's) waits until part 1 has started: only a worker can start it
// meanwhile. The wait is bounded, so a machine that never schedules the worker fails the test
// instead of hanging it.
void handoff_part(void* ctx, int part, int) {
  auto* h = static_cast<Handoff*>(ctx);
  if (part == 1) {
    h->part1_on_caller = std::this_thread::get_id() == h->caller;
    h->part1_started = true;
    return;
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!h->part1_started && std::chrono::steady_clock::now() < deadline)
    std::this_thread::yield();
}

TEST(ThreadPool, AWorkerTakesAPartWhileTheCallerIsBusy) {
  ThreadPool pool(2);
  Handoff h;
  h.caller = std::this_thread::get_id();
  pool.begin();
  pool.run(handoff_part, &h);
  pool.end();
  EXPECT_TRUE(h.part1_started.load());
  EXPECT_FALSE(h.part1_on_caller.load());
  EXPECT_EQ(pool.parts_run_by_workers(), 1u);
}

TEST(ThreadPool, SplitRangeCoversEveryItemOnceOnBlockBoundaries) {
  for (int n : {0, 1, 15, 16, 17, 100, 513})
    for (int parts = 1; parts <= 5; ++parts) {
      int next = 0;
      for (int p = 0; p < parts; ++p) {
        int b, e;
        split_range(n, p, parts, 16, &b, &e);
        EXPECT_EQ(b, next);
        EXPECT_TRUE(b % 16 == 0 || b == n);
        EXPECT_LE(b, e);
        next = e;
      }
      EXPECT_EQ(next, n);
    }
}

}  // namespace
}  // namespace smodp::runtime::exec
