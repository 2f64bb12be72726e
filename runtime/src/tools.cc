#include "smodp/runtime/tools.h"

#include <sys/resource.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

#include "kernels/kernels.h"

namespace smodp::runtime {

namespace {

// The calling thread's CPU time, not wall time: on a shared or loaded machine the thread is
// descheduled part of the time, and the floor should describe the core while it runs.
struct Clock {
  using time_point = double;
  static double now() {
#if defined(__linux__)
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
#else
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
#endif
  }
};

double seconds_since(double t0) {
  return Clock::now() - t0;
}

// Eight independent sums so the loop is limited by loads, not by one add chain; the compiler
// vectorises it with the baseline SIMD of the target.
uint64_t read_words(const uint64_t* p, size_t n) {
  uint64_t s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  size_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int j = 0; j < 8; ++j) s[j] += p[i + j];
  for (; i < n; ++i) s[0] += p[i];
  return s[0] ^ s[1] ^ s[2] ^ s[3] ^ s[4] ^ s[5] ^ s[6] ^ s[7];
}

volatile uint64_t g_sink;

}  // namespace

double measure_read_bandwidth(const void* buffer, size_t bytes) {
  const size_t words = bytes / sizeof(uint64_t);
  if (!buffer || words == 0) return 0.0;
  const uint64_t* p = static_cast<const uint64_t*>(buffer);
  g_sink = read_words(p, words);  // warm-up: page walks and TLB
  double best = 0.0;
  const double start = Clock::now();
  // At least 5 passes, and at least 0.2 s so small buffers are timed above clock resolution.
  for (int pass = 0; pass < 5 || seconds_since(start) < 0.2; ++pass) {
    const double t0 = Clock::now();
    g_sink = read_words(p, words);
    const double dt = seconds_since(t0);
    if (dt > 0) {
      const double gbs = double(words * sizeof(uint64_t)) / dt * 1e-9;
      if (gbs > best) best = gbs;
    }
  }
  return best;
}

double measure_i8_mac_rate(KernelPath path) {
  path = resolve_kernel_path(path);
  // One block of 16 channels in the packed layout (its bytes are any int8 values), 16 KiB.
  const int rows = 10, in = 1024, out = 16;
  std::vector<int8_t> a(size_t(rows) * in), w(size_t(out) * in);
  for (size_t i = 0; i < a.size(); ++i) a[i] = int8_t(int(i * 37 % 255) - 127);
  for (size_t i = 0; i < w.size(); ++i) w[i] = int8_t(int(i * 91 % 255) - 127);
  std::vector<float> sa(rows, 0.01f), sw(out, 0.02f), y(size_t(rows) * out);
  auto run = [&] {
    kernels::linear_i8(path, a.data(), sa.data(), rows, in, w.data(), sw.data(), in, in, out,
                       nullptr, y.data(), out, false);
  };
  run();
  const double macs_per_call = double(rows) * in * out;
  double best = 0.0;
  for (int trial = 0; trial < 5; ++trial) {
    long calls = 0;
    const double t0 = Clock::now();
    double dt = 0;
    // Batches of calls between clock reads keep the clock's cost out of the measurement.
    do {
      for (int i = 0; i < 64; ++i) run();
      calls += 64;
      dt = seconds_since(t0);
    } while (dt < 0.04);
    const double rate = macs_per_call * double(calls) / dt;
    if (rate > best) best = rate;
  }
  // Keep the results observable so the calls cannot be optimised away.
  float check = 0;
  for (float v : y) check += v;
  uint32_t bits;
  std::memcpy(&bits, &check, sizeof(bits));
  g_sink = bits;
  return best;
}

double measure_i8_peak_rate(KernelPath path) {
  path = resolve_kernel_path(path);
  const int macs = kernels::i8_peak_macs_per_iteration(path);
  if (macs == 0) return measure_i8_mac_rate(path);
  // 4096 iterations are 50k-100k instructions: long enough that the clock read is noise, short
  // enough that a trial can stop near 0.04 s.
  const long batch = 4096;
  kernels::i8_peak_loop(path, batch);
  double best = 0.0;
  for (int trial = 0; trial < 5; ++trial) {
    long iters = 0;
    const double t0 = Clock::now();
    double dt = 0;
    do {
      kernels::i8_peak_loop(path, batch);
      iters += batch;
      dt = seconds_since(t0);
    } while (dt < 0.04);
    const double rate = double(macs) * double(iters) / dt;
    if (rate > best) best = rate;
  }
  return best;
}

ProcessMemory process_memory(int pid) {
  ProcessMemory m;
  char path[64];
  if (pid > 0)
    std::snprintf(path, sizeof path, "/proc/%d/status", pid);
  else
    std::snprintf(path, sizeof path, "/proc/self/status");
  if (FILE* f = std::fopen(path, "r")) {
    char line[256];
    unsigned long long kb = 0;
    while (std::fgets(line, sizeof line, f)) {
      if (std::sscanf(line, "VmHWM: %llu kB", &kb) == 1) m.peak_rss = kb * 1024;
      if (std::sscanf(line, "VmRSS: %llu kB", &kb) == 1) m.rss = kb * 1024;
    }
    std::fclose(f);
  }
  if (m.peak_rss == 0 && pid <= 0) {  // no /proc: getrusage's maximum resident set (KiB)
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) == 0) m.peak_rss = static_cast<uint64_t>(ru.ru_maxrss) * 1024;
  }
  return m;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  size_t rank = static_cast<size_t>(std::ceil(q * static_cast<double>(v.size())));
  rank = std::min(std::max<size_t>(rank, 1), v.size());
  return v[rank - 1];
}

}  // namespace smodp::runtime
