// The parameter views and the forward pass of one sample (docs/model.md §1-§8).
#include <cmath>
#include <cstdio>

#include "model_net.h"
#include "smodp/models/normalize.h"

namespace smodp::trainer::detail {

template <class T>
Net<T> build_net(const models::ModelConfig& cfg,
                 const std::function<const T*(const char*)>& lookup) {
  char n[96];
  auto lin = [&](const char* prefix, int out, int in) {
    LinearParams<T> p;
    std::snprintf(n, sizeof(n), "%s.weight", prefix);
    p.w = lookup(n);
    std::snprintf(n, sizeof(n), "%s.bias", prefix);
    p.b = lookup(n);
    p.in = in;
    p.out = out;
    return p;
  };
  auto aff = [&](const char* prefix, int width) {
    AffineParams<T> p;
    std::snprintf(n, sizeof(n), "%s.weight", prefix);
    p.w = lookup(n);
    std::snprintf(n, sizeof(n), "%s.bias", prefix);
    p.b = lookup(n);
    p.n = width;
    return p;
  };
  auto conv = [&](const char* prefix, int cout, int cin) {
    ConvParams<T> p;
    std::snprintf(n, sizeof(n), "%s.weight", prefix);
    p.w = lookup(n);
    std::snprintf(n, sizeof(n), "%s.bias", prefix);
    p.b = lookup(n);
    p.cin = cin;
    p.cout = cout;
    return p;
  };
  const int D = cfg.d_model;
  char pre[64];
  Net<T> net;
  net.image_mean = lookup("norm.image_mean");
  net.image_std = lookup("norm.image_std");
  net.proprio_mean = lookup("norm.proprio_mean");
  net.proprio_std = lookup("norm.proprio_std");
  net.stem = conv("vision.stem", cfg.cnn_channels[0], 3);
  net.stem_norm = aff("vision.stem_norm", cfg.cnn_channels[0]);
  net.stages.resize(cfg.cnn_stages);
  for (int i = 0; i < cfg.cnn_stages; ++i) {
    const int c = cfg.cnn_channels[i];
    auto& st = net.stages[i];
    std::snprintf(pre, sizeof(pre), "vision.stages.%d.conv1", i);
    st.conv1 = conv(pre, c, c);
    std::snprintf(pre, sizeof(pre), "vision.stages.%d.norm1", i);
    st.norm1 = aff(pre, c);
    std::snprintf(pre, sizeof(pre), "vision.stages.%d.conv2", i);
    st.conv2 = conv(pre, c, c);
    std::snprintf(pre, sizeof(pre), "vision.stages.%d.norm2", i);
    st.norm2 = aff(pre, c);
    if (i + 1 < cfg.cnn_stages) {
      std::snprintf(pre, sizeof(pre), "vision.stages.%d.down", i);
      st.down = conv(pre, cfg.cnn_channels[i + 1], c);
      std::snprintf(pre, sizeof(pre), "vision.stages.%d.down_norm", i);
      st.down_norm = aff(pre, cfg.cnn_channels[i + 1]);
    }
  }
  net.vision_proj = lin("vision.proj", D, cfg.cnn_out_channels());
  net.view_embed = lookup("vision.view_embed");
  net.ctx_proprio = lin("ctx.proprio", D, cfg.proprio_dim);
  net.ctx_goal = lin("ctx.goal", D, cfg.text_dim);
  net.ctx_pos = lookup("ctx.pos");
  net.skill_query = lookup("skill.query");
  net.skill_norm = aff("skill.norm", D);
  net.skill_q = lin("skill.attn.q", D, D);
  net.skill_k = lin("skill.attn.k", D, D);
  net.skill_v = lin("skill.attn.v", D, D);
  net.skill_o = lin("skill.attn.o", D, D);
  net.skill_fc1 = lin("skill.ffn.fc1", cfg.skill_hidden, D);
  net.skill_fc2 = lin("skill.ffn.fc2", cfg.text_dim, cfg.skill_hidden);
  net.cond_c = lin("cond.c", D, cfg.text_dim);
  net.cond_z = lin("cond.z", D, cfg.text_dim);
  net.act_in = lin("act.in", D, cfg.action_dim);
  net.act_pos = lookup("act.pos");
  net.time_fc1 = lin("time.fc1", D, D);
  net.time_fc2 = lin("time.fc2", D, D);
  net.layers.resize(cfg.n_layers);
  for (int l = 0; l < cfg.n_layers; ++l) {
    auto& L = net.layers[l];
    std::snprintf(pre, sizeof(pre), "layers.%d.norm1", l);
    L.norm1 = aff(pre, D);
    std::snprintf(pre, sizeof(pre), "layers.%d.norm2", l);
    L.norm2 = aff(pre, D);
    const char* qkvo[4] = {"q", "k", "v", "o"};
    LinearParams<T>* dst[4] = {&L.q, &L.k, &L.v, &L.o};
    for (int j = 0; j < 4; ++j) {
      std::snprintf(pre, sizeof(pre), "layers.%d.attn.%s", l, qkvo[j]);
      *dst[j] = lin(pre, D, D);
    }
    if (cfg.has_moe()) {
      std::snprintf(pre, sizeof(pre), "layers.%d.router.fc1", l);
      L.router_fc1 = lin(pre, cfg.router_hidden, D);
      std::snprintf(pre, sizeof(pre), "layers.%d.router.fc2", l);
      L.router_fc2 = lin(pre, cfg.n_experts, cfg.router_hidden);
      L.experts.resize(cfg.n_experts);
      for (int e = 0; e < cfg.n_experts; ++e) {
        std::snprintf(pre, sizeof(pre), "layers.%d.experts.%d.fc1", l, e);
        L.experts[e].fc1 = lin(pre, cfg.expert_hidden, D);
        std::snprintf(pre, sizeof(pre), "layers.%d.experts.%d.fc2", l, e);
        L.experts[e].fc2 = lin(pre, D, cfg.expert_hidden);
      }
    } else {
      std::snprintf(pre, sizeof(pre), "layers.%d.ffn.fc1", l);
      L.ffn_fc1 = lin(pre, cfg.dense_hidden(), D);
      std::snprintf(pre, sizeof(pre), "layers.%d.ffn.fc2", l);
      L.ffn_fc2 = lin(pre, D, cfg.dense_hidden());
    }
  }
  net.head_norm = aff("head.norm", D);
  net.head_out = lin("head.out", cfg.action_dim, D);
  return net;
}

namespace {

// y = ReLU(GN(Conv_stride(x))), keeping what the backward pass needs.
template <class T>
void conv_gn_relu(const ConvParams<T>& cp, const AffineParams<T>& np, int groups, int stride,
                  int side, const Mat<T>& x, typename GroupNorm<T>::Cache& nc, Mat<T>& y,
                  Scratch<T>& s) {
  Conv3x3<T>::forward(cp, stride, side, x, s.a, s.col);
  GroupNorm<T>::forward(np, groups, s.a, y, nc);
  Relu<T>::forward_inplace(y);
}

template <class T>
void vision_forward(const models::ModelConfig& cfg, const Net<T>& net, ImageTape<T>& im,
                    Scratch<T>& s) {
  const int G = cfg.gn_groups;
  int side = cfg.image_size;
  conv_gn_relu(net.stem, net.stem_norm, G, 2, side, im.x, im.stem_norm, im.y0, s);
  side = conv_out_side(side, 2);
  im.stages.resize(cfg.cnn_stages);
  const Mat<T>* y = &im.y0;
  for (int i = 0; i < cfg.cnn_stages; ++i) {
    auto& st = im.stages[i];
    const auto& ps = net.stages[i];
    conv_gn_relu(ps.conv1, ps.norm1, G, 1, side, *y, st.n1, st.r, s);
    Conv3x3<T>::forward(ps.conv2, 1, side, st.r, s.a, s.col);
    GroupNorm<T>::forward(ps.norm2, G, s.a, st.y_mid, st.n2);
    st.y_mid += *y;
    Relu<T>::forward_inplace(st.y_mid);
    y = &st.y_mid;
    if (i + 1 < cfg.cnn_stages) {
      conv_gn_relu(ps.down, ps.down_norm, G, 2, side, st.y_mid, st.nd, st.y_out, s);
      side = conv_out_side(side, 2);
      y = &st.y_out;
    }
  }
}

}  // namespace

template <class T>
void forward_sample(const models::ModelConfig& cfg, const Net<T>& net, const Batch& batch, int i,
                    const double* alphas_cumprod, SampleTape<T>& tp, Scratch<T>& s) {
  const int D = cfg.d_model, S = cfg.image_size, M = cfg.n_views * cfg.n_frames;
  const int g = cfg.pool_grid(), g2 = g * g, Tc = cfg.context_tokens(), H = cfg.horizon;
  const int A = cfg.action_dim, P = cfg.proprio_dim, U = cfg.text_dim, E = cfg.n_experts;
  const int T_all = cfg.total_tokens();

  // §1-§2: normalised images through the shared CNN, pooled to g x g tokens each.
  tp.images.resize(M);
  tp.pooled.resize(M * g2, cfg.cnn_out_channels());
  const size_t img_px = static_cast<size_t>(S) * S * 3;
  for (int m = 0; m < M; ++m) {
    ImageTape<T>& im = tp.images[m];
    const float* px = batch.images.data() + (static_cast<size_t>(i) * M + m) * img_px;
    im.x.resize(3, S * S);
    for (int c = 0; c < 3; ++c) {
      const T mean = net.image_mean[c], inv = T(1) / net.image_std[c];
      for (int p = 0; p < S * S; ++p) im.x(c, p) = (T(px[p * 3 + c]) / T(255) - mean) * inv;
    }
    vision_forward(cfg, net, im, s);
    const Mat<T>& feat = cfg.cnn_stages > 0 ? im.stages.back().y_mid : im.y0;
    AvgPoolTokens<T>::forward(feat, cfg.feature_size(), g, s.b);
    tp.pooled.middleRows(m * g2, g2) = s.b;
  }

  // §3: context tokens.
  tp.ctx.resize(Tc, D);
  Linear<T>::forward(net.vision_proj, tp.pooled, s.a);
  for (int m = 0; m < M; ++m) {
    const int v = m / cfg.n_frames;
    tp.ctx.middleRows(m * g2, g2) = s.a.middleRows(m * g2, g2).rowwise() +
                                    Eigen::Map<const RowVec<T>>(net.view_embed + v * D, D);
  }
  tp.pn.resize(1, P);
  for (int j = 0; j < P; ++j) {
    const T sd = net.proprio_std[j];
    tp.pn(0, j) = (T(batch.proprio[static_cast<size_t>(i) * P + j]) - net.proprio_mean[j]) /
                  (sd < T(models::kMinProprioStd) ? T(1) : sd);
  }
  Linear<T>::forward(net.ctx_proprio, tp.pn, s.a);
  tp.ctx.row(M * g2) = s.a.row(0);
  tp.goal.resize(1, U);
  for (int j = 0; j < U; ++j) tp.goal(0, j) = T(batch.goal[static_cast<size_t>(i) * U + j]);
  Linear<T>::forward(net.ctx_goal, tp.goal, s.a);
  tp.ctx.row(M * g2 + 1) = s.a.row(0);
  tp.ctx += CMatMap<T>(net.ctx_pos, Tc, D);

  // §4: skill predictor.
  LayerNorm<T>::forward(net.skill_norm, tp.ctx, tp.cn, tp.skill_ln);
  tp.query = CMatMap<T>(net.skill_query, 1, D);
  Linear<T>::forward(net.skill_q, tp.query, tp.sq);
  Linear<T>::forward(net.skill_k, tp.cn, tp.sk);
  Linear<T>::forward(net.skill_v, tp.cn, tp.sv);
  Attention<T>::forward(tp.sq, tp.sk, tp.sv, cfg.n_heads, AttnMask{}, tp.satt, tp.skill_attn);
  Linear<T>::forward(net.skill_o, tp.satt, tp.a);
  Mlp<T>::forward(net.skill_fc1, net.skill_fc2, tp.a, tp.z, tp.skill_ffn);

  // §5: conditioning and the step embedding.
  Linear<T>::forward(net.cond_c, tp.z, tp.c);
  Linear<T>::forward(net.cond_z, tp.z, tp.h_skill);
  const int step = batch.t[i];
  tp.sinus.resize(1, D);
  const int half = D / 2;
  for (int j = 0; j < half; ++j) {
    const double f = std::exp(-std::log(10000.0) * j / half);
    tp.sinus(0, j) = T(std::sin(step * f));
    tp.sinus(0, half + j) = T(std::cos(step * f));
  }
  Mlp<T>::forward(net.time_fc1, net.time_fc2, tp.sinus, tp.tau, tp.time_mlp);

  // §6: noisy action tokens.
  const double ab = alphas_cumprod[step];
  const T ca = T(std::sqrt(ab)), cb = T(std::sqrt(1.0 - ab));
  tp.xt.resize(H, A);
  const size_t off = static_cast<size_t>(i) * H * A;
  for (int r = 0; r < H * A; ++r) {
    tp.xt.data()[r] = ca * T(batch.x0[off + r]) + cb * T(batch.eps[off + r]);
  }
  Mat<T>& h = s.h;
  h.resize(T_all, D);
  h.topRows(Tc) = tp.ctx;
  Linear<T>::forward(net.act_in, tp.xt, s.a);
  h.bottomRows(H) = (s.a + CMatMap<T>(net.act_pos, H, D)).rowwise() + tp.tau.row(0);

  // §7: transformer layers.
  AttnMask mask;
  mask.none = false;
  mask.mode = cfg.attention;
  mask.n_ctx = Tc;
  tp.layers.resize(cfg.n_layers);
  for (int l = 0; l < cfg.n_layers; ++l) {
    LayerTape<T>& lt = tp.layers[l];
    const auto& L = net.layers[l];
    lt.h_in = h;
    s.a = h.rowwise() + tp.c.row(0);
    LayerNorm<T>::forward(L.norm1, s.a, lt.y, lt.ln1);
    Linear<T>::forward(L.q, lt.y, lt.q);
    Linear<T>::forward(L.k, lt.y, lt.k);
    Linear<T>::forward(L.v, lt.y, lt.v);
    Attention<T>::forward(lt.q, lt.k, lt.v, cfg.n_heads, mask, lt.att, lt.attn);
    Linear<T>::forward(L.o, lt.att, lt.x);
    lt.x += lt.h_in;
    LayerNorm<T>::forward(L.norm2, lt.x, lt.xn, lt.ln2);
    h = lt.x;
    if (cfg.has_moe()) {
      lt.router_in.resize(Tc + 1, D);
      lt.router_in.topRows(Tc) = lt.x.topRows(Tc);
      lt.router_in.row(Tc) =
          cfg.routing == models::RoutingMode::kSkill ? tp.h_skill.row(0) : tp.tau.row(0);
      Mlp<T>::forward(L.router_fc1, L.router_fc2, lt.router_in, lt.psi, lt.router);
      lt.psi_full.resize(T_all, E);
      lt.psi_full.topRows(Tc) = lt.psi.topRows(Tc);
      lt.psi_full.bottomRows(H).rowwise() = lt.psi.row(Tc);
      TopKGate<T>::forward(lt.psi_full, T(cfg.router_temperature), cfg.top_k, cfg.renormalize_gates,
                           lt.gate);
      MoeDispatch<T>::forward(L.experts, lt.xn, lt.gate, h, lt.moe);
    } else {
      Mlp<T>::forward(L.ffn_fc1, L.ffn_fc2, lt.xn, s.a, lt.ffn);
      h += s.a;
    }
  }

  // §8: output head on the action tokens.
  s.a = h.bottomRows(H);
  LayerNorm<T>::forward(net.head_norm, s.a, tp.hn, tp.head_ln);
  Linear<T>::forward(net.head_out, tp.hn, tp.eps_hat);
}

#define SMODP_INSTANTIATE(T)                                                                    \
  template Net<T> build_net<T>(const models::ModelConfig&,                                      \
                               const std::function<const T*(const char*)>&);                    \
  template void forward_sample<T>(const models::ModelConfig&, const Net<T>&, const Batch&, int, \
                                  const double*, SampleTape<T>&, Scratch<T>&);
SMODP_INSTANTIATE(float)
SMODP_INSTANTIATE(double)
#undef SMODP_INSTANTIATE

}  // namespace smodp::trainer::detail
