#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "kernels/kernels.h"
#include "test_util.h"

namespace smodp::runtime::kernels {
namespace {

struct Case {
  int rows, in, out;
};

std::vector<Case> cases() {
  std::vector<Case> c;
  for (int in : {1, 3, 7, 8, 9, 15, 16, 17, 63, 64, 100, 256, 1024, 1031})
    c.push_back({1 + in % 5, in, 1 + in % 9});
  for (int rows : {1, 2, 3, 10, 14, 34, 40}) c.push_back({rows, 264, 7});
  c.push_back({10, 1024, 200});
  c.push_back({10, 7680, 12});
  std::mt19937 rng(9);
  for (int t = 0; t < 25; ++t) {
    std::uniform_int_distribution<int> rows(1, 40), in(1, 300), out(1, 40);
    c.push_back({rows(rng), in(rng), out(rng)});
  }
  return c;
}

struct F32Problem {
  Case s;
  int x_stride, y_stride;
  std::vector<float> x, w, bias;
  F32Problem(const Case& c, std::mt19937* rng)
      : s(c),
        x_stride(c.in + 5),
        y_stride(c.out + 2),
        x(testing::random_floats(size_t(c.rows) * (c.in + 5), -3.0f, 3.0f, rng)),
        w(testing::random_floats(size_t(c.out) * c.in, -1.0f, 1.0f, rng)),
        bias(testing::random_floats(c.out, -1.0f, 1.0f, rng)) {}
  std::vector<float> run(int which, KernelPath path, bool with_bias, bool accumulate) const {
    std::vector<float> y(size_t(s.rows) * y_stride, 0.5f);
    for (int r = 0; r < s.rows; ++r)
      for (int o = s.out; o < y_stride; ++o) y[size_t(r) * y_stride + o] = -777.0f;
    const float* b = with_bias ? bias.data() : nullptr;
    if (which == 0)
      linear_f32_scalar(x.data(), s.rows, x_stride, w.data(), s.in, s.out, b, y.data(), y_stride,
                        accumulate);
    else if (which == 1)
      linear_f32(x.data(), s.rows, x_stride, w.data(), s.in, s.out, b, y.data(), y_stride,
                 accumulate);
    else
      linear_f32(path, x.data(), s.rows, x_stride, w.data(), s.in, s.out, b, y.data(), y_stride,
                 accumulate);
    return y;
  }
};

TEST(LinearF32, ScalarFollowsTheDocumentedOrder) {
  std::mt19937 rng(1);
  F32Problem p({2, 21, 3}, &rng);
  std::vector<float> y = p.run(0, KernelPath::kScalar, true, true);
  for (int r = 0; r < 2; ++r)
    for (int o = 0; o < 3; ++o) {
      float part[8] = {0, 0, 0, 0, 0, 0, 0, 0};
      for (int i = 0; i < 21; ++i) {
        volatile float prod = p.x[r * p.x_stride + i] * p.w[o * 21 + i];  // no fused multiply-add
        part[i % 8] = part[i % 8] + prod;
      }
      float dot =
          ((part[0] + part[4]) + (part[2] + part[6])) + ((part[1] + part[5]) + (part[3] + part[7]));
      EXPECT_EQ(y[r * p.y_stride + o], 0.5f + (dot + p.bias[o])) << r << " " << o;
    }
}

TEST(LinearF32, CloseToDoublePrecision) {
  std::mt19937 rng(2);
  F32Problem p({4, 1000, 9}, &rng);
  std::vector<float> y = p.run(1, KernelPath::kScalar, true, false);
  for (int r = 0; r < 4; ++r)
    for (int o = 0; o < 9; ++o) {
      double exact = p.bias[o], mag = std::fabs(p.bias[o]);
      for (int i = 0; i < 1000; ++i) {
        exact += double(p.x[r * p.x_stride + i]) * p.w[o * 1000 + i];
        mag += std::fabs(double(p.x[r * p.x_stride + i]) * p.w[o * 1000 + i]);
      }
      EXPECT_NEAR(y[r * p.y_stride + o], exact, mag * 2e-6);
    }
}

class LinearF32Path : public ::testing::TestWithParam<KernelPath> {};

TEST_P(LinearF32Path, BitIdenticalToScalar) {
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP() << to_string(path) << " not supported here";
  std::mt19937 rng(3);
  for (const Case& c : cases()) {
    F32Problem p(c, &rng);
    for (int variant = 0; variant < 3; ++variant) {
      const bool with_bias = variant != 1, accumulate = variant == 2;
      std::vector<float> want = p.run(0, KernelPath::kScalar, with_bias, accumulate);
      for (int which : {1, 2}) {
        std::vector<float> got = p.run(which, path, with_bias, accumulate);
        ASSERT_TRUE(testing::bitwise_equal(want, got))
            << to_string(path) << (which == 1 ? " (portable)" : "") << " rows " << c.rows << " in "
            << c.in << " out " << c.out << " variant " << variant << " first difference at "
            << testing::first_difference(want, got);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Paths, LinearF32Path,
                         ::testing::Values(KernelPath::kScalar, KernelPath::kAvx2,
                                           KernelPath::kAvxVnni, KernelPath::kAvx512Vnni,
                                           KernelPath::kNeonDot),
                         [](const auto& info) { return std::string(to_string(info.param)); });

}  // namespace
}  // namespace smodp::runtime::kernels
