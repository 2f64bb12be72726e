// The parameter views and the forward pass of one sample (docs/model.md §1-§8). Each stage is
// one function named like the runtime's executor stage (runtime/src/exec_*.cc) that computes
// the same equation; docs/model.md's table of implementations lists them side by side.
#include <cmath>
#include <cstdio>

#include "model_net.h"
#include "smodp/models/diffusion.h"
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
  net.vision_proj = lin("vision.proj", D, cfg.vision_token_width());
  net.view_embed = lookup("vision.view_embed");
  net.ctx_proprio = lin("ctx.proprio", D, cfg.proprio_dim);
  net.ctx_goal = lin("ctx.goal", D, cfg.text_dim);
  if (cfg.goal_film) net.ctx_film = lin("ctx.film", D, cfg.text_dim);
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
  Conv3x3<T>::forward(cp, stride, side, x, s.conv_out, s.col);
  GroupNorm<T>::forward(np, groups, s.conv_out, y, nc);
  Relu<T>::forward_inplace(y);
}

// §1, one image: uint8-valued HWC pixels to normalised CHW. Not models::normalize_pixel: that
// multiplies by 1/255 and divides by the std where this divides and multiplies by 1/std, so
// the last bit differs, and every checkpoint trained so far was trained on this rounding.
template <class T>
void normalize_image(const Net<T>& net, const float* px, int side, Mat<T>& x) {
  x.resize(3, side * side);
  for (int c = 0; c < 3; ++c) {
    const T mean = net.image_mean[c], inv = T(1) / net.image_std[c];
    for (int p = 0; p < side * side; ++p) x(c, p) = (T(px[p * 3 + c]) / T(255) - mean) * inv;
  }
}

