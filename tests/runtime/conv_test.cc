// The vision encoder's convolution, GroupNorm and residual join: against a naive
// double-precision evaluation, and every SIMD path against the scalar reference bit for bit,
// on shapes that exercise channel-block and lane tails. Scratch is sized exactly as the
// geometry asks, so an out-of-bounds read or write shows under AddressSanitizer.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "exec_simd.h"
#include "smodp/models/diffusion.h"

namespace smodp::runtime::exec {
namespace {

std::vector<float> values(uint64_t seed, size_t n, float scale = 1.0f) {
  std::vector<float> v(n);
  for (size_t i = 0; i < n; ++i)
    v[i] = scale * static_cast<float>(
                       static_cast<double>(models::noise_word(seed, i) >> 11) * 0x1p-52 - 1.0);
  return v;
}

std::vector<KernelPath> simd_paths() {
  std::vector<KernelPath> out;
  for (KernelPath p :
       {KernelPath::kAvx2, KernelPath::kAvxVnni, KernelPath::kAvx512Vnni, KernelPath::kNeonDot})
    if (kernel_path_supported(p)) out.push_back(p);
  return out;
}

struct Shape {
  int cin, side, cout, stride;
};

std::vector<float> run_conv(KernelPath path, const Shape& s, const std::vector<float>& in,
                            const std::vector<float>& w, const std::vector<float>& bias) {
  const ConvGeometry g = conv_geometry(s.side, s.stride);
  std::vector<float> pad(static_cast<size_t>(s.cin) * g.ci_stride, NAN);
  std::vector<float> flat(static_cast<size_t>(s.cout) * g.flat, NAN);
  const int os = s.side / s.stride;
  std::vector<float> out(static_cast<size_t>(s.cout) * os * os, NAN);
  conv3x3(path, in.data(), s.cin, s.side, w.data(), bias.data(), s.cout, s.stride, pad.data(),
          flat.data(), out.data());
  return out;
}

TEST(Conv3x3, MatchesNaiveConvolutionAndEveryPathIsBitIdentical) {
  const Shape shapes[] = {{3, 16, 8, 2},   {8, 8, 8, 1},  {5, 10, 7, 1}, {4, 6, 5, 2},
                          {16, 4, 3, 1},   {2, 2, 1, 2},  {2, 2, 6, 1},  {3, 34, 9, 2},
                          {16, 32, 16, 1}, {7, 12, 10, 2}};
  uint64_t seed = 10;
  for (const Shape& s : shapes) {
    const auto in = values(seed++, static_cast<size_t>(s.cin) * s.side * s.side);
    const auto w = values(seed++, static_cast<size_t>(s.cout) * s.cin * 9, 0.3f);
    const auto bias = values(seed++, s.cout, 0.1f);
    const auto ref = run_conv(KernelPath::kScalar, s, in, w, bias);
    const int os = s.side / s.stride;
    double worst = 0;
    for (int co = 0; co < s.cout; ++co)
      for (int oy = 0; oy < os; ++oy)
        for (int ox = 0; ox < os; ++ox) {
          double acc = bias[co];
          for (int ci = 0; ci < s.cin; ++ci)
            for (int ky = 0; ky < 3; ++ky)
              for (int kx = 0; kx < 3; ++kx) {
                const int iy = oy * s.stride + ky - 1, ix = ox * s.stride + kx - 1;
                if (iy < 0 || iy >= s.side || ix < 0 || ix >= s.side) continue;
                acc += static_cast<double>(w[((co * s.cin + ci) * 3 + ky) * 3 + kx]) *
                       in[(ci * s.side + iy) * s.side + ix];
              }
          const float got = ref[(co * os + oy) * os + ox];
          worst = std::max(worst, std::fabs(got - acc));
        }
    EXPECT_LT(worst, 1e-5) << s.cin << "x" << s.side << " -> " << s.cout << " /" << s.stride;
    for (KernelPath p : simd_paths()) {
      const auto got = run_conv(p, s, in, w, bias);
      EXPECT_EQ(0, std::memcmp(ref.data(), got.data(), ref.size() * 4))
          << to_string(p) << " " << s.cin << "x" << s.side << " -> " << s.cout << " /" << s.stride;
    }
  }
}

TEST(GroupNorm, NormalisesEachGroupAndEveryPathIsBitIdentical) {
  struct Case {
    int channels, groups;
    long plane;
    bool relu;
  };
  const Case cases[] = {{8, 4, 64, true}, {6, 3, 5, false}, {16, 8, 1024, true}, {4, 1, 9, false}};
  uint64_t seed = 40;
  for (const Case& k : cases) {
    const auto x = values(seed++, static_cast<size_t>(k.channels) * k.plane, 3.0f);
    auto gamma = values(seed++, k.channels, 0.2f);
    for (float& v : gamma) v += 1.0f;
    const auto beta = values(seed++, k.channels, 0.1f);
    auto ref = x;
    group_norm(KernelPath::kScalar, ref.data(), k.channels, k.plane, k.groups, gamma.data(),
               beta.data(), k.relu);
    const int per = k.channels / k.groups;
    for (int g = 0; g < k.groups; ++g) {
      const long n = per * k.plane;
      const float* base = x.data() + g * n;
      double mean = 0, var = 0;
      for (long i = 0; i < n; ++i) mean += base[i];
      mean /= n;
      for (long i = 0; i < n; ++i) var += (base[i] - mean) * (base[i] - mean);
      var /= n;
      for (long i = 0; i < n; ++i) {
        const int c = g * per + static_cast<int>(i / k.plane);
        double want = (base[i] - mean) / std::sqrt(var + 1e-5) * gamma[c] + beta[c];
        if (k.relu) want = std::max(want, 0.0);
        ASSERT_NEAR(ref[g * n + i], want, 1e-5) << k.channels << "/" << k.groups;
      }
    }
    for (KernelPath p : simd_paths()) {
      auto got = x;
      group_norm(p, got.data(), k.channels, k.plane, k.groups, gamma.data(), beta.data(), k.relu);
      EXPECT_EQ(0, std::memcmp(ref.data(), got.data(), ref.size() * 4)) << to_string(p);
    }
  }
}

TEST(AddRelu, AddsAndClampsOnEveryPath) {
  const auto y = values(1, 37), t = values(2, 37);
  for (KernelPath p : {KernelPath::kScalar, KernelPath::kAvx2, KernelPath::kNeonDot}) {
    if (!kernel_path_supported(p)) continue;
    auto got = y;
    add_relu(p, got.data(), t.data(), 37);
    for (int i = 0; i < 37; ++i) EXPECT_EQ(got[i], std::max(y[i] + t[i], 0.0f)) << to_string(p);
  }
}

TEST(Gelu, MatchesTheExactErfFormWithinAFewFloatUlps) {
  std::vector<float> x;
  for (int i = -4000; i <= 4000; ++i) x.push_back(i * 0.003f);  // the dense middle
  for (float v : {-40.0f, -12.8f, -9.0f, -7.1f, -5.0f, 5.0f, 7.3f, 12.7f, 40.0f, 1e-30f, -1e-30f,
                  0.0f, -0.0f, 1e-6f})
    x.push_back(v);
  // 8015 values: a tail of 3 past the 4-lane groups.
  ASSERT_NE(x.size() % 4, 0u);
  auto got = x;
  gelu(got.data(), static_cast<long>(got.size()));
  for (size_t i = 0; i < x.size(); ++i) {
    const double v = x[i];
    const double want = 0.5 * v * std::erfc(-v / std::sqrt(2.0));  // 1 + erf, no cancellation
    // Float lanes: 1e-6 relative (17 ulps; about 11 near 0, where the fit's terms cancel). Below
    // x = -3.5 the exponent -a^2 carries its float rounding, so the relative error grows (1e-5
    // near x = -9) while GELU falls below 1e-3 in magnitude: 1e-9 absolute covers it. Past the
    // cutoff (x < -12.7) GELU is below 2e-36 and the result is 0.
    EXPECT_LE(std::fabs(got[i] - want), 1e-6 * std::fabs(want) + 1e-9) << "x = " << v;
    if (v < -12.8) {
      EXPECT_EQ(got[i], 0.0f) << "x = " << v;
    }
  }
  // Odd lengths run the tail through the same lanes: element by element equals batched.
  for (size_t i = 0; i < x.size(); i += 997) {
    float one = x[i];
    gelu(&one, 1);
    EXPECT_EQ(0, std::memcmp(&one, &got[i], 4)) << "x = " << x[i];
  }
}

TEST(Attend, IsSoftmaxAttentionPerHead) {
  struct Case {
    int ncols, dim, heads;
  };
  for (const Case& k : {Case{1, 64, 4}, Case{7, 20, 2}, Case{20, 256, 4}, Case{3, 24, 1}}) {
    const auto q = values(5, k.dim), K = values(6, k.ncols * k.dim), V = values(7, k.ncols * k.dim);
    std::vector<float> scores(k.ncols), out(k.dim);
    attend(q.data(), K.data(), V.data(), k.ncols, k.dim, k.heads, scores.data(), out.data());
    const int dh = k.dim / k.heads;
    for (int j = 0; j < k.heads; ++j) {
      std::vector<double> p(k.ncols);
      double mx = -1e300, sum = 0;
      for (int t = 0; t < k.ncols; ++t) {
        double s = 0;
        for (int d = 0; d < dh; ++d) s += double(q[j * dh + d]) * K[t * k.dim + j * dh + d];
        p[t] = s / std::sqrt(double(dh));
        mx = std::max(mx, p[t]);
      }
      for (double& v : p) sum += (v = std::exp(v - mx));
      for (int d = 0; d < dh; ++d) {
        double o = 0;
        for (int t = 0; t < k.ncols; ++t) o += p[t] / sum * V[t * k.dim + j * dh + d];
        EXPECT_NEAR(out[j * dh + d], o, 1e-6) << k.ncols << "/" << k.dim << "/" << k.heads;
      }
    }
  }
}

TEST(ConvScratch, PlanCoversEveryConvolutionOfTheEncoder) {
  models::ModelConfig c;
  c.image_size = 64;
  c.cnn_stages = 3;
  c.cnn_channels[0] = 16;
  c.cnn_channels[1] = 32;
  c.cnn_channels[2] = 64;
  uint64_t pad = 0, flat = 0;
  conv_scratch_floats(c, &pad, &flat);
  // The stem reads 3 channels at 64 and writes 16 at 32; stage 0's convs read 16 at 32.
  const ConvGeometry stem = conv_geometry(64, 2), s0 = conv_geometry(32, 1);
  EXPECT_GE(pad, static_cast<uint64_t>(3 * stem.ci_stride));
  EXPECT_GE(pad, static_cast<uint64_t>(16 * s0.ci_stride));
  EXPECT_GE(flat, static_cast<uint64_t>(16 * s0.flat));
  // Stage 0's down-sampling conv reads 16 channels at 32 in six phase planes.
  const ConvGeometry down0 = conv_geometry(32, 2), s2 = conv_geometry(8, 1);
  EXPECT_GE(pad, static_cast<uint64_t>(16 * down0.ci_stride));
  EXPECT_GE(flat, static_cast<uint64_t>(32 * down0.flat));
  EXPECT_GE(pad, static_cast<uint64_t>(64 * s2.ci_stride));
  EXPECT_GE(flat, static_cast<uint64_t>(64 * s2.flat));
}

}  // namespace
}  // namespace smodp::runtime::exec
