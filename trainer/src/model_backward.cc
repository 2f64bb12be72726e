// The backward pass of one sample: the stages of forward_sample (model_forward.cc) in reverse,
// each as `<stage>_backward`, accumulating into a gradient view `g` with the parameters' layout.
// Gradients that meet in one buffer are summed in a fixed order, so a change of structure here
// must keep that order to keep training bit-identical.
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
  Relu<T>::backward(y, dy, s.d_relu);
  GroupNorm<T>::backward(np, groups, nc, s.d_relu, grad(ng), s.d_conv_out);
  Conv3x3<T>::backward(cp, stride, side, x, s.d_conv_out, grad(cg), dx, accumulate, s.col, s.dcol);
}

// §2 reversed, one image. dy enters as the gradient on the last stage's y_mid.
template <class T>
void vision_encoder_backward(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                             const ImageTape<T>& im, Mat<T>& dy, Scratch<T>& s) {
  const int G = cfg.gn_groups;
  std::vector<int> sides(cfg.cnn_stages);
  int side = conv_out_side(cfg.image_size, 2);
  for (int i = 0; i < cfg.cnn_stages; ++i) {
    sides[i] = side;
    side = conv_out_side(side, 2);
  }
  Mat<T>& dmid = dy;
  Mat<T>& din = s.d_stage_in;
  for (int i = cfg.cnn_stages - 1; i >= 0; --i) {
    const auto& st = im.stages[i];
    const auto& ps = net.stages[i];
    const auto& gs = g.stages[i];
    const Mat<T>& y_in = i == 0 ? im.y0 : im.stages[i - 1].y_out;
    if (i + 1 < cfg.cnn_stages) {
      // dmid currently holds the gradient on y_out; take it through the down block.
      conv_gn_relu_backward(ps.down, ps.down_norm, gs.down, gs.down_norm, G, 2, sides[i], st.y_mid,
                            st.nd, st.y_out, dmid, &s.d_conv_in, false, s);
      dmid.swap(s.d_conv_in);
    }
    // y_mid = ReLU(y_in + GN2(Conv2(r))), r = ReLU(GN1(Conv1(y_in))).
    Relu<T>::backward(st.y_mid, dmid, s.d_relu);  // gradient on the sum
    din = s.d_relu;                               // residual path
    GroupNorm<T>::backward(ps.norm2, G, st.n2, s.d_relu, grad(gs.norm2), s.d_conv_out);
    Conv3x3<T>::backward(ps.conv2, 1, sides[i], st.r, s.d_conv_out, grad(gs.conv2), &s.d_conv_in,
                         false, s.col, s.dcol);
    conv_gn_relu_backward(ps.conv1, ps.norm1, gs.conv1, gs.norm1, G, 1, sides[i], y_in, st.n1, st.r,
                          s.d_conv_in, &din, true, s);
    dmid.swap(din);
  }
  conv_gn_relu_backward<T>(net.stem, net.stem_norm, g.stem, g.stem_norm, G, 2, cfg.image_size, im.x,
                           im.stem_norm, im.y0, dmid, nullptr, false, s);
}

template <class T>
void add_rows(T* dst, const Mat<T>& m) {
  Eigen::Map<RowVec<T>>(dst, m.cols()) += m.colwise().sum();
}

// §8 reversed: the gradient on the last layer's output, zero on the context rows.
template <class T>
Mat<T> head_backward(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                     const SampleTape<T>& tp, const Mat<T>& deps_hat) {
  Mat<T> dseq = Mat<T>::Zero(cfg.total_tokens(), cfg.d_model);
  Mat<T> dhn, drows;
  Linear<T>::backward(net.head_out, tp.hn, deps_hat, grad(g.head_out), &dhn);
  LayerNorm<T>::backward(net.head_norm, tp.head_ln, dhn, grad(g.head_norm), drows);
  dseq.bottomRows(cfg.horizon) = drows;
  return dseq;
}

