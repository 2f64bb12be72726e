// The floor measurements are timings, so only their sanity is tested: positive and finite for
// real input, zero for none. Their values are reported by bench_kernels and `smodp bench`.
#include "kernels/floor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <vector>

namespace smodp::runtime::kernels {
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
                       KernelPath::kAvx512Vnni, KernelPath::kNeonDot}) {
    if (!kernel_path_supported(p)) continue;
    const double rate = measure_i8_mac_rate(p);
    EXPECT_GT(rate, 0.0) << to_string(p);
    EXPECT_TRUE(std::isfinite(rate)) << to_string(p);
  }
}

}  // namespace
}  // namespace smodp::runtime::kernels
