#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "kernels/kernels.h"
#include "test_util.h"

namespace smodp::runtime::kernels {
namespace {

using testing::I4Matrix;
using testing::I8Matrix;

struct Shape {
  int rows, in, out;
};

// Weight kinds per channel: 0 random in [-7, 7], 1 all +7, 2 all -7, 3 zero, 4 alternating.
void fill_i4_row(I4Matrix* w, int o, int kind, std::mt19937* rng) {
  std::uniform_int_distribution<int> d(-7, 7);
  for (int i = 0; i < w->cols; ++i) {
    int v = 0;
    if (kind == 0) v = d(*rng);
    if (kind == 1) v = 7;
    if (kind == 2) v = -7;
    if (kind == 4) v = (i & 1) ? 7 : -7;
    w->at(o, i) = static_cast<int8_t>(v);
  }
}

// Random activations and int4 weights with edge rows mixed in, random group scales and bias.
struct Problem {
  I8Matrix a;
  I4Matrix w;
  std::vector<uint8_t> packed;
  std::vector<float> packed_scales, bias;
  int y_stride;
  Problem(const Shape& s, std::mt19937* rng, int extra_stride)
      : a(s.rows, s.in, extra_stride), w(s.out, s.in), y_stride(s.out + 5) {
    std::uniform_int_distribution<int> kind(0, 9);
    for (int r = 0; r < s.rows; ++r) testing::fill_row(&a, r, std::min(kind(*rng), 4), rng);
    for (int o = 0; o < s.out; ++o) fill_i4_row(&w, o, std::min(kind(*rng), 4), rng);
    a.scales = testing::random_floats(s.rows, 1e-3f, 0.1f, rng);
    for (int r = 0; r < s.rows; ++r)
      if (kind(*rng) == 0) a.scales[r] = 0.0f;  // a quantised zero row
    w.scales = testing::random_floats(w.scales.size(), 1e-4f, 0.05f, rng);
    bias = testing::random_floats(s.out, -1.0f, 1.0f, rng);
    packed = testing::pack_i4(w);
    packed_scales = testing::pack_i4_scales(w);
  }
  // y keeps a sentinel in its padding columns so writes past `out` are caught.
  std::vector<float> run(KernelPath path, bool with_bias, bool accumulate, float init) const {
    std::vector<float> y(size_t(a.rows) * y_stride, init);
    for (int r = 0; r < a.rows; ++r)
      for (int o = w.rows; o < y_stride; ++o) y[size_t(r) * y_stride + o] = 1234.5f;
    linear_i4(path, a.data.data(), a.scales.data(), a.rows, a.stride, packed.data(),
              packed_scales.data(), w.stride(), a.cols, w.rows, with_bias ? bias.data() : nullptr,
              y.data(), y_stride, accumulate);
    return y;
  }
  // Outputs [o0, out) only, as a caller that splits the outputs at a block boundary runs them.
  std::vector<float> run_from(KernelPath path, int o0, float init) const {
    std::vector<float> y(size_t(a.rows) * y_stride, init);
    linear_i4(path, a.data.data(), a.scales.data(), a.rows, a.stride,
              packed.data() + size_t(o0) * w.stride(), packed_scales.data() + size_t(o0) * w.groups,
              w.stride(), a.cols, w.rows - o0, bias.data() + o0, y.data() + o0, y_stride, true);
    return y;
  }
};

// Odd shapes: inputs that are not multiples of 64 (nor of 32), outputs that are not multiples
// of 16, every row count of one tile and of a split into two.
std::vector<Shape> odd_shapes() {
  std::vector<Shape> shapes;
  for (int rows = 1; rows <= 14; ++rows)
    for (int out : {1, 3, 7, 8, 9, 15, 16, 17, 33})
      shapes.push_back({rows, 1 + 37 * rows + (out % 5), out});
  for (int in : {1, 31, 32, 33, 63, 64, 65, 100, 256, 511, 512, 1000, 1024, 7680})
    shapes.push_back({11, in, 13});
  shapes.push_back({10, 256, 512});
  shapes.push_back({10, 512, 256});
  shapes.push_back({20, 1024, 45});
  std::mt19937 rng(17);
  for (int t = 0; t < 30; ++t) {
    std::uniform_int_distribution<int> rows(1, 40), in(1, 300), out(1, 70);
    shapes.push_back({rows(rng), in(rng) * (t % 3 ? 1 : 7), out(rng)});
  }
  return shapes;
}

class LinearI4Path : public ::testing::TestWithParam<KernelPath> {};

TEST_P(LinearI4Path, BitIdenticalToScalarOnOddShapes) {
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP() << to_string(path) << " not supported here";
  std::mt19937 rng(41);
  int n = 0;
  for (const Shape& s : odd_shapes()) {
    Problem p(s, &rng, (n++ % 2) * 64);
    for (int variant = 0; variant < 4; ++variant) {
      const bool with_bias = variant % 2 == 0, accumulate = variant >= 2;
      const std::vector<float> want = p.run(KernelPath::kScalar, with_bias, accumulate, 0.25f);
      const std::vector<float> got = p.run(path, with_bias, accumulate, 0.25f);
      ASSERT_TRUE(testing::bitwise_equal(want, got))
          << to_string(path) << " rows " << s.rows << " in " << s.in << " out " << s.out << " bias "
          << with_bias << " accumulate " << accumulate << " first difference at "
          << testing::first_difference(want, got);
    }
  }
}

TEST_P(LinearI4Path, RowsBeyondOnePassOfOffsetTermsMatchScalar) {
  // The SIMD paths keep a bounded number of per-(row, group) terms on the stack and take the
  // rows in passes: 240 groups leave 17 rows a pass, so 40 rows take three.
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP();
  std::mt19937 rng(5);
  for (const Shape& s : {Shape{40, 7680, 20}, Shape{18, 7680, 3}, Shape{300, 64, 17}}) {
    Problem p(s, &rng, 0);
    const std::vector<float> want = p.run(KernelPath::kScalar, true, true, -0.5f);
    const std::vector<float> got = p.run(path, true, true, -0.5f);
    ASSERT_TRUE(testing::bitwise_equal(want, got))
        << to_string(path) << " rows " << s.rows << " in " << s.in << " first difference at "
        << testing::first_difference(want, got);
  }
}

TEST_P(LinearI4Path, ExtremeValuesStayExact) {
  // Every product at +-7 * 127 in every group: the int16 group sums of the AVX2 path are
  // closest to overflow here. Unit scales make the result the exact integer dot product.
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP();
  const int in = 4096, out = 6, rows = 5;
  I8Matrix a(rows, in);
  I4Matrix w(out, in);
  const int akind[rows] = {1, 2, 4, 1, 3}, wkind[out] = {1, 2, 4, 2, 1, 4};
  std::mt19937 rng(3);
  for (int r = 0; r < rows; ++r) testing::fill_row(&a, r, akind[r], &rng), a.scales[r] = 1.0f;
  for (int o = 0; o < out; ++o) fill_i4_row(&w, o, wkind[o], &rng);
  for (float& s : w.scales) s = 1.0f;
  const std::vector<uint8_t> wp = testing::pack_i4(w);
  const std::vector<float> sp = testing::pack_i4_scales(w);
  std::vector<float> y(rows * out);
  linear_i4(path, a.data.data(), a.scales.data(), rows, a.stride, wp.data(), sp.data(), w.stride(),
            in, out, nullptr, y.data(), out, false);
  for (int r = 0; r < rows; ++r)
    for (int o = 0; o < out; ++o) {
      int64_t exact = 0;
      for (int i = 0; i < in; ++i) exact += int64_t(a.row(r)[i]) * w.at(o, i);
      EXPECT_EQ(y[r * out + o], float(exact)) << "r " << r << " o " << o;
    }
}

TEST_P(LinearI4Path, OutputsSplitAtBlockBoundariesMatchTheWhole) {
  const KernelPath path = GetParam();
  if (!kernel_path_supported(path)) GTEST_SKIP();
  std::mt19937 rng(23);
  for (const Shape& s : {Shape{10, 1000, 80}, Shape{3, 200, 37}, Shape{14, 65, 33}}) {
    Problem p(s, &rng, 0);
    const std::vector<float> want = p.run(KernelPath::kScalar, true, true, 0.75f);
    for (int o0 = 16; o0 < s.out; o0 += 16) {
      const std::vector<float> part = p.run_from(path, o0, 0.75f);
      for (int r = 0; r < s.rows; ++r)
        for (int o = o0; o < s.out; ++o)
          ASSERT_EQ(
              std::memcmp(&part[size_t(r) * p.y_stride + o], &want[size_t(r) * p.y_stride + o], 4),
              0)
              << to_string(path) << " o0 " << o0 << " r " << r << " o " << o;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Simd, LinearI4Path, ::testing::ValuesIn(testing::kSimdPaths),
                         [](const auto& info) { return std::string(to_string(info.param)); });

TEST(LinearI4, ScalarComputesTheDocumentedExpression) {
  std::mt19937 rng(9);
  const Shape s{3, 130, 21};
  Problem p(s, &rng, 0);
  const std::vector<float> y = p.run(KernelPath::kScalar, true, true, 2.0f);
  for (int r = 0; r < s.rows; ++r)
    for (int o = 0; o < s.out; ++o) {
      float t = 0.0f;
      for (int g = 0; g < p.w.groups; ++g) {
        int32_t acc = 0;
        for (int i = 32 * g; i < 32 * g + 32 && i < s.in; ++i)
          acc += int32_t(p.a.row(r)[i]) * p.w.at(o, i);
        const float term = float(acc) * p.w.scales[size_t(o) * p.w.groups + g];
        t = t + term;
      }
      float v = t * p.a.scales[r];
      v = v + p.bias[o];
      EXPECT_EQ(y[r * p.y_stride + o], 2.0f + v) << "r " << r << " o " << o;
    }
  for (int r = 0; r < s.rows; ++r)
    for (int o = s.out; o < p.y_stride; ++o) EXPECT_EQ(y[r * p.y_stride + o], 1234.5f);
}

// Per channel and group of 32: scale = max|w| / 7, q = round(w / scale) in [-7, 7].
I4Matrix quantize_i4(const std::vector<float>& wf, int out, int in) {
  I4Matrix w(out, in);
  for (int o = 0; o < out; ++o)
    for (int g = 0; g < w.groups; ++g) {
      float mx = 0.0f;
      for (int i = 32 * g; i < 32 * g + 32 && i < in; ++i)
        mx = std::fmax(mx, std::fabs(wf[size_t(o) * in + i]));
      const float sc = mx > 0.0f ? mx / 7.0f : 1.0f;
      w.scales[size_t(o) * w.groups + g] = sc;
      for (int i = 32 * g; i < 32 * g + 32 && i < in; ++i)
        w.at(o, i) =
            int8_t(std::fmax(-7.0f, std::fmin(7.0f, std::nearbyint(wf[size_t(o) * in + i] / sc))));
    }
  return w;
}

TEST(LinearI4, QuantisedLinearStaysWithinTheQuantisationBound) {
  // float x, float W -> x per token as int8, W per channel and group as int4, against the exact
  // product: |x.w - xq.wq| <= s_x / 2 sum|wq| + sum over groups of s_g / 2 sum_g |x|.
  std::mt19937 rng(13);
  for (const Shape& s : {Shape{10, 1024, 96}, Shape{3, 200, 17}, Shape{14, 257, 40}}) {
    const std::vector<float> x = testing::random_floats(size_t(s.rows) * s.in, -2.0f, 2.0f, &rng);
    const std::vector<float> wf = testing::random_floats(size_t(s.out) * s.in, -0.1f, 0.1f, &rng);
    const std::vector<float> bias = testing::random_floats(s.out, -1.0f, 1.0f, &rng);
    I8Matrix a(s.rows, s.in);
    quantize_rows_i8(x.data(), s.rows, s.in, s.in, a.data.data(), a.stride, a.scales.data());
    const I4Matrix w = quantize_i4(wf, s.out, s.in);
    const std::vector<uint8_t> wp = testing::pack_i4(w);
    const std::vector<float> sp = testing::pack_i4_scales(w);
    std::vector<float> y(size_t(s.rows) * s.out);
    linear_i4(best_kernel_path(), a.data.data(), a.scales.data(), s.rows, a.stride, wp.data(),
              sp.data(), w.stride(), s.in, s.out, bias.data(), y.data(), s.out, false);
    double worst_ratio = 0;
    for (int r = 0; r < s.rows; ++r)
      for (int o = 0; o < s.out; ++o) {
        double exact = bias[o], bound = 0;
        for (int i = 0; i < s.in; ++i) {
          const double sg = w.scales[size_t(o) * w.groups + i / 32];
          exact += double(x[r * s.in + i]) * wf[size_t(o) * s.in + i];
          bound += 0.5 * a.scales[r] * std::fabs(w.at(o, i) * sg) +
                   0.5 * sg * std::fabs(x[r * s.in + i]);
        }
        const double err = std::fabs(y[r * s.out + o] - exact);
        ASSERT_LE(err, bound * 1.001 + 1e-5) << "r " << r << " o " << o;
        worst_ratio = std::max(worst_ratio, err / bound);
      }
    // Rounding errors are random, so the typical error is far below the worst case; a kernel
    // that dropped or misplaced terms would not be.
    EXPECT_LT(worst_ratio, 0.25) << s.rows << "x" << s.in << "x" << s.out;
  }
}

}  // namespace
}  // namespace smodp::runtime::kernels