// §7 routing reversed: dgate (and the load-balance term's dp, the IntraCL term's dpsi) through
// the top-k gate, the broadcast and the router. Adds into the context rows of dx and into
// dchunk, the gradient on the chunk row.
template <class T>
void route_backward(const models::ModelConfig& cfg, const typename Net<T>::Layer& L,
                    const typename Net<T>::Layer& Lg, const LayerTape<T>& lt,
                    const SampleUpstream<T>& up, int l, const Mat<T>& dgate, Mat<T>& dx,
                    RowVec<T>& dchunk, Scratch<T>& s) {
  const int Tc = cfg.context_tokens(), H = cfg.horizon, E = cfg.n_experts;
  Mat<T> dp = up.dp_lb[l], dpsi_full, dpsi, drow;
  TopKGate<T>::backward(lt.gate, T(cfg.router_temperature), cfg.renormalize_gates, dgate, &dp,
                        dpsi_full, s.gate_work);
  if (up.dpsi[l].size() > 0) dpsi_full += up.dpsi[l];
  // Fold the broadcast: the chunk row's logits feed every action token.
  dpsi.resize(Tc + 1, E);
  dpsi.topRows(Tc) = dpsi_full.topRows(Tc);
  dpsi.row(Tc) = dpsi_full.bottomRows(H).colwise().sum();
  Mlp<T>::backward(L.router_fc1, L.router_fc2, lt.router_in, lt.router, dpsi, grad(Lg.router_fc1),
                   grad(Lg.router_fc2), &drow, false, s.op_work);
  dx.topRows(Tc) += drow.topRows(Tc);
  dchunk += drow.row(Tc);
}

// §7 MoE half reversed: dseq is the gradient on the layer's output; dx (which enters holding
// dseq, the residual path) receives the router's and LN2's contributions, in that order.
template <class T>
void moe_experts_backward(const models::ModelConfig& cfg, const typename Net<T>::Layer& L,
                          const typename Net<T>::Layer& Lg, const LayerTape<T>& lt,
                          const SampleUpstream<T>& up, int l, const Mat<T>& dseq, Mat<T>& dx,
                          RowVec<T>& dchunk, Scratch<T>& s) {
  const int E = cfg.n_experts;
  Mat<T> dxn = Mat<T>::Zero(cfg.total_tokens(), cfg.d_model);
  if (cfg.has_moe()) {
    std::vector<ExpertGrads<T>> eg(E);
    for (int e = 0; e < E; ++e) eg[e] = {grad(Lg.experts[e].fc1), grad(Lg.experts[e].fc2)};
    Mat<T> dgate;
    MoeDispatch<T>::backward(L.experts, lt.gate, lt.moe, dseq, eg, dxn, dgate, s.op_work);
    route_backward(cfg, L, Lg, lt, up, l, dgate, dx, dchunk, s);
  } else {
    Mlp<T>::backward(L.ffn_fc1, L.ffn_fc2, lt.xn, lt.ffn, dseq, grad(Lg.ffn_fc1), grad(Lg.ffn_fc2),
                     &dxn, false, s.op_work);
  }
  LayerNorm<T>::backward(L.norm2, lt.ln2, dxn, grad(Lg.norm2), dx, true);
}

// §7 attention half reversed: dx is the gradient on X; returns the gradient on the layer's
// input H and adds the gradient on c (the same for every row) into dc.
template <class T>
Mat<T> layer_attention_backward(const models::ModelConfig& cfg, const typename Net<T>::Layer& L,
                                const typename Net<T>::Layer& Lg, const LayerTape<T>& lt,
                                const Mat<T>& dx, RowVec<T>& dc, Scratch<T>& s) {
  Mat<T> datt, dq, dk, dv, dy;
  // X = H + o(att): dx reaches H directly and through attention.
  Linear<T>::backward(L.o, lt.att, dx, grad(Lg.o), &datt);
  Attention<T>::backward(lt.q, lt.k, lt.v, cfg.n_heads, lt.attn, datt, dq, dk, dv, s.op_work);
  Linear<T>::backward(L.q, lt.y, dq, grad(Lg.q), &dy);
  Linear<T>::backward(L.k, lt.y, dk, grad(Lg.k), &dy, true);
  Linear<T>::backward(L.v, lt.y, dv, grad(Lg.v), &dy, true);
  Mat<T> dseq = dx;
  LayerNorm<T>::backward(L.norm1, lt.ln1, dy, grad(Lg.norm1), dseq, true);
  // dseq now also holds the gradient on H + 1 c^T; the same rows sum into dc.
  dc += (dseq - dx).colwise().sum();
  return dseq;
}

