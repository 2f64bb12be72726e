// Measurement tools for benchmarks, profilers and the `smodp` tool: the machine's floor, the
// process's memory and latency percentiles. None of these is for the control loop: they run
// outside act(), may allocate, read the clock and take a fraction of a second.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "smodp/runtime/kernels.h"

namespace smodp::runtime {

// The machine's floor, measured in the same run as the benchmarks it bounds: how fast one core
// reads memory and how fast a kernel path multiplies int8 when memory is not the limit. The
// latency floor of a memory-bound op is bytes / bandwidth, of a compute-bound one MACs / rate.
// Times are the calling thread's CPU time, so a loaded machine does not shrink the figures.

// Best-of-several read bandwidth, in GB/s (1e9 bytes per second), of a sequential read of
// buffer[0, bytes) on the calling thread. For DRAM bandwidth pass a buffer well beyond the
// last-level cache (e.g. 256 MiB); the buffer's contents do not matter but its pages should
// be touched first.
double measure_read_bandwidth(const void* buffer, size_t bytes);

// int8 multiply-accumulates per second of linear_i8 on `path` with operands resident in L1
// (10 token rows, in 1024, 16 outputs: 26 KB), best of several trials. path is resolved first
// (kAuto and unsupported paths become the best supported one).
double measure_i8_mac_rate(KernelPath path);

// The instruction peak of `path`'s int8 multiply sequence, in multiply-accumulates per second:
// a register-only loop of the instructions its kernel is built on (vpdpbusd on zmm for vnni,
// on ymm for avxvnni, vpmaddubsw + vpmaddwd + vpaddd for avx2, sdot for neon) with enough
// independent chains to fill the ports, best of several trials. What the core can do, not
// what a kernel does, so a compute floor built on it does not get more lenient when a kernel
// gets slower. The scalar path has no such sequence: it returns measure_i8_mac_rate(kScalar).
double measure_i8_peak_rate(KernelPath path);

// Resident memory of a process, bytes: peak (VmHWM) and current (VmRSS). pid 0 is the calling
// process (falling back to getrusage's peak where /proc is absent); zeros where unreadable.
struct ProcessMemory {
  uint64_t peak_rss = 0;
  uint64_t rss = 0;
};
ProcessMemory process_memory(int pid = 0);

// Nearest-rank percentile: the smallest sample with at least a fraction q (0..1] of the
// samples at or below it; 0 for no samples. percentile(v, 0.5) is the median every report
// quotes.
double percentile(std::vector<double> samples, double q);

}  // namespace smodp::runtime