// §2: the shared CNN on one normalised image.
template <class T>
void vision_encoder(const models::ModelConfig& cfg, const Net<T>& net, ImageTape<T>& im,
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
    Conv3x3<T>::forward(ps.conv2, 1, side, st.r, s.conv_out, s.col);
    GroupNorm<T>::forward(ps.norm2, G, s.conv_out, st.y_mid, st.n2);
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

// §1-§2: every image of sample i normalised, encoded, pooled to g x g cells and projected to
// its tokens plus its view's embedding: the first V Nf tokens_per_view rows of C (before
// ctx.pos). tp.pooled holds one token's cells side by side per row (row-major cells, so
// cells_per_token consecutive cell rows are one token row).
template <class T>
void encode_images(const models::ModelConfig& cfg, const Net<T>& net, const Batch& batch, int i,
                   SampleTape<T>& tp, Scratch<T>& s) {
  const int D = cfg.d_model, S = cfg.image_size, M = cfg.n_views * cfg.n_frames;
  const int g = cfg.pool_grid(), g2 = g * g, nt = cfg.tokens_per_view;
  const int cout = cfg.cnn_out_channels();
  tp.images.resize(M);
  tp.pooled.resize(M * nt, cfg.vision_token_width());
  const size_t img_px = static_cast<size_t>(S) * S * 3;
  for (int m = 0; m < M; ++m) {
    ImageTape<T>& im = tp.images[m];
    normalize_image(net, batch.images.data() + (static_cast<size_t>(i) * M + m) * img_px, S, im.x);
    vision_encoder(cfg, net, im, s);
    const Mat<T>& feat = cfg.cnn_stages > 0 ? im.stages.back().y_mid : im.y0;
    AvgPoolTokens<T>::forward(feat, cfg.feature_size(), g, s.cells);
    MatMap<T>(tp.pooled.data() + static_cast<size_t>(m) * g2 * cout, g2, cout) = s.cells;
  }
  tp.ctx.resize(cfg.context_tokens(), D);
  Linear<T>::forward(net.vision_proj, tp.pooled, s.proj);
  for (int m = 0; m < M; ++m) {
    const int v = m / cfg.n_frames;
    tp.ctx.middleRows(m * nt, nt) = s.proj.middleRows(m * nt, nt).rowwise() +
                                    Eigen::Map<const RowVec<T>>(net.view_embed + v * D, D);
  }
}

// §3: the proprio and goal tokens after the vision tokens, the vision tokens scaled by
// 1 + ctx.film(g) with goal_film, then C = tokens + ctx.pos.
template <class T>
void context_tokens(const models::ModelConfig& cfg, const Net<T>& net, const Batch& batch, int i,
                    SampleTape<T>& tp, Scratch<T>& s) {
  const int P = cfg.proprio_dim, U = cfg.text_dim, Tv = cfg.vision_tokens();
  tp.pn.resize(1, P);
  for (int j = 0; j < P; ++j) {
    tp.pn(0, j) = models::normalize_proprio(T(batch.proprio[static_cast<size_t>(i) * P + j]),
                                            net.proprio_mean[j], net.proprio_std[j]);
  }
  Linear<T>::forward(net.ctx_proprio, tp.pn, s.proj);
  tp.ctx.row(Tv) = s.proj.row(0);
  tp.goal.resize(1, U);
  for (int j = 0; j < U; ++j) tp.goal(0, j) = T(batch.goal[static_cast<size_t>(i) * U + j]);
  Linear<T>::forward(net.ctx_goal, tp.goal, s.proj);
  tp.ctx.row(Tv + 1) = s.proj.row(0);
  if (cfg.goal_film) {
    Linear<T>::forward(net.ctx_film, tp.goal, tp.gain);
    tp.gain.array() += T(1);
    tp.vis = tp.ctx.topRows(Tv);
    tp.ctx.topRows(Tv).array().rowwise() *= tp.gain.row(0).array();
  }
  tp.ctx += CMatMap<T>(net.ctx_pos, cfg.context_tokens(), cfg.d_model);
}

// §4: z_hat = fc2(GELU(fc1(Wo MHA(q, LN(C))))).
template <class T>
void skill_predictor(const models::ModelConfig& cfg, const Net<T>& net, SampleTape<T>& tp) {
  LayerNorm<T>::forward(net.skill_norm, tp.ctx, tp.cn, tp.skill_ln);
  tp.query = CMatMap<T>(net.skill_query, 1, cfg.d_model);
  Linear<T>::forward(net.skill_q, tp.query, tp.sq);
  Linear<T>::forward(net.skill_k, tp.cn, tp.sk);
  Linear<T>::forward(net.skill_v, tp.cn, tp.sv);
  Attention<T>::forward(tp.sq, tp.sk, tp.sv, cfg.n_heads, AttnMask{}, tp.satt, tp.skill_attn);
  Linear<T>::forward(net.skill_o, tp.satt, tp.a);
  Mlp<T>::forward(net.skill_fc1, net.skill_fc2, tp.a, tp.z, tp.skill_ffn);
}

// §5: c = cond.c(z_hat), h_skill = cond.z(z_hat).
template <class T>
void skill_conditioning(const Net<T>& net, SampleTape<T>& tp) {
  Linear<T>::forward(net.cond_c, tp.z, tp.c);
  Linear<T>::forward(net.cond_z, tp.z, tp.h_skill);
}

// §5: tau(s) = time.fc2(GELU(time.fc1(sinusoid(s)))).
template <class T>
void step_embedding(const models::ModelConfig& cfg, const Net<T>& net, int step,
                    SampleTape<T>& tp) {
  tp.sinus.resize(1, cfg.d_model);
  models::step_sinusoid(step, cfg.d_model, tp.sinus.data());
  Mlp<T>::forward(net.time_fc1, net.time_fc2, tp.sinus, tp.tau, tp.time_mlp);
}

// §9: x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps for sample i.
template <class T>
void noisy_actions(const models::ModelConfig& cfg, const Batch& batch, int i,
                   const double* alphas_cumprod, SampleTape<T>& tp) {
  const int H = cfg.horizon, A = cfg.action_dim;
  const double ab = alphas_cumprod[batch.t[i]];
  const T ca = T(std::sqrt(ab)), cb = T(std::sqrt(1.0 - ab));
  tp.xt.resize(H, A);
  const size_t off = static_cast<size_t>(i) * H * A;
  for (int r = 0; r < H * A; ++r) {
    tp.xt.data()[r] = ca * T(batch.x0[off + r]) + cb * T(batch.eps[off + r]);
  }
}

// §6: A_i = act.in(x_t[i]) + act.pos[i] + tau(s); H0 = [C; A] into `seq`.
template <class T>
void action_tokens(const models::ModelConfig& cfg, const Net<T>& net, const SampleTape<T>& tp,
                   Mat<T>& seq, Scratch<T>& s) {
  const int D = cfg.d_model, H = cfg.horizon;
  seq.resize(cfg.total_tokens(), D);
  seq.topRows(cfg.context_tokens()) = tp.ctx;
  Linear<T>::forward(net.act_in, tp.xt, s.proj);
  seq.bottomRows(H) = (s.proj + CMatMap<T>(net.act_pos, H, D)).rowwise() + tp.tau.row(0);
}

// §7, attention half: X = H + Wo MHA(LN1(H + 1 c^T); mask) + bo.
template <class T>
void layer_attention(const models::ModelConfig& cfg, const typename Net<T>::Layer& L,
                     const AttnMask& mask, const Mat<T>& c, const Mat<T>& seq, LayerTape<T>& lt,
                     Scratch<T>& s) {
  lt.h_in = seq;
  s.norm_in = seq.rowwise() + c.row(0);
  LayerNorm<T>::forward(L.norm1, s.norm_in, lt.y, lt.ln1);
  Linear<T>::forward(L.q, lt.y, lt.q);
  Linear<T>::forward(L.k, lt.y, lt.k);
  Linear<T>::forward(L.v, lt.y, lt.v);
  Attention<T>::forward(lt.q, lt.k, lt.v, cfg.n_heads, mask, lt.att, lt.attn);
  Linear<T>::forward(L.o, lt.att, lt.x);
  lt.x += lt.h_in;
}

// §7, routing: psi = router(row) for each context row and one chunk row (h_skill or tau),
// the chunk row's logits broadcast to the H action tokens, then the top-k gate (ops/moe.cc).
template <class T>
void route(const models::ModelConfig& cfg, const typename Net<T>::Layer& L,
           const RowVec<T>& chunk_row, LayerTape<T>& lt) {
  const int D = cfg.d_model, Tc = cfg.context_tokens(), H = cfg.horizon;
  lt.router_in.resize(Tc + 1, D);
  lt.router_in.topRows(Tc) = lt.x.topRows(Tc);
  lt.router_in.row(Tc) = chunk_row;
  Mlp<T>::forward(L.router_fc1, L.router_fc2, lt.router_in, lt.psi, lt.router);
  lt.psi_full.resize(cfg.total_tokens(), cfg.n_experts);
  lt.psi_full.topRows(Tc) = lt.psi.topRows(Tc);
  lt.psi_full.bottomRows(H).rowwise() = lt.psi.row(Tc);
  TopKGate<T>::forward(lt.psi_full, T(cfg.router_temperature), cfg.top_k, cfg.renormalize_gates,
                       lt.gate);
}

// §7, MoE half: H = X + sum_e G_e Expert_e(LN2(X)), or X + ffn(LN2(X)) with routing: dense.
template <class T>
void moe_experts(const models::ModelConfig& cfg, const typename Net<T>::Layer& L, LayerTape<T>& lt,
                 Mat<T>& seq, Scratch<T>& s) {
  LayerNorm<T>::forward(L.norm2, lt.x, lt.xn, lt.ln2);
  seq = lt.x;
  if (cfg.has_moe()) {
    MoeDispatch<T>::forward(L.experts, lt.xn, lt.gate, seq, lt.moe);
  } else {
    Mlp<T>::forward(L.ffn_fc1, L.ffn_fc2, lt.xn, s.ffn_out, lt.ffn);
    seq += s.ffn_out;
  }
}

// §8: eps_hat = head.out(LN_head(H_L[T_ctx ..])).
template <class T>
void head(const models::ModelConfig& cfg, const Net<T>& net, const Mat<T>& seq, SampleTape<T>& tp,
          Scratch<T>& s) {
  s.norm_in = seq.bottomRows(cfg.horizon);
  LayerNorm<T>::forward(net.head_norm, s.norm_in, tp.hn, tp.head_ln);
  Linear<T>::forward(net.head_out, tp.hn, tp.eps_hat);
}

}  // namespace

