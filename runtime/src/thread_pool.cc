#include "thread_pool.h"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace smodp::runtime::exec {
namespace {

// Spins with a pause for a while, then yields the core: with more threads than free cores
// a pure spin would keep the thread it waits for off the CPU.
constexpr int kSpinsBeforeYield = 2048;

inline void cpu_relax(int* spins) {
  if (++*spins > kSpinsBeforeYield) {
    std::this_thread::yield();
    return;
  }
#if defined(__x86_64__)
  _mm_pause();
#elif defined(__aarch64__)
  asm volatile("yield" ::: "memory");
#endif
}

}  // namespace

ThreadPool::ThreadPool(int threads) : threads_(threads > 1 ? threads : 1) {
  // The first run's ticket: generation 1, and no part left to claim until run() publishes one.
  ticket_.store(uint64_t{0xffffffffu}, std::memory_order_relaxed);
  workers_.reserve(threads > 1 ? threads - 1 : 0);
  for (int i = 1; i < threads; ++i) workers_.emplace_back([this] { work(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
    active_.store(false, std::memory_order_relaxed);
  }
  wake_.notify_all();
  for (auto& t : workers_) t.join();
}

void ThreadPool::begin() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    active_.store(true, std::memory_order_relaxed);
  }
  wake_.notify_all();
}

void ThreadPool::end() {
  active_.store(false, std::memory_order_relaxed);
}

int ThreadPool::claim() {
  uint64_t t = ticket_.load(std::memory_order_acquire);
  for (;;) {
    const uint32_t part = static_cast<uint32_t>(t);
    if (part >= static_cast<uint32_t>(size())) return -1;
    // acq_rel: the claim reads fn_ and ctx_ as the release that published this ticket left
    // them; compare_exchange refreshes t when another thread claimed first.
    if (ticket_.compare_exchange_weak(t, t + 1, std::memory_order_acq_rel,
                                      std::memory_order_acquire))
      return static_cast<int>(part);
  }
}

void ThreadPool::run_part(int part, bool worker) {
  fn_(ctx_, part, size());
  if (worker) by_workers_.fetch_add(1, std::memory_order_relaxed);
  done_.fetch_add(1, std::memory_order_release);
}

void ThreadPool::run(Fn fn, void* ctx) {
  // Every part of the previous run is done (run() waited for it), so no thread reads fn_ or
  // ctx_ now: a worker reads them only after claiming a part of the run being published.
  fn_ = fn;
  ctx_ = ctx;
  done_.store(0, std::memory_order_relaxed);
  const uint64_t gen = (ticket_.load(std::memory_order_relaxed) >> 32) + 1;
  // Part 0 is the caller's: the published ticket starts at part 1. The release publishes
  // fn_, ctx_ and the reset of done_ to the workers' claims.
  ticket_.store(gen << 32 | 1u, std::memory_order_release);
  run_part(0, false);
  for (int p; (p = claim()) >= 0;) run_part(p, false);
  int spins = 0;
  while (done_.load(std::memory_order_acquire) != size()) cpu_relax(&spins);
}

void ThreadPool::work() {
  for (;;) {
    int spins = 0;
    int part;
    while ((part = claim()) < 0) {
      if (active_.load(std::memory_order_relaxed)) {
        cpu_relax(&spins);
        continue;
      }
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] {
        return stop_ || active_.load(std::memory_order_relaxed) ||
               static_cast<uint32_t>(ticket_.load(std::memory_order_relaxed)) <
                   static_cast<uint32_t>(size());
      });
      if (stop_) return;
    }
    run_part(part, true);
  }
}

}  // namespace smodp::runtime::exec