// §6 reversed: act.in and act.pos; returns the gradient on tau from the action rows.
template <class T>
RowVec<T> action_tokens_backward(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                                 const SampleTape<T>& tp, const Mat<T>& dseq) {
  const Mat<T> da = dseq.bottomRows(cfg.horizon);
  Linear<T>::backward(net.act_in, tp.xt, da, grad(g.act_in), nullptr);
  MatMap<T>(grad(g.act_pos), cfg.horizon, cfg.d_model) += da;
  return da.colwise().sum();
}

// §5 reversed, the step embedding (the sinusoid carries no parameters).
template <class T>
void step_embedding_backward(const Net<T>& net, const Net<T>& g, const SampleTape<T>& tp,
                             const RowVec<T>& dtau, Scratch<T>& s) {
  Mlp<T>::backward(net.time_fc1, net.time_fc2, tp.sinus, tp.time_mlp, Mat<T>(dtau),
                   grad(g.time_fc1), grad(g.time_fc2), nullptr, false, s.op_work);
}

// §5 reversed, c and h_skill: adds their gradients onto dz (which enters holding the InterCL
// gradient) in that order.
template <class T>
void skill_conditioning_backward(const Net<T>& net, const Net<T>& g, const SampleTape<T>& tp,
                                 const RowVec<T>& dc, const RowVec<T>& dh_skill, Mat<T>& dz) {
  Linear<T>::backward(net.cond_c, tp.z, Mat<T>(dc), grad(g.cond_c), &dz, true);
  Linear<T>::backward(net.cond_z, tp.z, Mat<T>(dh_skill), grad(g.cond_z), &dz, true);
}

// §4 reversed: dctx (entering with the layers' gradient on C) receives the skill predictor's.
template <class T>
void skill_predictor_backward(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                              const SampleTape<T>& tp, const Mat<T>& dz, Mat<T>& dctx,
                              Scratch<T>& s) {
  Mat<T> da, datt, dq, dk, dv, dquery, dcn;
  Mlp<T>::backward(net.skill_fc1, net.skill_fc2, tp.a, tp.skill_ffn, dz, grad(g.skill_fc1),
                   grad(g.skill_fc2), &da, false, s.op_work);
  Linear<T>::backward(net.skill_o, tp.satt, da, grad(g.skill_o), &datt);
  Attention<T>::backward(tp.sq, tp.sk, tp.sv, cfg.n_heads, tp.skill_attn, datt, dq, dk, dv,
                         s.op_work);
  Linear<T>::backward(net.skill_q, tp.query, dq, grad(g.skill_q), &dquery);
  MatMap<T>(grad(g.skill_query), 1, cfg.d_model) += dquery;
  Linear<T>::backward(net.skill_k, tp.cn, dk, grad(g.skill_k), &dcn);
  Linear<T>::backward(net.skill_v, tp.cn, dv, grad(g.skill_v), &dcn, true);
  LayerNorm<T>::backward(net.skill_norm, tp.skill_ln, dcn, grad(g.skill_norm), dctx, true);
}

// §3 reversed: ctx.pos, the proprio and goal tokens, and with goal_film the gain; dctx's
// vision rows leave holding the gradient on the tokens before the scaling.
template <class T>
void context_tokens_backward(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                             const SampleTape<T>& tp, Mat<T>& dctx) {
  const int Tv = cfg.vision_tokens();
  MatMap<T>(grad(g.ctx_pos), cfg.context_tokens(), cfg.d_model) += dctx;
  Linear<T>::backward(net.ctx_proprio, tp.pn, Mat<T>(dctx.row(Tv)), grad(g.ctx_proprio), nullptr);
  Linear<T>::backward(net.ctx_goal, tp.goal, Mat<T>(dctx.row(Tv + 1)), grad(g.ctx_goal), nullptr);
  if (!cfg.goal_film) return;
  const Mat<T> dgain = (dctx.topRows(Tv).array() * tp.vis.array()).colwise().sum().matrix();
  Linear<T>::backward(net.ctx_film, tp.goal, dgain, grad(g.ctx_film), nullptr);
  dctx.topRows(Tv).array().rowwise() *= tp.gain.row(0).array();
}