template <class T>
void forward_sample(const models::ModelConfig& cfg, const Net<T>& net, const Batch& batch, int i,
                    const double* alphas_cumprod, SampleTape<T>& tp, Scratch<T>& s) {
  encode_images(cfg, net, batch, i, tp, s);
  context_tokens(cfg, net, batch, i, tp, s);
  skill_predictor(cfg, net, tp);
  skill_conditioning(net, tp);
  step_embedding(cfg, net, batch.t[i], tp);
  noisy_actions(cfg, batch, i, alphas_cumprod, tp);
  action_tokens(cfg, net, tp, s.seq, s);

  AttnMask mask;
  mask.none = false;
  mask.mode = cfg.attention;
  mask.n_ctx = cfg.context_tokens();
  const RowVec<T>& chunk_row =
      cfg.routing == models::RoutingMode::kSkill ? tp.h_skill.row(0) : tp.tau.row(0);
  tp.layers.resize(cfg.n_layers);
  for (int l = 0; l < cfg.n_layers; ++l) {
    LayerTape<T>& lt = tp.layers[l];
    const auto& L = net.layers[l];
    layer_attention(cfg, L, mask, tp.c, s.seq, lt, s);
    if (cfg.has_moe()) route(cfg, L, chunk_row, lt);
    moe_experts(cfg, L, lt, s.seq, s);
  }

  head(cfg, net, s.seq, tp, s);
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
