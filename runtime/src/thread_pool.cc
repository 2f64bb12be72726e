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

ThreadPool::ThreadPool(int threads) {
  workers_.reserve(threads > 1 ? threads - 1 : 0);
  for (int i = 1; i < threads; ++i) workers_.emplace_back([this, i] { work(i); });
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

void ThreadPool::run(Fn fn, void* ctx) {
  fn_ = fn;
  ctx_ = ctx;
  pending_.store(static_cast<int>(workers_.size()), std::memory_order_relaxed);
  // The release publishes fn_ and ctx_ to the workers' acquire of the generation.
  generation_.fetch_add(1, std::memory_order_release);
  fn(ctx, 0, size());
  int spins = 0;
  while (pending_.load(std::memory_order_acquire) != 0) cpu_relax(&spins);
}

void ThreadPool::work(int index) {
  uint64_t seen = 0;
  for (;;) {
    uint64_t g;
    int spins = 0;
    while ((g = generation_.load(std::memory_order_acquire)) == seen) {
      if (active_.load(std::memory_order_relaxed)) {
        cpu_relax(&spins);
        continue;
      }
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] {
        return stop_ || active_.load(std::memory_order_relaxed) ||
               generation_.load(std::memory_order_acquire) != seen;
      });
      if (stop_) return;
    }
    seen = g;
    fn_(ctx_, index, size());
    pending_.fetch_sub(1, std::memory_order_release);
  }
}

}  // namespace smodp::runtime::exec
