// Kernel micro-benchmarks: linear_i8 and linear_i4 per path and linear_f32 on the paper's expert
// shapes, plus the machine floor (read bandwidth, int8 MAC rate) measured in the same run.
//
// "warm" runs keep one weight matrix, which then sits in the last-level cache after the first
// call; "cold" runs cycle through copies totalling 256 MiB so every call streams its weights
// from DRAM, as a 400M-parameter model does on a real robot computer.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "kernels/kernels.h"
#include "smodp/runtime/kernels.h"
#include "smodp/runtime/tools.h"

namespace smodp::runtime::kernels {
namespace {

constexpr size_t kColdBytes = size_t(256) << 20;

struct Shape {
  const char* name;
  int rows, in, out;
};
// Paper config: D = 1024, 10 action tokens through an expert's fc1 (1024 -> 7680) and fc2
// (7680 -> 1024), and the 34-token context pass of the same fc1.
const Shape kShapes[] = {
    {"fc1_t10", 10, 1024, 7680},
    {"fc2_t10", 10, 7680, 1024},
    {"fc1_t34", 34, 1024, 7680},
    // The edge config's attention projections: action rows, and all rows of a chunk.
    {"edge_qkv_t10", 10, 256, 256},
    {"edge_qkv_t45", 45, 256, 256},
    // The edge config's expert layers for the 10 action rows.
    {"edge_fc1_t10", 10, 256, 512},
    {"edge_fc2_t10", 10, 512, 256}};

int copies_for(size_t bytes_per_copy, bool cold) {
  return cold ? int((kColdBytes + bytes_per_copy - 1) / bytes_per_copy) : 1;
}

void set_counters(benchmark::State& state, const Shape& s, size_t weight_bytes, size_t act_bytes) {
  const double macs = double(s.rows) * s.in * s.out;
  const double bytes = double(weight_bytes) + double(act_bytes) + 4.0 * s.rows * s.out;
  state.counters["MAC/s"] = benchmark::Counter(macs, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["B/s"] = benchmark::Counter(bytes, benchmark::Counter::kIsIterationInvariantRate,
                                             benchmark::Counter::OneK::kIs1024);
  // Weight bytes alone, in 1e9 units: the figure to hold against the read-bandwidth floor.
  state.counters["wGB/s"] = benchmark::Counter(double(weight_bytes) * 1e-9,
                                               benchmark::Counter::kIsIterationInvariantRate);
}

void bm_linear_i8(benchmark::State& state, KernelPath path, Shape s, bool cold) {
  if (!kernel_path_supported(path)) {
    state.SkipWithError("path not supported on this CPU");
    return;
  }
  std::mt19937 rng(1);
  std::uniform_int_distribution<int> d(-127, 127);
  // The packed layout's size: channels in whole blocks of 16 (the values are random either way).
  const int stride = (s.in + 63) & ~63;
  const size_t wbytes = size_t((s.out + 15) / 16 * 16) * stride;
  const int copies = copies_for(wbytes, cold);
  std::vector<int8_t> w(wbytes * copies), a(size_t(s.rows) * stride);
  for (auto& v : w) v = int8_t(d(rng));
  for (auto& v : a) v = int8_t(d(rng));
  std::vector<float> sa(s.rows, 0.01f), sw(s.out, 0.001f), bias(s.out, 0.5f);
  std::vector<float> y(size_t(s.rows) * s.out);
  int c = 0;
  for (auto _ : state) {
    linear_i8(path, a.data(), sa.data(), s.rows, stride, w.data() + wbytes * c, sw.data(), stride,
              s.in, s.out, bias.data(), y.data(), s.out, false);
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
    if (++c == copies) c = 0;
  }
  set_counters(state, s, wbytes + 4 * size_t(s.out), a.size() + 4 * size_t(s.rows));
}

// int4 weights with a scale per 32 inputs (models/int4_layout.h): half the int8 bytes plus the
// scales. Random bytes are valid nibbles except -8, which the kernels never see in a file but
// compute with the same cost.
void bm_linear_i4(benchmark::State& state, KernelPath path, Shape s, bool cold) {
  if (!kernel_path_supported(path)) {
    state.SkipWithError("path not supported on this CPU");
    return;
  }
  std::mt19937 rng(1);
  std::uniform_int_distribution<int> d(0, 255), da(-127, 127);
  const int groups = (s.in + 31) / 32, stride = 16 * groups, channels = (s.out + 15) / 16 * 16;
  const size_t wbytes = size_t(channels) * stride, nscales = size_t(channels) * groups;
  const int copies = copies_for(wbytes + 4 * nscales, cold);
  std::vector<uint8_t> w(wbytes * copies);
  std::vector<float> sw(nscales * copies, 0.001f);
  std::vector<int8_t> a(size_t(s.rows) * ((s.in + 63) & ~63));
  for (auto& v : w) v = uint8_t(d(rng));
  for (auto& v : a) v = int8_t(da(rng));
  std::vector<float> sa(s.rows, 0.01f), bias(s.out, 0.5f), y(size_t(s.rows) * s.out);
  int c = 0;
  for (auto _ : state) {
    linear_i4(path, a.data(), sa.data(), s.rows, (s.in + 63) & ~63, w.data() + wbytes * c,
              sw.data() + nscales * c, stride, s.in, s.out, bias.data(), y.data(), s.out, false);
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
    if (++c == copies) c = 0;
  }
  set_counters(state, s, wbytes + 4 * nscales, a.size() + 4 * size_t(s.rows));
}

void bm_linear_f32(benchmark::State& state, KernelPath path, Shape s, bool cold) {
  if (!kernel_path_supported(path)) {
    state.SkipWithError("path not supported on this CPU");
    return;
  }
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> d(-1.0f, 1.0f);
  const size_t wfloats = size_t(s.out) * s.in;
  const int copies = copies_for(wfloats * 4, cold);
  std::vector<float> w(wfloats * copies), x(size_t(s.rows) * s.in), bias(s.out, 0.5f);
  for (auto& v : w) v = d(rng);
  for (auto& v : x) v = d(rng);
  std::vector<float> y(size_t(s.rows) * s.out);
  int c = 0;
  for (auto _ : state) {
    linear_f32(path, x.data(), s.rows, s.in, w.data() + wfloats * c, s.in, s.out, bias.data(),
               y.data(), s.out, false);
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
    if (++c == copies) c = 0;
  }
  set_counters(state, s, wfloats * 4, x.size() * 4);
}

void bm_quantize_rows(benchmark::State& state, int rows, int cols) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> d(-3.0f, 3.0f);
  std::vector<float> x(size_t(rows) * cols), s(rows);
  for (auto& v : x) v = d(rng);
  const int stride = (cols + 63) & ~63;
  std::vector<int8_t> q(size_t(rows) * stride);
  for (auto _ : state) {
    quantize_rows_i8(x.data(), rows, cols, cols, q.data(), stride, s.data());
    benchmark::DoNotOptimize(q.data());
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(x.size() * 4 + q.size()));
}

// The floor. These time themselves; one iteration reports the measured figure.
void bm_read_bandwidth(benchmark::State& state) {
  std::vector<uint64_t> buf(kColdBytes / 8);
  for (size_t i = 0; i < buf.size(); ++i) buf[i] = i;  // touch every page first
  double gbs = 0;
  for (auto _ : state) gbs = measure_read_bandwidth(buf.data(), kColdBytes);
  state.counters["GB/s"] = gbs;
}

void bm_i8_mac_rate(benchmark::State& state, KernelPath path) {
  if (!kernel_path_supported(path)) {
    state.SkipWithError("path not supported on this CPU");
    return;
  }
  double rate = 0;
  for (auto _ : state) rate = measure_i8_mac_rate(path);
  state.counters["GMAC/s"] = rate * 1e-9;
}

void bm_i8_peak_rate(benchmark::State& state, KernelPath path) {
  double rate = 0;
  for (auto _ : state) rate = measure_i8_peak_rate(path);
  state.counters["GMAC/s"] = rate * 1e-9;
}

const KernelPath kI8Paths[] = {KernelPath::kScalar, KernelPath::kAvx2, KernelPath::kAvxVnni,
                               KernelPath::kAvx512Vnni, KernelPath::kNeonDot};

int register_all() {
  benchmark::RegisterBenchmark("floor/read_bandwidth_256MiB", bm_read_bandwidth)
      ->Iterations(1)
      ->Unit(benchmark::kMillisecond);
  for (KernelPath p : kI8Paths) {
    if (!kernel_path_supported(p)) continue;
    benchmark::RegisterBenchmark((std::string("floor/i8_mac_rate/") + to_string(p)).c_str(),
                                 bm_i8_mac_rate, p)
        ->Iterations(1)
        ->Unit(benchmark::kMillisecond);
    if (p != KernelPath::kScalar)
      benchmark::RegisterBenchmark((std::string("floor/i8_peak_rate/") + to_string(p)).c_str(),
                                   bm_i8_peak_rate, p)
          ->Iterations(1)
          ->Unit(benchmark::kMillisecond);
  }
  for (const Shape& s : kShapes)
    for (bool cold : {false, true}) {
      const std::string tail = std::string("/") + s.name + (cold ? "/cold" : "/warm");
      for (KernelPath p : kI8Paths) {
        if (!kernel_path_supported(p)) continue;
        benchmark::RegisterBenchmark(("linear_i8/" + std::string(to_string(p)) + tail).c_str(),
                                     bm_linear_i8, p, s, cold)
            ->Unit(benchmark::kMicrosecond);
      }
      for (KernelPath p : kI8Paths) {
        if (!kernel_path_supported(p)) continue;
        benchmark::RegisterBenchmark(("linear_i4/" + std::string(to_string(p)) + tail).c_str(),
                                     bm_linear_i4, p, s, cold)
            ->Unit(benchmark::kMicrosecond);
      }
      // float32: the portable code and each SIMD path (AVX-512 is the VNNI path's).
      for (KernelPath p : kI8Paths) {
        if (!kernel_path_supported(p)) continue;
        const std::string name = p == KernelPath::kScalar ? "portable" : to_string(p);
        benchmark::RegisterBenchmark(("linear_f32/" + name + tail).c_str(), bm_linear_f32, p, s,
                                     cold)
            ->Unit(benchmark::kMicrosecond);
      }
    }
  benchmark::RegisterBenchmark("quantize_rows_i8/t10_d1024", bm_quantize_rows, 10, 1024);
  benchmark::RegisterBenchmark("quantize_rows_i8/t10_f7680", bm_quantize_rows, 10, 7680);
  return 0;
}

const int kRegistered = register_all();

}  // namespace
}  // namespace smodp::runtime::kernels

BENCHMARK_MAIN();
