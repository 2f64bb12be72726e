// Finite-difference checks of every op's backward, in double, plus the behaviour of the
// gate selection and the contrastive weights.
#include <gtest/gtest.h>

#include "grad_check.h"
#include "smodp/trainer/ops.h"
#include "smodp/trainer/ops_attention.h"
#include "smodp/trainer/ops_conv.h"
#include "smodp/trainer/ops_losses.h"
#include "smodp/trainer/ops_moe.h"

namespace smodp::trainer {
namespace {

using testing::expect_gradient;
using testing::randn;
using M = Mat<double>;

M as_mat(const std::vector<double>& v, int r, int c) {
  return CMatMap<double>(v.data(), r, c);
}
std::vector<double> as_vec(const M& m) {
  return {m.data(), m.data() + m.size()};
}
double dot(const M& a, const std::vector<double>& r) {
  return CMatMap<double>(r.data(), a.rows(), a.cols()).cwiseProduct(a).sum();
}

class OpsGrad : public ::testing::Test {
 protected:
  std::mt19937_64 rng{1234};
};

TEST_F(OpsGrad, Linear) {
  const int n = 3, in = 5, out = 4;
  auto x = randn(rng, n * in), w = randn(rng, out * in), b = randn(rng, out),
       r = randn(rng, n * out);
  auto f = [&] {
    M y;
    Linear<double>::forward({w.data(), b.data(), in, out}, as_mat(x, n, in), y);
    return dot(y, r);
  };
  std::vector<double> gw(out * in, 0.0), gb(out, 0.0);
  M dx;
  Linear<double>::backward({w.data(), b.data(), in, out}, as_mat(x, n, in), as_mat(r, n, out),
                           {gw.data(), gb.data()}, &dx);
  expect_gradient("x", f, x, as_vec(dx));
  expect_gradient("w", f, w, gw);
  expect_gradient("b", f, b, gb);
}

TEST_F(OpsGrad, LayerNorm) {
  const int n = 3, d = 6;
  auto x = randn(rng, n * d), w = randn(rng, d), b = randn(rng, d), r = randn(rng, n * d);
  auto f = [&] {
    M y;
    LayerNorm<double>::Cache c;
    LayerNorm<double>::forward({w.data(), b.data(), d}, as_mat(x, n, d), y, c);
    return dot(y, r);
  };
  M y, dx;
  LayerNorm<double>::Cache c;
  LayerNorm<double>::forward({w.data(), b.data(), d}, as_mat(x, n, d), y, c);
  // Biased variance, eps 1e-5: a known row.
  EXPECT_NEAR(c.xhat.row(0).mean(), 0.0, 1e-12);
  EXPECT_NEAR(c.xhat.row(0).squaredNorm() / d, 1.0, 1e-3);
  std::vector<double> gw(d, 0.0), gb(d, 0.0);
  LayerNorm<double>::backward({w.data(), b.data(), d}, c, as_mat(r, n, d), {gw.data(), gb.data()},
                              dx);
  expect_gradient("x", f, x, as_vec(dx));
  expect_gradient("w", f, w, gw);
  expect_gradient("b", f, b, gb);
}

TEST_F(OpsGrad, GeluIsExactAndDifferentiates) {
  M one(1, 1);
  one(0, 0) = 1.0;
  M y;
  Gelu<double>::forward(one, y);
  EXPECT_NEAR(y(0, 0), 0.8413447460685429, 1e-15);  // 0.5 (1 + erf(1/sqrt 2)), not tanh's
  auto x = randn(rng, 12, 2.0), r = randn(rng, 12);
  auto f = [&] {
    M o;
    Gelu<double>::forward(as_mat(x, 3, 4), o);
    return dot(o, r);
  };
  M dx;
  Gelu<double>::backward(as_mat(x, 3, 4), as_mat(r, 3, 4), dx);
  expect_gradient("x", f, x, as_vec(dx));
}

TEST_F(OpsGrad, Relu) {
  auto x = randn(rng, 20), r = randn(rng, 20);
  for (auto& v : x) v += v > 0 ? 0.1 : -0.1;  // away from the kink
  auto f = [&] {
    M o = as_mat(x, 4, 5);
    Relu<double>::forward_inplace(o);
    return dot(o, r);
  };
  M o = as_mat(x, 4, 5), dx;
  Relu<double>::forward_inplace(o);
  Relu<double>::backward(o, as_mat(r, 4, 5), dx);
  expect_gradient("x", f, x, as_vec(dx));
}

TEST_F(OpsGrad, SoftmaxWithTemperature) {
  auto x = randn(rng, 12), r = randn(rng, 12);
  const double temp = 0.7;
  auto f = [&] {
    M y;
    Softmax<double>::forward(as_mat(x, 3, 4), temp, y);
    return dot(y, r);
  };
  M y, dx;
  Softmax<double>::forward(as_mat(x, 3, 4), temp, y);
  EXPECT_NEAR(y.row(1).sum(), 1.0, 1e-12);
  Softmax<double>::backward(y, as_mat(r, 3, 4), temp, dx);
  expect_gradient("x", f, x, as_vec(dx));
}

TEST_F(OpsGrad, Mlp) {
  const int n = 2, in = 4, hid = 6, out = 3;
  auto x = randn(rng, n * in), w1 = randn(rng, hid * in), b1 = randn(rng, hid);
  auto w2 = randn(rng, out * hid), b2 = randn(rng, out), r = randn(rng, n * out);
  LinearParams<double> p1{w1.data(), b1.data(), in, hid}, p2{w2.data(), b2.data(), hid, out};
  auto f = [&] {
    M y;
    Mlp<double>::Cache c;
    Mlp<double>::forward(p1, p2, as_mat(x, n, in), y, c);
    return dot(y, r);
  };
  M y, dx, scratch;
  Mlp<double>::Cache c;
  Mlp<double>::forward(p1, p2, as_mat(x, n, in), y, c);
  std::vector<double> g1(hid * in, 0.0), gb1(hid, 0.0), g2(out * hid, 0.0), gb2(out, 0.0);
  Mlp<double>::backward(p1, p2, as_mat(x, n, in), c, as_mat(r, n, out), {g1.data(), gb1.data()},
                        {g2.data(), gb2.data()}, &dx, false, scratch);
  expect_gradient("x", f, x, as_vec(dx));
  expect_gradient("fc1.w", f, w1, g1);
  expect_gradient("fc1.b", f, b1, gb1);
  expect_gradient("fc2.w", f, w2, g2);
  expect_gradient("fc2.b", f, b2, gb2);
}

TEST_F(OpsGrad, RowNormalize) {
  auto x = randn(rng, 12), r = randn(rng, 12);
  auto f = [&] {
    M y;
    std::vector<double> n;
    RowNormalize<double>::forward(as_mat(x, 3, 4), y, n);
    return dot(y, r);
  };
  M y, dx;
  std::vector<double> n;
  RowNormalize<double>::forward(as_mat(x, 3, 4), y, n);
  EXPECT_NEAR(y.row(2).norm(), 1.0, 1e-12);
  RowNormalize<double>::backward(y, n, as_mat(r, 3, 4), dx);
  expect_gradient("x", f, x, as_vec(dx));
  // A zero row stays zero instead of dividing by zero.
  M z = M::Zero(1, 3);
  RowNormalize<double>::forward(z, y, n);
  EXPECT_EQ(y.norm(), 0.0);
}

void conv_check(std::mt19937_64& rng, int stride) {
  const int cin = 2, cout = 3, side = 5, os = conv_out_side(side, stride);
  auto x = randn(rng, cin * side * side), w = randn(rng, cout * cin * 9), b = randn(rng, cout);
  auto r = randn(rng, cout * os * os);
  ConvParams<double> p{w.data(), b.data(), cin, cout};
  auto f = [&] {
    M y, col;
    Conv3x3<double>::forward(p, stride, side, as_mat(x, cin, side * side), y, col);
    return dot(y, r);
  };
  // One output by hand: zero padding at the corner.
  M y, col, dx, dcol;
  Conv3x3<double>::forward(p, stride, side, as_mat(x, cin, side * side), y, col);
  double ref = b[1];
  for (int ci = 0; ci < cin; ++ci)
    for (int ky = 1; ky < 3; ++ky)
      for (int kx = 1; kx < 3; ++kx)
        ref +=
            w[((1 * cin + ci) * 3 + ky) * 3 + kx] * x[ci * side * side + (ky - 1) * side + kx - 1];
  EXPECT_NEAR(y(1, 0), ref, 1e-12);
  std::vector<double> gw(w.size(), 0.0), gb(b.size(), 0.0);
  Conv3x3<double>::backward(p, stride, side, as_mat(x, cin, side * side), as_mat(r, cout, os * os),
                            {gw.data(), gb.data()}, &dx, false, col, dcol);
  expect_gradient("x", f, x, as_vec(dx));
  expect_gradient("w", f, w, gw);
  expect_gradient("b", f, b, gb);
}

TEST_F(OpsGrad, Conv3x3Stride1) {
  conv_check(rng, 1);
}
TEST_F(OpsGrad, Conv3x3Stride2) {
  conv_check(rng, 2);
}

TEST_F(OpsGrad, GroupNorm) {
  const int C = 4, n = 6, groups = 2;
  auto x = randn(rng, C * n), w = randn(rng, C), b = randn(rng, C), r = randn(rng, C * n);
  AffineParams<double> p{w.data(), b.data(), C};
  auto f = [&] {
    M y;
    GroupNorm<double>::Cache c;
    GroupNorm<double>::forward(p, groups, as_mat(x, C, n), y, c);
    return dot(y, r);
  };
  M y, dx;
  GroupNorm<double>::Cache c;
  GroupNorm<double>::forward(p, groups, as_mat(x, C, n), y, c);
  EXPECT_NEAR(c.xhat.topRows(2).mean(), 0.0, 1e-12);  // statistics over the whole group
  std::vector<double> gw(C, 0.0), gb(C, 0.0);
  GroupNorm<double>::backward(p, groups, c, as_mat(r, C, n), {gw.data(), gb.data()}, dx);
  expect_gradient("x", f, x, as_vec(dx));
  expect_gradient("w", f, w, gw);
  expect_gradient("b", f, b, gb);
}

TEST_F(OpsGrad, AvgPoolTokens) {
  const int C = 2, side = 4, grid = 2;
  auto x = randn(rng, C * side * side), r = randn(rng, grid * grid * C);
  auto f = [&] {
    M t;
    AvgPoolTokens<double>::forward(as_mat(x, C, side * side), side, grid, t);
    return dot(t, r);
  };
  M t, dx;
  AvgPoolTokens<double>::forward(as_mat(x, C, side * side), side, grid, t);
  // Cell 1 is the top-right 2x2 block (row-major cells).
  EXPECT_NEAR(t(1, 0), (x[2] + x[3] + x[6] + x[7]) / 4, 1e-12);
  AvgPoolTokens<double>::backward(as_mat(r, grid * grid, C), side, grid, dx);
  expect_gradient("x", f, x, as_vec(dx));
}

void attention_check(std::mt19937_64& rng, AttnMask mask, int tq, int tk) {
  const int D = 8, heads = 2;
  auto q = randn(rng, tq * D), k = randn(rng, tk * D), v = randn(rng, tk * D);
  auto r = randn(rng, tq * D);
  auto f = [&] {
    M o;
    Attention<double>::Cache c;
    Attention<double>::forward(as_mat(q, tq, D), as_mat(k, tk, D), as_mat(v, tk, D), heads, mask, o,
                               c);
    return dot(o, r);
  };
  M o, dq, dk, dv, s;
  Attention<double>::Cache c;
  Attention<double>::forward(as_mat(q, tq, D), as_mat(k, tk, D), as_mat(v, tk, D), heads, mask, o,
                             c);
  for (int h = 0; h < heads; ++h)
    for (int i = 0; i < tq; ++i)
      for (int j = 0; j < tk; ++j)
        if (!mask.allowed(i, j)) {
          EXPECT_EQ(c.probs[h](i, j), 0.0);
        }
  Attention<double>::backward(as_mat(q, tq, D), as_mat(k, tk, D), as_mat(v, tk, D), heads, c,
                              as_mat(r, tq, D), dq, dk, dv, s);
  expect_gradient("q", f, q, as_vec(dq));
  expect_gradient("k", f, k, as_vec(dk));
  expect_gradient("v", f, v, as_vec(dv));
}

TEST_F(OpsGrad, CrossAttention) {
  attention_check(rng, AttnMask{}, 1, 5);
}

TEST_F(OpsGrad, SelfAttentionMasks) {
  for (auto mode : {models::AttentionMode::kBlock, models::AttentionMode::kCausal,
                    models::AttentionMode::kFull}) {
    AttnMask m;
    m.none = false;
    m.mode = mode;
    m.n_ctx = 3;
    SCOPED_TRACE(models::to_string(mode));
    attention_check(rng, m, 6, 6);
  }
}

TEST_F(OpsGrad, TopKGateSelectsAndDifferentiates) {
  // Ties go to the lower expert index.
  M tie(1, 4);
  tie << 0.5, 1.0, 1.0, 1.0;
  TopKGate<double>::Cache tc;
  TopKGate<double>::forward(tie, 1.0, 2, false, tc);
  EXPECT_EQ(std::vector<int>(tc.kept.begin(), tc.kept.end()), (std::vector<int>{0, 1, 1, 0}));

  const int n = 3, E = 4;
  for (bool renorm : {false, true}) {
    SCOPED_TRACE(renorm ? "renormalised" : "raw");
    auto x = randn(rng, n * E), rg = randn(rng, n * E), rp = randn(rng, n * E);
    const double temp = 0.8;
    TopKGate<double>::Cache c;
    TopKGate<double>::forward(as_mat(x, n, E), temp, 2, renorm, c);
    const auto kept = c.kept;
    auto f = [&] {
      TopKGate<double>::Cache cc;
      TopKGate<double>::forward(as_mat(x, n, E), temp, 2, renorm, cc);
      EXPECT_EQ(cc.kept, kept) << "selection changed under the perturbation";
      return dot(cc.gate, rg) + dot(cc.p, rp);
    };
    for (int i = 0; i < n; ++i) {
      int count = 0;
      double sum = 0;
      for (int e = 0; e < E; ++e) {
        count += c.kept[i * E + e];
        sum += c.gate(i, e);
      }
      EXPECT_EQ(count, 2);
      if (renorm) {
        EXPECT_NEAR(sum, 1.0, 1e-12);
      }
    }
    M dl, s;
    const M dp = as_mat(rp, n, E);
    TopKGate<double>::backward(c, temp, renorm, as_mat(rg, n, E), &dp, dl, s);
    expect_gradient("logits", f, x, as_vec(dl));
  }
}

TEST_F(OpsGrad, MoeDispatchGatheredRows) {
  const int n = 5, D = 4, F = 6, E = 3;
  std::vector<std::vector<double>> w1(E), b1(E), w2(E), b2(E);
  std::vector<ExpertParams<double>> p(E);
  for (int e = 0; e < E; ++e) {
    w1[e] = randn(rng, F * D);
    b1[e] = randn(rng, F);
    w2[e] = randn(rng, D * F);
    b2[e] = randn(rng, D);
    p[e] = {{w1[e].data(), b1[e].data(), D, F}, {w2[e].data(), b2[e].data(), F, D}};
  }
  auto x = randn(rng, n * D), logits = randn(rng, n * E), r = randn(rng, n * D);
  TopKGate<double>::Cache gate;
  TopKGate<double>::forward(as_mat(logits, n, E), 1.0, 2, false, gate);
  auto f = [&] {
    M out = M::Zero(n, D);
    MoeDispatch<double>::Cache c;
    MoeDispatch<double>::forward(p, as_mat(x, n, D), gate, out, c);
    return dot(out, r);
  };
  M out = M::Zero(n, D), dx = M::Zero(n, D), dgate, s;
  MoeDispatch<double>::Cache c;
  MoeDispatch<double>::forward(p, as_mat(x, n, D), gate, out, c);
  std::vector<std::vector<double>> g1(E), gb1(E), g2(E), gb2(E);
  std::vector<ExpertGrads<double>> g(E);
  for (int e = 0; e < E; ++e) {
    g1[e].assign(F * D, 0.0);
    gb1[e].assign(F, 0.0);
    g2[e].assign(D * F, 0.0);
    gb2[e].assign(D, 0.0);
    g[e] = {{g1[e].data(), gb1[e].data()}, {g2[e].data(), gb2[e].data()}};
  }
  MoeDispatch<double>::backward(p, gate, c, as_mat(r, n, D), g, dx, dgate, s);
  expect_gradient("x", f, x, as_vec(dx));
  for (int e = 0; e < E; ++e) {
    if (c.e[e].rows.empty()) continue;
    expect_gradient("fc1.w", f, w1[e], g1[e]);
    expect_gradient("fc2.b", f, b2[e], gb2[e]);
  }
  // d/dG: perturb the gate values themselves.
  auto gv = as_vec(gate.gate);
  auto fg = [&] {
    TopKGate<double>::Cache g2c = gate;
    g2c.gate = as_mat(gv, n, E);
    M o = M::Zero(n, D);
    MoeDispatch<double>::Cache cc;
    MoeDispatch<double>::forward(p, as_mat(x, n, D), g2c, o, cc);
    return dot(o, r);
  };
  std::vector<size_t> kept_idx;
  for (size_t j = 0; j < gate.kept.size(); ++j)
    if (gate.kept[j]) kept_idx.push_back(j);
  expect_gradient("gate", fg, gv, as_vec(dgate), kept_idx);
}

TEST(ContrastiveWeights, KeepsTopMPerRowWithTies) {
  EXPECT_EQ(keep_count(0.1f, 11), 1);  // 0.1f * 10 is not 2
  EXPECT_EQ(keep_count(0.5, 4), 2);
  EXPECT_EQ(keep_count(0.5, 1), 0);
  M u(4, 2);
  u << 1, 0, 1, 0, 1, 0, 0, 1;                    // rows 0..2 identical, row 3 orthogonal
  const M w = contrast_weights<double>(u, 0.34);  // m = ceil(1.02) = 2
  EXPECT_EQ(w(0, 1), 1.0);
  EXPECT_EQ(w(0, 2), 1.0);
  EXPECT_EQ(w(0, 0), 0.0);
  EXPECT_EQ(w.row(3).sum(), 0.0);
  const M w1 = contrast_weights<double>(u, 0.1);  // m = 1: the tie goes to the lower j
  EXPECT_EQ(w1(2, 0), 1.0);
  EXPECT_EQ(w1(2, 1), 0.0);
}

TEST_F(OpsGrad, WeightedCe) {
  const int B = 4;
  auto lg = randn(rng, B * B);
  M w = M::Zero(B, B);
  w(0, 1) = 0.7;
  w(0, 2) = 0.2;
  w(2, 3) = 0.5;  // rows 1 and 3 have no weight and are left out
  auto f = [&] { return weighted_ce<double>(as_mat(lg, B, B), w); };
  M dlg;
  const double loss = weighted_ce<double>(as_mat(lg, B, B), w, &dlg);
  // By hand for the two rows with weight.
  const M l = as_mat(lg, B, B);
  auto lsm = [&](int i, int j) { return l(i, j) - std::log(l.row(i).array().exp().sum()); };
  const double ref = -0.5 * ((0.7 * lsm(0, 1) + 0.2 * lsm(0, 2)) / 0.9 + lsm(2, 3));
  EXPECT_NEAR(loss, ref, 1e-12);
  expect_gradient("logits", f, lg, as_vec(dlg));
  M none;
  EXPECT_EQ(weighted_ce<double>(as_mat(lg, B, B), M::Zero(B, B), &none), 0.0);
  EXPECT_EQ(none.size(), 0);
}

// The contrastive terms chain norm(.), <a_i, b_j> / tau and weighted_ce; the gradient reaches
// the un-normalised z_hat (InterCL) and both sides of <r_i, r_j> (IntraCL).
TEST_F(OpsGrad, ContrastiveTerms) {
  const int B = 4, n = 3;
  auto z = randn(rng, B * n), u = randn(rng, B * n);
  M un = as_mat(u, B, n);
  for (int i = 0; i < B; ++i) un.row(i).normalize();
  M w = M::Zero(B, B);
  w(0, 1) = 0.7;
  w(0, 2) = 0.2;
  w(2, 3) = 0.5;
  const double tau = 0.3;
  auto f_inter = [&] { return inter_cl<double>(as_mat(z, B, n), un, w, tau); };
  M dz;
  const double inter = inter_cl<double>(as_mat(z, B, n), un, w, tau, &dz);
  M zn = as_mat(z, B, n);
  for (int i = 0; i < B; ++i) zn.row(i).normalize();
  EXPECT_NEAR(inter, weighted_ce<double>(zn * un.transpose() / tau, w), 1e-12);
  expect_gradient("z_hat", f_inter, z, as_vec(dz));

  models::ModelConfig cfg;
  cfg.intra_layers_mask = 1;  // layer 0 only
  cfg.contrastive_temperature = static_cast<float>(tau);
  cfg.lambda_intra = 1.0f;
  auto f_intra = [&] { return intra_cl<double>(cfg, {as_mat(z, B, n)}, w); };
  std::vector<M> dr;
  intra_cl<double>(cfg, {as_mat(z, B, n)}, w, &dr);
  expect_gradient("psi", f_intra, z, as_vec(dr[0]));
}

TEST_F(OpsGrad, Diffusion) {
  auto p = randn(rng, 12);
  const std::vector<float> eps = {0.1f, -0.2f, 0.3f, 0.4f, -0.5f, 0.6f,
                                  0.7f, 0.8f,  0.9f, -1.f, 1.1f,  1.2f};
  auto run = [&](std::vector<M>* d) {
    const M a = as_mat(p, 2, 3), b = as_mat(std::vector<double>(p.begin() + 6, p.end()), 2, 3);
    return diffusion<double>({&a, &b}, eps, d);
  };
  std::vector<M> d;
  run(&d);
  std::vector<double> grad(as_vec(d[0]));
  for (double v : as_vec(d[1])) grad.push_back(v);
  expect_gradient(
      "eps_hat", [&] { return run(nullptr); }, p, grad);
}

// Per-sample weights scale each sample's term and its gradient: weights (1, 1) are the
// unweighted loss, (0, 3) drop the first sample and triple the second; the gradient still
// matches finite differences.
TEST_F(OpsGrad, DiffusionWeightsEachSample) {
  auto p = randn(rng, 12);
  const std::vector<float> eps(12, 0.25f);
  const M a = as_mat(p, 2, 3), b = as_mat(std::vector<double>(p.begin() + 6, p.end()), 2, 3);
  const std::vector<float> ones = {1, 1}, w = {0, 3};
  const double plain = diffusion<double>({&a, &b}, eps);
  EXPECT_DOUBLE_EQ(diffusion<double>({&a, &b}, eps, nullptr, &ones), plain);
  const double only_b = diffusion<double>({&b}, std::vector<float>(6, 0.25f));
  EXPECT_NEAR(diffusion<double>({&a, &b}, eps, nullptr, &w), 3 * only_b / 2, 1e-12);
  auto run = [&](std::vector<M>* d) {
    const M a2 = as_mat(p, 2, 3), b2 = as_mat(std::vector<double>(p.begin() + 6, p.end()), 2, 3);
    return diffusion<double>({&a2, &b2}, eps, d, &w);
  };
  std::vector<M> d;
  run(&d);
  EXPECT_EQ(d[0].norm(), 0.0);
  std::vector<double> grad(as_vec(d[0]));
  for (double v : as_vec(d[1])) grad.push_back(v);
  expect_gradient(
      "eps_hat", [&] { return run(nullptr); }, p, grad);
}

}  // namespace
}  // namespace smodp::trainer