// §1-§2 reversed: the view embeddings, vision.proj, then each image's pooling and CNN.
template <class T>
void encode_images_backward(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                            const SampleTape<T>& tp, const Mat<T>& dctx, Scratch<T>& s) {
  const int D = cfg.d_model, M = cfg.n_views * cfg.n_frames, nt = cfg.tokens_per_view;
  const int g2 = cfg.vision_cells(), cout = cfg.cnn_out_channels();
  const Mat<T> dvis = dctx.topRows(M * nt);
  for (int m = 0; m < M; ++m) {
    add_rows(grad(g.view_embed) + (m / cfg.n_frames) * D, Mat<T>(dvis.middleRows(m * nt, nt)));
  }
  Mat<T> dpooled;
  Linear<T>::backward(net.vision_proj, tp.pooled, dvis, grad(g.vision_proj), &dpooled);
  Mat<T> dfeat;
  for (int m = 0; m < M; ++m) {
    AvgPoolTokens<T>::backward(
        Mat<T>(CMatMap<T>(dpooled.data() + static_cast<size_t>(m) * g2 * cout, g2, cout)),
        cfg.feature_size(), cfg.pool_grid(), dfeat);
    vision_encoder_backward(cfg, net, g, tp.images[m], dfeat, s);
  }
}

}  // namespace

template <class T>
void backward_sample(const models::ModelConfig& cfg, const Net<T>& net, const Net<T>& g,
                     const SampleTape<T>& tp, const SampleUpstream<T>& up, Scratch<T>& s) {
  const int D = cfg.d_model;
  Mat<T> dseq = head_backward(cfg, net, g, tp, up.deps_hat);

  RowVec<T> dc = RowVec<T>::Zero(D), dchunk = RowVec<T>::Zero(D);
  for (int l = cfg.n_layers - 1; l >= 0; --l) {
    const LayerTape<T>& lt = tp.layers[l];
    const auto& L = net.layers[l];
    const auto& Lg = g.layers[l];
    Mat<T> dx = dseq;
    moe_experts_backward(cfg, L, Lg, lt, up, l, dseq, dx, dchunk, s);
    dseq = layer_attention_backward(cfg, L, Lg, lt, dx, dc, s);
  }

  RowVec<T> dtau = action_tokens_backward(cfg, net, g, tp, dseq);
  // The routing chunk row was tau (routing: noise) or h_skill (routing: skill).
  RowVec<T> dh_skill = RowVec<T>::Zero(D);
  if (cfg.routing == models::RoutingMode::kNoise) dtau += dchunk;
  if (cfg.routing == models::RoutingMode::kSkill) dh_skill = dchunk;
  step_embedding_backward(net, g, tp, dtau, s);
  Mat<T> dz = up.dz;
  skill_conditioning_backward(net, g, tp, dc, dh_skill, dz);

  Mat<T> dctx = dseq.topRows(cfg.context_tokens());
  skill_predictor_backward(cfg, net, g, tp, dz, dctx, s);
  context_tokens_backward(cfg, net, g, tp, dctx);
  encode_images_backward(cfg, net, g, tp, dctx, s);
}

template void backward_sample<float>(const models::ModelConfig&, const Net<float>&,
                                     const Net<float>&, const SampleTape<float>&,
                                     const SampleUpstream<float>&, Scratch<float>&);
template void backward_sample<double>(const models::ModelConfig&, const Net<double>&,
                                      const Net<double>&, const SampleTape<double>&,
                                      const SampleUpstream<double>&, Scratch<double>&);

}  // namespace smodp::trainer::detail
