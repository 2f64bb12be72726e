#include "reference.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "smodp/models/diffusion.h"

namespace smodp::reference {
namespace {

using Vec = std::vector<double>;
using Mat = std::vector<Vec>;  // rows

struct Model {
  const models::Checkpoint& ck;
  const models::ModelConfig& c;

  const std::vector<float>& t(const std::string& name) const { return ck.at(name); }

  // y = W x + b with W [out, in] read from "<p>.weight".
  Vec lin(const std::string& p, const Vec& x) const {
    const auto& W = t(p + ".weight");
    const auto& B = t(p + ".bias");
    const size_t out = B.size(), in = x.size();
    Vec y(out);
    for (size_t o = 0; o < out; ++o) {
      double s = B[o];
      for (size_t i = 0; i < in; ++i) s += static_cast<double>(W[o * in + i]) * x[i];
      y[o] = s;
    }
    return y;
  }
  Mat lin(const std::string& p, const Mat& X) const {
    Mat Y;
    for (const auto& x : X) Y.push_back(lin(p, x));
    return Y;
  }

  Vec ln(const std::string& p, const Vec& x) const {
    const auto& g = t(p + ".weight");
    const auto& b = t(p + ".bias");
    double m = 0, v = 0;
    for (double a : x) m += a;
    m /= x.size();
    for (double a : x) v += (a - m) * (a - m);
    v /= x.size();
    Vec y(x.size());
    for (size_t i = 0; i < x.size(); ++i) y[i] = (x[i] - m) / std::sqrt(v + 1e-5) * g[i] + b[i];
    return y;
  }
  Mat ln(const std::string& p, const Mat& X) const {
    Mat Y;
    for (const auto& x : X) Y.push_back(ln(p, x));
    return Y;
  }
};

double gelu(double x) {
  return 0.5 * x * (1.0 + std::erf(x / std::sqrt(2.0)));
}
Vec gelu(Vec v) {
  for (double& a : v) a = gelu(a);
  return v;
}

// A feature map: [channel][y][x].
struct Fmap {
  int ch = 0, side = 0;
  Vec v;
  double& at(int c, int y, int x) { return v[(static_cast<size_t>(c) * side + y) * side + x]; }
  double at(int c, int y, int x) const { return v[(static_cast<size_t>(c) * side + y) * side + x]; }
};

Fmap conv(const Model& m, const std::string& p, const Fmap& in, int stride) {
  const auto& W = m.t(p + ".weight");
  const auto& B = m.t(p + ".bias");
  Fmap out;
  out.ch = static_cast<int>(B.size());
  out.side = in.side / stride;
  out.v.assign(static_cast<size_t>(out.ch) * out.side * out.side, 0.0);
  for (int co = 0; co < out.ch; ++co)
    for (int y = 0; y < out.side; ++y)
      for (int x = 0; x < out.side; ++x) {
        double s = B[co];
        for (int ci = 0; ci < in.ch; ++ci)
          for (int ky = 0; ky < 3; ++ky)
            for (int kx = 0; kx < 3; ++kx) {
              const int iy = y * stride + ky - 1, ix = x * stride + kx - 1;
              if (iy < 0 || ix < 0 || iy >= in.side || ix >= in.side) continue;
              s +=
                  W[((static_cast<size_t>(co) * in.ch + ci) * 3 + ky) * 3 + kx] * in.at(ci, iy, ix);
            }
        out.at(co, y, x) = s;
      }
  return out;
}

void gn(const Model& m, const std::string& p, Fmap& f, bool relu) {
  const auto& g = m.t(p + ".weight");
  const auto& b = m.t(p + ".bias");
  const int G = m.c.gn_groups, per = f.ch / G;
  const size_t plane = static_cast<size_t>(f.side) * f.side;
  for (int k = 0; k < G; ++k) {
    double mean = 0, var = 0;
    const size_t n = per * plane;
    for (size_t i = 0; i < n; ++i) mean += f.v[k * n + i];
    mean /= n;
    for (size_t i = 0; i < n; ++i) var += (f.v[k * n + i] - mean) * (f.v[k * n + i] - mean);
    var /= n;
    for (int cc = 0; cc < per; ++cc) {
      const int ch = k * per + cc;
      for (size_t i = 0; i < plane; ++i) {
        double& v = f.v[ch * plane + i];
        v = (v - mean) / std::sqrt(var + 1e-5) * g[ch] + b[ch];
        if (relu) v = std::max(v, 0.0);
      }
    }
  }
}

Mat vision_tokens(const Model& m, const std::vector<uint8_t>& img, int view) {
  const auto& c = m.c;
  const int S = c.image_size;
  const auto& mean = m.t("norm.image_mean");
  const auto& sd = m.t("norm.image_std");
  Fmap x;
  x.ch = 3;
  x.side = S;
  x.v.resize(3 * static_cast<size_t>(S) * S);
  for (int y = 0; y < S; ++y)
    for (int xx = 0; xx < S; ++xx)
      for (int ch = 0; ch < 3; ++ch)
        x.at(ch, y, xx) =
            (img[(static_cast<size_t>(y) * S + xx) * 3 + ch] / 255.0 - mean[ch]) / sd[ch];
  Fmap y = conv(m, "vision.stem", x, 2);
  gn(m, "vision.stem_norm", y, true);
  for (int i = 0; i < c.cnn_stages; ++i) {
    const std::string s = "vision.stages." + std::to_string(i);
    Fmap r = conv(m, s + ".conv1", y, 1);
    gn(m, s + ".norm1", r, true);
    Fmap r2 = conv(m, s + ".conv2", r, 1);
    gn(m, s + ".norm2", r2, false);
    for (size_t k = 0; k < y.v.size(); ++k) y.v[k] = std::max(y.v[k] + r2.v[k], 0.0);
    if (i + 1 < c.cnn_stages) {
      y = conv(m, s + ".down", y, 2);
      gn(m, s + ".down_norm", y, true);
    }
  }
  const int g = c.pool_grid(), cell = y.side / g;
  const auto& ve = m.t("vision.view_embed");
  // A token is cells_per_token consecutive cells (row-major) side by side.
  Mat out;
  Vec v;
  for (int gy = 0; gy < g; ++gy)
    for (int gx = 0; gx < g; ++gx) {
      for (int ch = 0; ch < y.ch; ++ch) {
        double sum = 0.0;
        for (int py = 0; py < cell; ++py)
          for (int px = 0; px < cell; ++px) sum += y.at(ch, gy * cell + py, gx * cell + px);
        v.push_back(sum / (cell * cell));
      }
      if (static_cast<int>(v.size()) < c.vision_token_width()) continue;
      Vec tok = m.lin("vision.proj", v);
      for (int d = 0; d < c.d_model; ++d) tok[d] += ve[static_cast<size_t>(view) * c.d_model + d];
      out.push_back(tok);
      v.clear();
    }
  return out;
}

// Multi-head attention of query rows Q against K, V; allowed(i, j) says whether row i sees j.
template <typename Allowed>
Mat mha(const Mat& Q, const Mat& K, const Mat& V, int heads, Allowed allowed) {
  const int D = static_cast<int>(Q[0].size()), dh = D / heads;
  Mat O(Q.size(), Vec(D, 0.0));
  for (size_t i = 0; i < Q.size(); ++i)
    for (int h = 0; h < heads; ++h) {
      std::vector<double> s;
      std::vector<size_t> cols;
      for (size_t j = 0; j < K.size(); ++j) {
        if (!allowed(i, j)) continue;
        double d = 0;
        for (int k = 0; k < dh; ++k) d += Q[i][h * dh + k] * K[j][h * dh + k];
        s.push_back(d / std::sqrt(static_cast<double>(dh)));
        cols.push_back(j);
      }
      const double mx = *std::max_element(s.begin(), s.end());
      double sum = 0;
      for (double& a : s) sum += (a = std::exp(a - mx));
      for (size_t n = 0; n < s.size(); ++n)
        for (int k = 0; k < dh; ++k) O[i][h * dh + k] += s[n] / sum * V[cols[n]][h * dh + k];
    }
  return O;
}

// Top-k gates of one row of logits (ties to the lower index).
Vec gates_of(const models::ModelConfig& c, const Vec& psi) {
  const int E = c.n_experts;
  Vec p(E);
  double mx = -1e300, sum = 0;
  for (int e = 0; e < E; ++e) mx = std::max(mx, psi[e] / c.router_temperature);
  for (int e = 0; e < E; ++e) sum += (p[e] = std::exp(psi[e] / c.router_temperature - mx));
  for (double& a : p) a /= sum;
  std::vector<int> order(E);
  for (int e = 0; e < E; ++e) order[e] = e;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return p[a] > p[b]; });
  Vec G(E, 0.0);
  double kept = 0;
  for (int j = 0; j < c.top_k; ++j) kept += p[order[j]];
  for (int j = 0; j < c.top_k; ++j)
    G[order[j]] = c.renormalize_gates ? p[order[j]] / kept : p[order[j]];
  return G;
}

}  // namespace

