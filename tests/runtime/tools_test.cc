// The measurement tools of smodp/runtime/tools.h. The floor measurements are timings, so only
// their sanity is tested: positive and finite for real input, zero for none. Their values are
// reported by bench_kernels and `smodp bench`.
#include "smodp/runtime/tools.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <vector>

namespace smodp::runtime {
namespace {

TEST(Floor, ReadBandwidthIsPositiveForABufferAndZeroForNone) {
  std::vector<uint64_t> buf(1 << 16, 1);
  const double gbs = measure_read_bandwidth(buf.data(), buf.size() * sizeof(uint64_t));
  EXPECT_GT(gbs, 0.0);
  EXPECT_TRUE(std::isfinite(gbs));
  EXPECT_EQ(measure_read_bandwidth(nullptr, 1024), 0.0);
  EXPECT_EQ(measure_read_bandwidth(buf.data(), 7), 0.0);
}

TEST(Floor, MacRateIsPositiveOnEverySupportedPath) {
  for (KernelPath p : {KernelPath::kAuto, KernelPath::kScalar, KernelPath::kAvx2,
                       KernelPath::kAvxVnni, KernelPath::kAvx512Vnni, KernelPath::kNeonDot}) {
    if (!kernel_path_supported(p)) continue;
    const double rate = measure_i8_mac_rate(p);
    EXPECT_GT(rate, 0.0) << to_string(p);
    EXPECT_TRUE(std::isfinite(rate)) << to_string(p);
  }
}

TEST(Floor, PeakRateIsPositiveOnEverySupportedPath) {
  for (KernelPath p : {KernelPath::kAuto, KernelPath::kScalar, KernelPath::kAvx2,
                       KernelPath::kAvxVnni, KernelPath::kAvx512Vnni, KernelPath::kNeonDot}) {
    if (!kernel_path_supported(p)) continue;
    const double rate = measure_i8_peak_rate(p);
    EXPECT_GT(rate, 0.0) << to_string(p);
    EXPECT_TRUE(std::isfinite(rate)) << to_string(p);
  }
}

TEST(Percentile, IsTheNearestRankSample) {
  EXPECT_EQ(percentile({}, 0.5), 0.0);
  EXPECT_EQ(percentile({7.0}, 0.99), 7.0);
  // 1..10 shuffled: the median is the 5th value, p90 the 9th, p99 and p100 the 10th.
  const std::vector<double> v = {4, 9, 1, 10, 3, 8, 2, 7, 6, 5};
  EXPECT_EQ(percentile(v, 0.5), 5.0);
  EXPECT_EQ(percentile(v, 0.9), 9.0);
  EXPECT_EQ(percentile(v, 0.99), 10.0);
  EXPECT_EQ(percentile(v, 1.0), 10.0);
  EXPECT_EQ(percentile(v, 0.0), 1.0);
}

TEST(ProcessMemory, GrowsWhenPagesAreTouched) {
  const ProcessMemory before = process_memory();
  ASSERT_GT(before.rss, 0u);
  ASSERT_GE(before.peak_rss, before.rss);
  std::vector<uint8_t> block(size_t{64} << 20, 1);  // 64 MiB, every page written
  const ProcessMemory after = process_memory();
  EXPECT_GE(after.rss, before.rss + (size_t{48} << 20)) << unsigned(block[12345]);
  EXPECT_GE(after.peak_rss, after.rss);
}

}  // namespace
}  // namespace smodp::runtime
