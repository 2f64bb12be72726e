#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

#include "smodp/runtime/kernels.h"

namespace smodp::runtime {
namespace {

const KernelPath kAll[] = {KernelPath::kAuto,    KernelPath::kScalar,     KernelPath::kAvx2,
                           KernelPath::kAvxVnni, KernelPath::kAvx512Vnni, KernelPath::kNeonDot};

// Restores SMODP_KERNEL after a test that changes it.
class EnvGuard {
 public:
  EnvGuard() {
    const char* v = std::getenv("SMODP_KERNEL");
    had_ = v != nullptr;
    if (had_) old_ = v;
  }
  ~EnvGuard() {
    if (had_)
      setenv("SMODP_KERNEL", old_.c_str(), 1);
    else
      unsetenv("SMODP_KERNEL");
  }

 private:
  bool had_ = false;
  std::string old_;
};

TEST(KernelPath, NamesRoundTrip) {
  for (KernelPath p : kAll) {
    KernelPath q = KernelPath::kScalar;
    ASSERT_TRUE(parse_kernel_path(to_string(p), &q)) << to_string(p);
    EXPECT_EQ(q, p);
  }
  EXPECT_STREQ(to_string(KernelPath::kAvx512Vnni), "vnni");
  EXPECT_STREQ(to_string(KernelPath::kNeonDot), "neon");
}

TEST(KernelPath, ParseRejectsUnknownNamesAndLeavesOutputAlone) {
  KernelPath q = KernelPath::kAvx2;
  EXPECT_FALSE(parse_kernel_path("sse2", &q));
  EXPECT_FALSE(parse_kernel_path("", &q));
  EXPECT_FALSE(parse_kernel_path("AVX2", &q));
  EXPECT_FALSE(parse_kernel_path(nullptr, &q));
  EXPECT_FALSE(parse_kernel_path("scalar", nullptr));
  EXPECT_EQ(q, KernelPath::kAvx2);
}

TEST(KernelPath, SupportMatchesArchitecture) {
  EXPECT_TRUE(kernel_path_supported(KernelPath::kScalar));
  EXPECT_TRUE(kernel_path_supported(KernelPath::kAuto));
#if defined(__x86_64__)
  EXPECT_FALSE(kernel_path_supported(KernelPath::kNeonDot));
  // Every CPU with AVX-512 VNNI has AVX2, so selection never skips from VNNI to scalar.
  if (kernel_path_supported(KernelPath::kAvx512Vnni)) {
    EXPECT_TRUE(kernel_path_supported(KernelPath::kAvx2));
  }
  if (kernel_path_supported(KernelPath::kAvxVnni)) {
    EXPECT_TRUE(kernel_path_supported(KernelPath::kAvx2));
  }
#elif defined(__aarch64__)
  EXPECT_FALSE(kernel_path_supported(KernelPath::kAvx2));
  EXPECT_FALSE(kernel_path_supported(KernelPath::kAvxVnni));
  EXPECT_FALSE(kernel_path_supported(KernelPath::kAvx512Vnni));
#endif
}

TEST(KernelPath, BestIsSupportedAndNeverAuto) {
  KernelPath b = best_kernel_path();
  EXPECT_NE(b, KernelPath::kAuto);
  EXPECT_TRUE(kernel_path_supported(b));
  // Nothing faster than the best is supported.
  if (b == KernelPath::kAvx2) {
    EXPECT_FALSE(kernel_path_supported(KernelPath::kAvx512Vnni));
    EXPECT_FALSE(kernel_path_supported(KernelPath::kAvxVnni));
  }
  if (b == KernelPath::kAvxVnni) {
    EXPECT_FALSE(kernel_path_supported(KernelPath::kAvx512Vnni));
  }
  if (b == KernelPath::kScalar) {
    EXPECT_FALSE(kernel_path_supported(KernelPath::kAvx2));
    EXPECT_FALSE(kernel_path_supported(KernelPath::kNeonDot));
  }
}

TEST(KernelPath, AutoFollowsEnvironment) {
  EnvGuard guard;
  unsetenv("SMODP_KERNEL");
  EXPECT_EQ(resolve_kernel_path(KernelPath::kAuto), best_kernel_path());
  setenv("SMODP_KERNEL", "scalar", 1);
  EXPECT_EQ(resolve_kernel_path(KernelPath::kAuto), KernelPath::kScalar);
  for (KernelPath p :
       {KernelPath::kAvx2, KernelPath::kAvxVnni, KernelPath::kAvx512Vnni, KernelPath::kNeonDot}) {
    setenv("SMODP_KERNEL", to_string(p), 1);
    EXPECT_EQ(resolve_kernel_path(KernelPath::kAuto),
              kernel_path_supported(p) ? p : best_kernel_path())
        << to_string(p);
  }
  setenv("SMODP_KERNEL", "warp-drive", 1);
  EXPECT_EQ(resolve_kernel_path(KernelPath::kAuto), best_kernel_path());
  setenv("SMODP_KERNEL", "auto", 1);
  EXPECT_EQ(resolve_kernel_path(KernelPath::kAuto), best_kernel_path());
}

TEST(KernelPath, ExplicitRequestBeatsEnvironmentAndFallsBackWhenUnsupported) {
  EnvGuard guard;
  setenv("SMODP_KERNEL", "scalar", 1);
  EXPECT_EQ(resolve_kernel_path(best_kernel_path()), best_kernel_path());
  unsetenv("SMODP_KERNEL");
  EXPECT_EQ(resolve_kernel_path(KernelPath::kScalar), KernelPath::kScalar);
  for (KernelPath p : kAll) {
    KernelPath r = resolve_kernel_path(p);
    EXPECT_TRUE(kernel_path_supported(r));
    EXPECT_NE(r, KernelPath::kAuto);
    if (p != KernelPath::kAuto && kernel_path_supported(p)) {
      EXPECT_EQ(r, p);
    }
  }
}

}  // namespace
}  // namespace smodp::runtime