Outputs run(const models::Checkpoint& ck, const Inputs& in, const Options& opts) {
  const auto& c = ck.config;
  const Model m{ck, c};
  const int D = c.d_model, Tc = c.context_tokens(), T = c.total_tokens(), H = c.horizon;
  const int A = c.action_dim, L = c.n_layers;
  Outputs out;

  // Context tokens.
  Mat C;
  for (int v = 0; v < c.n_views; ++v)
    for (int f = 0; f < c.n_frames; ++f)
      for (auto& tok : vision_tokens(m, in.images[v * c.n_frames + f], v)) C.push_back(tok);
  Vec p(c.proprio_dim);
  for (int i = 0; i < c.proprio_dim; ++i) {
    double sd = m.t("norm.proprio_std")[i];
    if (sd < 1e-6) sd = 1.0;
    p[i] = (in.proprio[i] - m.t("norm.proprio_mean")[i]) / sd;
  }
  C.push_back(m.lin("ctx.proprio", p));
  C.push_back(m.lin("ctx.goal", Vec(in.goal.begin(), in.goal.end())));
  if (c.goal_film) {
    // Every vision token (all rows but the last two) times 1 + ctx.film(g), feature by feature.
    const Vec gain = m.lin("ctx.film", Vec(in.goal.begin(), in.goal.end()));
    for (size_t t = 0; t + 2 < C.size(); ++t)
      for (int d = 0; d < D; ++d) C[t][d] *= 1.0 + gain[d];
  }
  for (int t = 0; t < Tc; ++t)
    for (int d = 0; d < D; ++d) C[t][d] += m.t("ctx.pos")[static_cast<size_t>(t) * D + d];

  // Skill predictor.
  const Mat Cn = m.ln("skill.norm", C);
  const auto& qv = m.t("skill.query");
  const Mat Q = {m.lin("skill.attn.q", Vec(qv.begin(), qv.end()))};
  const Mat O = mha(Q, m.lin("skill.attn.k", Cn), m.lin("skill.attn.v", Cn), c.n_heads,
                    [](size_t, size_t) { return true; });
  const Vec a = m.lin("skill.attn.o", O[0]);
  out.z_hat = m.lin("skill.ffn.fc2", gelu(m.lin("skill.ffn.fc1", a)));
  const Vec cvec = m.lin("cond.c", out.z_hat), h_skill = m.lin("cond.z", out.z_hat);

  // Diffusion schedule.
  std::vector<double> abar(c.train_steps);
  models::alphas_cumprod(c, abar.data());
  std::vector<float> x0(static_cast<size_t>(H) * A);
  models::initial_noise(in.seed, x0.data(), H * A);
  Vec x(x0.begin(), x0.end());
  const int ratio = c.train_steps / c.infer_steps;

  auto allowed = [&](size_t i, size_t j) {
    switch (c.attention) {
      case models::AttentionMode::kBlock:
        return (i < static_cast<size_t>(Tc) && j < static_cast<size_t>(Tc)) ||
               i >= static_cast<size_t>(Tc);
      case models::AttentionMode::kCausal:
        return j <= i;
      case models::AttentionMode::kFull:
        return true;
    }
    return true;
  };

  out.experts.assign(L, {});
  for (int step = 0; step < c.infer_steps; ++step) {
    const int s = (c.infer_steps - 1 - step) * ratio;
    std::vector<float> sin_f(D);
    models::step_sinusoid(s, D, sin_f.data());
    const Vec tau = m.lin("time.fc2", gelu(m.lin("time.fc1", Vec(sin_f.begin(), sin_f.end()))));
    Mat Hs = C;
    for (int i = 0; i < H; ++i) {
      Vec xi(x.begin() + i * A, x.begin() + (i + 1) * A);
      Vec tok = m.lin("act.in", xi);
      for (int d = 0; d < D; ++d) tok[d] += m.t("act.pos")[static_cast<size_t>(i) * D + d] + tau[d];
      Hs.push_back(tok);
    }
    for (int l = 0; l < L; ++l) {
      const std::string pre = "layers." + std::to_string(l);
      Mat Yin = Hs;
      for (auto& r : Yin)
        for (int d = 0; d < D; ++d) r[d] += cvec[d];
      const Mat Y = m.ln(pre + ".norm1", Yin);
      const Mat Att = mha(m.lin(pre + ".attn.q", Y), m.lin(pre + ".attn.k", Y),
                          m.lin(pre + ".attn.v", Y), c.n_heads, allowed);
      Mat X = Hs;
      for (int t = 0; t < T; ++t) {
        const Vec o = m.lin(pre + ".attn.o", Att[t]);
        for (int d = 0; d < D; ++d) X[t][d] += o[d];
      }
      const Mat Xn = m.ln(pre + ".norm2", X);
      Mat Hn = X;
      if (!c.has_moe()) {
        for (int t = 0; t < T; ++t) {
          const Vec f = m.lin(pre + ".ffn.fc2", gelu(m.lin(pre + ".ffn.fc1", Xn[t])));
          for (int d = 0; d < D; ++d) Hn[t][d] += f[d];
        }
      } else {
        auto router = [&](const Vec& row) {
          return m.lin(pre + ".router.fc2", gelu(m.lin(pre + ".router.fc1", row)));
        };
        const Vec chunk_row = c.routing == models::RoutingMode::kSkill ? h_skill : tau;
        const Vec chunk_gates = gates_of(c, router(chunk_row));
        out.experts[l].clear();
        for (int e = 0; e < c.n_experts; ++e)
          if (chunk_gates[e] > 0) out.experts[l].push_back(e);
        for (int t = 0; t < T; ++t) {
          const Vec G = t < Tc ? gates_of(c, router(X[t])) : chunk_gates;
          for (int e = 0; e < c.n_experts; ++e) {
            if (G[e] == 0.0 && !opts.dense_experts) continue;
            const std::string ep = pre + ".experts." + std::to_string(e);
            const Vec f = m.lin(ep + ".fc2", gelu(m.lin(ep + ".fc1", Xn[t])));
            for (int d = 0; d < D; ++d) Hn[t][d] += G[e] * f[d];
          }
        }
      }
      Hs = Hn;
    }
    Vec eps(static_cast<size_t>(H) * A);
    for (int i = 0; i < H; ++i) {
      const Vec e = m.lin("head.out", m.ln("head.norm", Hs[Tc + i]));
      for (int j = 0; j < A; ++j) eps[i * A + j] = e[j];
    }
    out.eps.push_back(eps);
    const double ab = abar[s], ab_prev = s - ratio >= 0 ? abar[s - ratio] : 1.0;
    // docs/model.md §9: the head's output is eps, or v = sqrt(ab) eps - sqrt(1 - ab) x0.
    const bool v = c.prediction == models::Prediction::kV;
    for (size_t k = 0; k < x.size(); ++k) {
      const double o = eps[k];
      const double e = v ? std::sqrt(1 - ab) * x[k] + std::sqrt(ab) * o : o;
      const double x0k = v ? std::sqrt(ab) * x[k] - std::sqrt(1 - ab) * o
                           : (x[k] - std::sqrt(1 - ab) * o) / std::sqrt(ab);
      x[k] = std::sqrt(ab_prev) * std::clamp(x0k, -1.0, 1.0) + std::sqrt(1 - ab_prev) * e;
    }
  }
  out.actions.resize(x.size());
  const auto& lo = m.t("norm.action_min");
  const auto& hi = m.t("norm.action_max");
  for (int i = 0; i < H; ++i)
    for (int j = 0; j < A; ++j) {
      const double r = static_cast<double>(hi[j]) - lo[j];
      const double v = x[i * A + j];
      out.actions[i * A + j] = r < 1e-4 ? 0.5 * (lo[j] + hi[j]) : (v + 1) * 0.5 * r + lo[j];
    }
  return out;
}

double rel_max_diff(const float* a, const double* b, size_t n) {
  double num = 0, den = 0;
  for (size_t i = 0; i < n; ++i) {
    num = std::max(num, std::fabs(a[i] - b[i]));
    den = std::max(den, std::fabs(b[i]));
  }
  return den > 0 ? num / den : num;
}

double rel_max_diff(const float* a, const float* b, size_t n) {
  std::vector<double> bd(b, b + n);
  return rel_max_diff(a, bd.data(), n);
}

}  // namespace smodp::reference
