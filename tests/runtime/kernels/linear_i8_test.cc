#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "kernels/kernels.h"
#include "test_util.h"

namespace smodp::runtime::kernels {
namespace {

using testing::I8Matrix;
using testing::round_up;

struct Shape {
  int rows, in, out;
};

// One problem: random activations and weights with edge rows mixed in, random scales and bias.
struct Problem {
  I8Matrix a, w;
  std::vector<float> bias;
  int y_stride;
  Problem(const Shape& s, std::mt19937* rng, int extra_stride)
      : a(s.rows, s.in, extra_stride), w(s.out, s.in, 64 - extra_stride), y_stride(s.out + 3) {
    std::uniform_int_distribution<int> kind(0, 9);
    for (int r = 0; r < s.rows; ++r) testing::fill_row(&a, r, std::min(kind(*rng), 4), rng);
    for (int o = 0; o < s.out; ++o) testing::fill_row(&w, o, std::min(kind(*rng), 4), rng);
    a.scales = testing::random_floats(s.rows, 1e-3f, 0.1f, rng);
    for (int r = 0; r < s.rows; ++r)
      if (kind(*rng) == 0) a.scales[r] = 0.0f;  // a quantised zero row
    w.scales = testing::random_floats(s.out, 1e-4f, 0.05f, rng);
    bias = testing::random_floats(s.out, -1.0f, 1.0f, rng);
    packed = testing::pack_i8(w);
  }
  std::vector<int8_t> packed;  // w in the layout linear_i8 reads
  // y keeps a sentinel in its padding columns so writes past `out` are caught.
  std::vector<float> run(KernelPath path, bool with_bias, bool accumulate, float init) const {
    std::vector<float> y(size_t(a.rows) * y_stride, init);
    for (int r = 0; r < a.rows; ++r)
      for (int o = w.rows; o < y_stride; ++o) y[size_t(r) * y_stride + o] = 1234.5f;
    linear_i8(path, a.data.data(), a.scales.data(), a.rows, a.stride, packed.data(),
              w.scales.data(), w.stride, a.cols, w.rows, with_bias ? bias.data() : nullptr,
              y.data(), y_stride, accumulate);
    return y;
  }
  // Outputs [o0, out) only, as a caller that splits the outputs at a block boundary runs them.
  std::vector<float> run_from(KernelPath path, int o0, float init) const {
    std::vector<float> y(size_t(a.rows) * y_stride, init);
    linear_i8(path, a.data.data(), a.scales.data(), a.rows, a.stride,
              packed.data() + size_t(o0) * w.stride, w.scales.data() + o0, w.stride, a.cols,
              w.rows - o0, bias.data() + o0, y.data() + o0, y_stride, true);
    return y;
  }
};

std::vector<Shape> edge_shapes() {
  std::vector<Shape> shapes;
  for (int rows : {1, 2, 3, 4, 5, 9, 10, 17, 34, 40})
    for (int out : {1, 2, 3, 4, 5, 7, 16, 33}) shapes.push_back({rows, 64 * (1 + rows % 3), out});
  for (int in : {64, 100, 128, 192, 256, 1000, 1024, 4096, 7680}) shapes.push_back({11, in, 13});
  shapes.push_back({10, 1024, 400});
  shapes.push_back({10, 7680, 64});
  shapes.push_back({40, 7680, 9});
  // Long rows, where the VNNI path tiles two blocks at once: a partial second block, and
  // three blocks (a pair, then one with a tail).
  shapes.push_back({12, 4096, 20});
  shapes.push_back({13, 4096, 45});
  std::mt19937 rng(7);
  for (int t = 0; t < 30; ++t) {
    std::uniform_int_distribution<int> rows(1, 40), in(1, 120), out(1, 70);
    shapes.push_back({rows(rng), in(rng) * (t % 2 ? 64 : 1), out(rng)});
  }
  return shapes;
}

class LinearI8Path : public ::testing::TestWithParam<KernelPath> {};

TEST_P(LinearI8Path, BitIdenticalToScalar) {
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP() << to_string(path) << " not supported here";
  std::mt19937 rng(42);
  int n = 0;
  for (const Shape& s : edge_shapes()) {
    Problem p(s, &rng, (n++ % 2) * 64);
    for (int variant = 0; variant < 3; ++variant) {
      const bool with_bias = variant != 1, accumulate = variant == 2;
      std::vector<float> want = p.run(KernelPath::kScalar, with_bias, accumulate, 0.25f);
      std::vector<float> got = p.run(path, with_bias, accumulate, 0.25f);
      ASSERT_TRUE(testing::bitwise_equal(want, got))
          << to_string(path) << " rows " << s.rows << " in " << s.in << " out " << s.out
          << " variant " << variant << " first difference at "
          << testing::first_difference(want, got);
    }
  }
}

TEST_P(LinearI8Path, EveryRowCountAndOutputTailMatchesScalar) {
  // The SIMD paths tile weight rows in fours and split token rows into balanced groups, and
  // keep per-row terms for a bounded number of rows at a time: cover every row count a tile
  // split can produce, every output remainder, and row counts beyond one group of rows.
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP();
  std::mt19937 rng(19);
  std::vector<Shape> shapes;
  for (int rows = 1; rows <= 40; ++rows)
    for (int out : {1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13, 17})
      shapes.push_back({rows, 64 + 37 * (rows % 2), out});
  for (int rows : {95, 96, 97, 130, 193}) shapes.push_back({rows, 192, 11});
  int n = 0;
  for (const Shape& s : shapes) {
    Problem p(s, &rng, (n++ % 3 == 0) * 64);
    for (int variant = 0; variant < 3; ++variant) {
      const bool with_bias = variant != 1, accumulate = variant == 2;
      std::vector<float> want = p.run(KernelPath::kScalar, with_bias, accumulate, -0.5f);
      std::vector<float> got = p.run(path, with_bias, accumulate, -0.5f);
      ASSERT_TRUE(testing::bitwise_equal(want, got))
          << to_string(path) << " rows " << s.rows << " in " << s.in << " out " << s.out
          << " variant " << variant << " first difference at "
          << testing::first_difference(want, got);
    }
  }
}

TEST_P(LinearI8Path, ExtremeProductsDoNotSaturate) {
  // Every product at +-127*127, and sums that exceed 2^24 so float rounding of the epilogue
  // matters too: the int16 pairs of the AVX2 sign trick are closest to overflow here.
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP();
  const int in = 7680, out = 6, rows = 5;
  I8Matrix a(rows, in), w(out, in);
  const int akind[rows] = {1, 2, 4, 1, 3}, wkind[out] = {1, 2, 4, 2, 1, 4};
  std::mt19937 rng(3);
  for (int r = 0; r < rows; ++r) testing::fill_row(&a, r, akind[r], &rng), a.scales[r] = 1.0f;
  for (int o = 0; o < out; ++o) testing::fill_row(&w, o, wkind[o], &rng), w.scales[o] = 1.0f;
  std::vector<float> y(rows * out);
  const std::vector<int8_t> wp = testing::pack_i8(w);
  linear_i8(path, a.data.data(), a.scales.data(), rows, a.stride, wp.data(), w.scales.data(),
            w.stride, in, out, nullptr, y.data(), out, false);
  for (int r = 0; r < rows; ++r)
    for (int o = 0; o < out; ++o) {
      int64_t exact = 0;
      for (int i = 0; i < in; ++i) exact += int64_t(a.row(r)[i]) * w.row(o)[i];
      EXPECT_EQ(y[r * out + o], float(exact)) << "r " << r << " o " << o;
    }
}

TEST_P(LinearI8Path, OutputsSplitAtBlockBoundariesMatchTheWhole) {
  // A caller that splits the outputs across threads starts each part on a block of 16
  // channels: w + o0 * stride, sw + o0, bias + o0, y + o0. Each part must compute exactly
  // its outputs of the whole call.
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP();
  std::mt19937 rng(23);
  for (const Shape& s : {Shape{10, 1024, 80}, Shape{3, 200, 37}, Shape{34, 64, 33}}) {
    Problem p(s, &rng, 0);
    const std::vector<float> want = p.run(KernelPath::kScalar, true, true, 0.75f);
    for (int o0 = 16; o0 < s.out; o0 += 16) {
      std::vector<float> tail = p.run_from(path, o0, 0.75f);
      for (int r = 0; r < s.rows; ++r)
        for (int o = o0; o < s.out; ++o)
          ASSERT_EQ(
              std::memcmp(&tail[size_t(r) * p.y_stride + o], &want[size_t(r) * p.y_stride + o], 4),
              0)
              << to_string(path) << " o0 " << o0 << " r " << r << " o " << o;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Simd, LinearI8Path, ::testing::ValuesIn(testing::kSimdPaths),
                         [](const auto& info) { return std::string(to_string(info.param)); });

TEST(LinearI8, ScalarComputesTheDocumentedExpression) {
  std::mt19937 rng(5);
  Problem p({3, 130, 5}, &rng, 0);
  std::vector<float> y = p.run(KernelPath::kScalar, true, true, 2.0f);
  for (int r = 0; r < 3; ++r)
    for (int o = 0; o < 5; ++o) {
      int32_t acc = 0;
      for (int i = 0; i < 130; ++i) acc += int32_t(p.a.row(r)[i]) * p.w.row(o)[i];
      float v = float(acc) * (p.a.scales[r] * p.w.scales[o]);
      v = v + p.bias[o];
      EXPECT_EQ(y[r * p.y_stride + o], 2.0f + v);
    }
  for (int r = 0; r < 3; ++r)
    for (int o = 5; o < p.y_stride; ++o) EXPECT_EQ(y[r * p.y_stride + o], 1234.5f);
}

TEST(LinearI8, QuantisedLinearStaysWithinTheQuantisationBound) {
  // float x, float W -> quantise both (rows of x per token, rows of W per output channel) and
  // compare with the exact product: |x.w - xq.wq| <= s_x/2 sum|wq| + s_w/2 sum|x|.
  std::mt19937 rng(11);
  for (const Shape& s : {Shape{10, 1024, 96}, Shape{3, 200, 17}, Shape{34, 256, 40}}) {
    std::vector<float> x = testing::random_floats(size_t(s.rows) * s.in, -2.0f, 2.0f, &rng);
    std::vector<float> wf = testing::random_floats(size_t(s.out) * s.in, -0.1f, 0.1f, &rng);
    std::vector<float> bias = testing::random_floats(s.out, -1.0f, 1.0f, &rng);
    I8Matrix a(s.rows, s.in), w(s.out, s.in);
    quantize_rows_i8(x.data(), s.rows, s.in, s.in, a.data.data(), a.stride, a.scales.data());
    quantize_rows_i8(wf.data(), s.out, s.in, s.in, w.data.data(), w.stride, w.scales.data());
    std::vector<float> y(size_t(s.rows) * s.out);
    const KernelPath path = best_kernel_path();
    const std::vector<int8_t> wp = testing::pack_i8(w);
    linear_i8(path, a.data.data(), a.scales.data(), s.rows, a.stride, wp.data(), w.scales.data(),
              w.stride, s.in, s.out, bias.data(), y.data(), s.out, false);
    double worst_ratio = 0;
    for (int r = 0; r < s.rows; ++r)
      for (int o = 0; o < s.out; ++o) {
        double exact = bias[o], sum_x = 0, sum_wq = 0;
        for (int i = 0; i < s.in; ++i) {
          exact += double(x[r * s.in + i]) * wf[o * s.in + i];
          sum_x += std::fabs(x[r * s.in + i]);
          sum_wq += std::fabs(w.row(o)[i] * double(w.scales[o]));
        }
        const double bound = 0.5 * a.scales[r] * sum_wq + 0.5 * w.scales[o] * sum_x;
        const double err = std::fabs(y[r * s.out + o] - exact);
        ASSERT_LE(err, bound * 1.001 + 1e-5) << "r " << r << " o " << o;
        worst_ratio = std::max(worst_ratio, err / bound);
      }
    // Rounding errors are random, so the typical error is far below the worst-case bound; a
    // kernel that dropped terms would not be.
    EXPECT_LT(worst_ratio, 0.25) << s.rows << "x" << s.in << "x" << s.out;
  }
}

}  // namespace
}  // namespace smodp::runtime::kernels
