// A fixed pool of worker threads created with a policy. act() splits its large linears and
// convolutions into one contiguous range of output channels per thread; every output is
// computed by the same code in the same order whichever thread runs it, so results are
// bit-identical for any thread count.
//
// The parts of a run() are claimed, not assigned: the calling thread takes part 0 and then
// every part no worker has claimed yet, so a worker the OS has descheduled (a loaded robot
// computer, other processes on the cores) costs nothing unless it already holds a part.
// Which thread runs a part never changes what the part computes.
//
// Workers spin while a chunk is being computed (an act() call lasts milliseconds, too short
// to sleep and wake per op) and sleep on a condition variable between calls: act() wakes them
// once at its start (one futex call) and lets them sleep at its end. A wait that outlasts a
// few thousand pauses yields the core instead (more threads than free cores). No heap use
// after construction.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

namespace smodp::runtime::exec {

class ThreadPool {
 public:
  // part runs on thread `part` of `parts` (part 0 is the calling thread).
  using Fn = void (*)(void* ctx, int part, int parts);

  // threads >= 2: threads - 1 workers are started here.
  explicit ThreadPool(int threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int size() const { return threads_; }

  // Between begin() and end(), run() may be called; workers spin instead of sleeping.
  void begin();
  void end();

  // Runs fn(ctx, p, size()) for every p in [0, size()), each part once, on whichever thread
  // claims it (part 0 on the caller), and returns when all are done.
  void run(Fn fn, void* ctx);

  // Parts of the runs so far that a worker, not the caller, ran (for tests and profiling).
  uint64_t parts_run_by_workers() const { return by_workers_.load(std::memory_order_relaxed); }

 private:
  void work();
  // Claims the next unclaimed part of the current run: its index, or -1 when none is left.
  int claim();
  void run_part(int part, bool worker);

  // Fixed before the first worker starts: workers read it while the constructor is still
  // starting the others, so it cannot be workers_.size().
  const int threads_;
  std::vector<std::thread> workers_;
  // The current run's generation (high 32 bits) and next unclaimed part (low 32 bits), one word
  // so a claim cannot take a part of a run that has already been replaced by the next one.
  std::atomic<uint64_t> ticket_{0};
  std::atomic<int> done_{0};
  std::atomic<uint64_t> by_workers_{0};
  std::atomic<bool> active_{false};
  bool stop_ = false;  // guarded by mutex_
  Fn fn_ = nullptr;
  void* ctx_ = nullptr;
  std::mutex mutex_;
  std::condition_variable wake_;
};

// The half-open range [*begin, *end) of n items that part p of `parts` takes, with boundaries
// on multiples of `align` (the kernels' output blocks) so no block is split.
inline void split_range(int n, int part, int parts, int align, int* begin, int* end) {
  const int blocks = (n + align - 1) / align;
  const int b0 = static_cast<int>(static_cast<int64_t>(blocks) * part / parts);
  const int b1 = static_cast<int>(static_cast<int64_t>(blocks) * (part + 1) / parts);
  *begin = b0 * align < n ? b0 * align : n;
  *end = b1 * align < n ? b1 * align : n;
}

}  // namespace smodp::runtime::exec
