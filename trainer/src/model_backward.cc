// The backward pass of one sample: reverse of forward_sample, accumulating into a gradient
// view `g` that has the layout of the parameters.
#include "model_net.h"

namespace smodp::trainer::detail {
namespace {

// Reverse of y = ReLU(GN(Conv(x))): dy is the gradient on y; dx is set or accumulated.
template <class T>
void conv_gn_relu_backward(const ConvParams<T>& cp, const AffineParams<T>& np,
                           const ConvParams<T>& cg, const AffineParams<T>& ng, int groups,
                           int stride, int side, const Mat<T>& x,
                           const typename GroupNorm<T>::Cache& nc, const Mat<T>& y,
                           const Mat<T>& dy, Mat<T>* dx, bool accumulate, Scratch<T>& s) {
  Relu<T>::backward(y, dy, s.e);
  GroupNorm<T>::backward(np, groups, nc, s.e, grad(ng), s.f);
  Conv3x3<T>::backward(cp, stride, side, x, s.f, grad(cg), dx, accumulate, s.col, s.dcol);
}

template <class T>
void vision_backward(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                     const ImageTape<T>& im, Mat<T>& dy, Scratch<T>& s) {
  const int G = cfg.gn_groups;
  std::vector<int> sides(cfg.cnn_stages);
  int side = conv_out_side(cfg.image_size, 2);
  for (int i = 0; i < cfg.cnn_stages; ++i) {
    sides[i] = side;
    side = conv_out_side(side, 2);
  }
  // dy enters as the gradient on the last stage's y_mid.
  Mat<T>& dmid = dy;
  Mat<T>& din = s.d;
  for (int i = cfg.cnn_stages - 1; i >= 0; --i) {
    const auto& st = im.stages[i];
    const auto& ps = net.stages[i];
    const auto& gs = g.stages[i];
    const Mat<T>& y_in = i == 0 ? im.y0 : im.stages[i - 1].y_out;
    if (i + 1 < cfg.cnn_stages) {
      // dmid currently holds the gradient on y_out; take it through the down block.
      conv_gn_relu_backward(ps.down, ps.down_norm, gs.down, gs.down_norm, G, 2, sides[i], st.y_mid,
                            st.nd, st.y_out, dmid, &s.g, false, s);
      dmid.swap(s.g);
    }
    // y_mid = ReLU(y_in + GN2(Conv2(r))), r = ReLU(GN1(Conv1(y_in))).
    Relu<T>::backward(st.y_mid, dmid, s.e);  // gradient on the sum
    din = s.e;                               // residual path
    GroupNorm<T>::backward(ps.norm2, G, st.n2, s.e, grad(gs.norm2), s.f);
    Conv3x3<T>::backward(ps.conv2, 1, sides[i], st.r, s.f, grad(gs.conv2), &s.g, false, s.col,
                         s.dcol);
    conv_gn_relu_backward(ps.conv1, ps.norm1, gs.conv1, gs.norm1, G, 1, sides[i], y_in, st.n1, st.r,
                          s.g, &din, true, s);
    dmid.swap(din);
  }
  conv_gn_relu_backward<T>(net.stem, net.stem_norm, g.stem, g.stem_norm, G, 2, cfg.image_size, im.x,
                           im.stem_norm, im.y0, dmid, nullptr, false, s);
}

template <class T>
void add_rows(T* dst, const Mat<T>& m) {
  Eigen::Map<RowVec<T>>(dst, m.cols()) += m.colwise().sum();
}

}  // namespace

template <class T>
void backward_sample(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                     const SampleTape<T>& tp, const SampleUpstream<T>& up, Scratch<T>& s) {
  const int D = cfg.d_model, M = cfg.n_views * cfg.n_frames, g2 = cfg.tokens_per_view;
  const int Tc = cfg.context_tokens(), H = cfg.horizon, T_all = cfg.total_tokens();
  const int E = cfg.n_experts;

  // §8 head.
  Mat<T> dh = Mat<T>::Zero(T_all, D);
  Mat<T> tmp, tmp2, dx, dxn, dq, dk, dv, dgate, dpsi_full, dpsi, dp;
  Linear<T>::backward(net.head_out, tp.hn, up.deps_hat, grad(g.head_out), &tmp);
  LayerNorm<T>::backward(net.head_norm, tp.head_ln, tmp, grad(g.head_norm), tmp2);
  dh.bottomRows(H) = tmp2;

  RowVec<T> dc = RowVec<T>::Zero(D), dchunk = RowVec<T>::Zero(D);  // d c, d router chunk row

  // §7 layers, last first. dh is the gradient on the layer's output.
  for (int l = cfg.n_layers - 1; l >= 0; --l) {
    const LayerTape<T>& lt = tp.layers[l];
    const auto& L = net.layers[l];
    const auto& Lg = g.layers[l];
    dx = dh;
    dxn.setZero(T_all, D);
    if (cfg.has_moe()) {
      std::vector<ExpertGrads<T>> eg(E);
      for (int e = 0; e < E; ++e) eg[e] = {grad(Lg.experts[e].fc1), grad(Lg.experts[e].fc2)};
      MoeDispatch<T>::backward(L.experts, lt.gate, lt.moe, dh, eg, dxn, dgate, s.a);
      dp = up.dp_lb[l];
      TopKGate<T>::backward(lt.gate, T(cfg.router_temperature), cfg.renormalize_gates, dgate, &dp,
                            dpsi_full, s.b);
      if (up.dpsi[l].size() > 0) dpsi_full += up.dpsi[l];
      // Fold the broadcast: the chunk row's logits feed every action token.
      dpsi.resize(Tc + 1, E);
      dpsi.topRows(Tc) = dpsi_full.topRows(Tc);
      dpsi.row(Tc) = dpsi_full.bottomRows(H).colwise().sum();
      Mlp<T>::backward(L.router_fc1, L.router_fc2, lt.router_in, lt.router, dpsi,
                       grad(Lg.router_fc1), grad(Lg.router_fc2), &tmp, false, s.a);
      dx.topRows(Tc) += tmp.topRows(Tc);
      dchunk += tmp.row(Tc);
    } else {
      Mlp<T>::backward(L.ffn_fc1, L.ffn_fc2, lt.xn, lt.ffn, dh, grad(Lg.ffn_fc1), grad(Lg.ffn_fc2),
                       &dxn, false, s.a);
    }
    LayerNorm<T>::backward(L.norm2, lt.ln2, dxn, grad(Lg.norm2), dx, true);
    // X = H + o(att): dx reaches H directly and through attention.
    Linear<T>::backward(L.o, lt.att, dx, grad(Lg.o), &tmp);
    Attention<T>::backward(lt.q, lt.k, lt.v, cfg.n_heads, lt.attn, tmp, dq, dk, dv, s.a);
    Linear<T>::backward(L.q, lt.y, dq, grad(Lg.q), &tmp2);
    Linear<T>::backward(L.k, lt.y, dk, grad(Lg.k), &tmp2, true);
    Linear<T>::backward(L.v, lt.y, dv, grad(Lg.v), &tmp2, true);
    dh = dx;
    LayerNorm<T>::backward(L.norm1, lt.ln1, tmp2, grad(Lg.norm1), dh, true);
    // dh now also holds the gradient on H + 1 c^T; the same rows sum into dc.
    dc += (dh - dx).colwise().sum();
  }

  // §6 action tokens: A = act.in(x_t) + act.pos + tau.
  const Mat<T> da = dh.bottomRows(H);
  Linear<T>::backward(net.act_in, tp.xt, da, grad(g.act_in), nullptr);
  MatMap<T>(grad(g.act_pos), H, D) += da;
  RowVec<T> dtau = da.colwise().sum();
  RowVec<T> dhs = RowVec<T>::Zero(D);
  if (cfg.routing == models::RoutingMode::kNoise) dtau += dchunk;
  if (cfg.routing == models::RoutingMode::kSkill) dhs = dchunk;

  // §5 step embedding and conditioning.
  Mlp<T>::backward(net.time_fc1, net.time_fc2, tp.sinus, tp.time_mlp, Mat<T>(dtau),
                   grad(g.time_fc1), grad(g.time_fc2), nullptr, false, s.a);
  Mat<T> dz = up.dz;
  Linear<T>::backward(net.cond_c, tp.z, Mat<T>(dc), grad(g.cond_c), &dz, true);
  Linear<T>::backward(net.cond_z, tp.z, Mat<T>(dhs), grad(g.cond_z), &dz, true);

  // §4 skill predictor.
  Mlp<T>::backward(net.skill_fc1, net.skill_fc2, tp.a, tp.skill_ffn, dz, grad(g.skill_fc1),
                   grad(g.skill_fc2), &tmp, false, s.a);
  Linear<T>::backward(net.skill_o, tp.satt, tmp, grad(g.skill_o), &tmp2);
  Attention<T>::backward(tp.sq, tp.sk, tp.sv, cfg.n_heads, tp.skill_attn, tmp2, dq, dk, dv, s.a);
  Linear<T>::backward(net.skill_q, tp.query, dq, grad(g.skill_q), &tmp);
  MatMap<T>(grad(g.skill_query), 1, D) += tmp;
  Linear<T>::backward(net.skill_k, tp.cn, dk, grad(g.skill_k), &tmp);
  Linear<T>::backward(net.skill_v, tp.cn, dv, grad(g.skill_v), &tmp, true);
  Mat<T> dctx = dh.topRows(Tc);
  LayerNorm<T>::backward(net.skill_norm, tp.skill_ln, tmp, grad(g.skill_norm), dctx, true);

  // §3 context tokens.
  MatMap<T>(grad(g.ctx_pos), Tc, D) += dctx;
  Linear<T>::backward(net.ctx_proprio, tp.pn, Mat<T>(dctx.row(M * g2)), grad(g.ctx_proprio),
                      nullptr);
  Linear<T>::backward(net.ctx_goal, tp.goal, Mat<T>(dctx.row(M * g2 + 1)), grad(g.ctx_goal),
                      nullptr);
  const Mat<T> dvis = dctx.topRows(M * g2);
  for (int m = 0; m < M; ++m) {
    add_rows(grad(g.view_embed) + (m / cfg.n_frames) * D, Mat<T>(dvis.middleRows(m * g2, g2)));
  }
  Mat<T> dpooled;
  Linear<T>::backward(net.vision_proj, tp.pooled, dvis, grad(g.vision_proj), &dpooled);

  // §2 vision encoder, per image.
  Mat<T> dfeat;
  for (int m = 0; m < M; ++m) {
    AvgPoolTokens<T>::backward(Mat<T>(dpooled.middleRows(m * g2, g2)), cfg.feature_size(),
                               cfg.pool_grid(), dfeat);
    vision_backward(cfg, net, g, tp.images[m], dfeat, s);
  }
}

template void backward_sample<float>(const models::ModelConfig&, const Net<float>&,
                                     const Net<float>&, const SampleTape<float>&,
                                     const SampleUpstream<float>&, Scratch<float>&);
template void backward_sample<double>(const models::ModelConfig&, const Net<double>&,
                                      const Net<double>&, const SampleTape<double>&,
                                      const SampleUpstream<double>&, Scratch<double>&);

}  // namespace smodp::trainer::detail
