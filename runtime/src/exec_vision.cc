// The vision encoder (docs/model.md §2) and the context tokens (§3, the goal scaling included).
#include <cmath>
#include <cstring>

#include "exec_simd.h"
#include "executor.h"
#include "smodp/models/normalize.h"

namespace smodp::runtime::exec {

void Exec::encode_images(const Observation& obs) {
  const int S = cfg.image_size, D = cfg.d_model, g = cfg.pool_grid(), G = cfg.gn_groups;
  const float* mean = f32(tensors.image_mean);
  const float* stdv = f32(tensors.image_std);
  const int cout = cfg.cnn_out_channels(), f = cfg.feature_size(), cell = f / g;
  for (int n = 0; n < obs.image_count; ++n) {
    // Normalise: uint8 HWC -> float CHW.
    const uint8_t* px = obs.images[n];
    const long plane = static_cast<long>(S) * S;
    for (long i = 0; i < plane; ++i)
      for (int ch = 0; ch < 3; ++ch)
        bufs.image[ch * plane + i] = models::normalize_pixel(px[i * 3 + ch], mean[ch], stdv[ch]);

    float* y = bufs.fmap_a;
    float* r = bufs.fmap_b;
    float* t = bufs.fmap_c;
    int side = S / 2;
    int ch = cfg.cnn_channels[0];
    conv3x3(path, bufs.image, 3, S, f32(tensors.stem), bias_of(tensors.stem), ch, 2, bufs.conv_pad,
            bufs.conv_flat, y, pool);
    group_norm(path, y, ch, static_cast<long>(side) * side, G, f32(tensors.stem_norm),
               bias_of(tensors.stem_norm), true);
    for (int s = 0; s < cfg.cnn_stages; ++s) {
      const StageIndex& st = tensors.stages[s];
      const long pl = static_cast<long>(side) * side;
      conv3x3(path, y, ch, side, f32(st.conv1), bias_of(st.conv1), ch, 1, bufs.conv_pad,
              bufs.conv_flat, r, pool);
      group_norm(path, r, ch, pl, G, f32(st.norm1), bias_of(st.norm1), true);
      conv3x3(path, r, ch, side, f32(st.conv2), bias_of(st.conv2), ch, 1, bufs.conv_pad,
              bufs.conv_flat, t, pool);
      group_norm(path, t, ch, pl, G, f32(st.norm2), bias_of(st.norm2), false);
      add_relu(path, y, t, ch * pl);
      if (s + 1 < cfg.cnn_stages) {
        const int next = cfg.cnn_channels[s + 1];
        conv3x3(path, y, ch, side, f32(st.down), bias_of(st.down), next, 2, bufs.conv_pad,
                bufs.conv_flat, r, pool);
        side /= 2;
        ch = next;
        group_norm(path, r, ch, static_cast<long>(side) * side, G, f32(st.down_norm),
                   bias_of(st.down_norm), true);
        float* tmp = y;
        y = r;
        r = tmp;
      }
    }
    // Average-pool to g x g cells, row-major, each a row of `cells` (g^2 x cout); a token
    // reads cells_per_token consecutive rows as one row of vision_token_width.
    const float inv = 1.0f / static_cast<float>(cell * cell);
    for (int gy = 0; gy < g; ++gy)
      for (int gx = 0; gx < g; ++gx) {
        float* dst = bufs.cells + static_cast<long>(gy * g + gx) * cout;
        for (int k = 0; k < cout; ++k) {
          const float* src = y + static_cast<long>(k) * f * f;
          float sum = 0.0f;
          for (int py = 0; py < cell; ++py)
            for (int px2 = 0; px2 < cell; ++px2)
              sum += src[static_cast<long>(gy * cell + py) * f + gx * cell + px2];
          dst[k] = sum * inv;
        }
      }
    // Tokens of image n sit at rows n * tokens_per_view ...; images are ordered view-major.
    float* rows = bufs.ctx + static_cast<long>(n) * cfg.tokens_per_view * D;
    linear(tensors.vision_proj, bufs.cells, cfg.tokens_per_view, cfg.vision_token_width(), rows, D);
    const float* view = f32(tensors.view_embed) + static_cast<long>(n / cfg.n_frames) * D;
    for (int tkn = 0; tkn < cfg.tokens_per_view; ++tkn)
      for (int d = 0; d < D; ++d) rows[tkn * D + d] += view[d];
  }
}

void Exec::context_tokens(const float* proprio, const float* goal) {
  const int D = cfg.d_model, P = cfg.proprio_dim, Tv = cfg.vision_tokens();
  float* tmp = bufs.x;  // free until the transformer runs; T x D floats
  const float* pm = f32(tensors.proprio_mean);
  const float* ps = f32(tensors.proprio_std);
  for (int i = 0; i < P; ++i) tmp[i] = models::normalize_proprio(proprio[i], pm[i], ps[i]);
  linear(tensors.ctx_proprio, tmp, 1, P, bufs.ctx + static_cast<long>(Tv) * D, D);
  linear(tensors.ctx_goal, goal, 1, cfg.text_dim, bufs.ctx + static_cast<long>(Tv + 1) * D, D);
  if (cfg.goal_film) {
    // The gain 1 + ctx.film(g), computed into tmp (the proprio there is used up).
    linear(tensors.ctx_film, goal, 1, cfg.text_dim, tmp, D);
    for (int d = 0; d < D; ++d) tmp[d] += 1.0f;
    for (int tkn = 0; tkn < Tv; ++tkn) {
      float* row = bufs.ctx + static_cast<long>(tkn) * D;
      for (int d = 0; d < D; ++d) row[d] *= tmp[d];
    }
  }
  const float* pos = f32(tensors.ctx_pos);
  const long n = static_cast<long>(cfg.context_tokens()) * D;
  for (long i = 0; i < n; ++i) bufs.ctx[i] += pos[i];
}

}  // namespace smodp::runtime::exec
