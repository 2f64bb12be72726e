// The vision encoder (docs/model.md §2) and the context tokens (§3).
#include <cmath>
#include <cstring>

#include "exec_simd.h"
#include "executor.h"
#include "smodp/models/normalize.h"

namespace smodp::runtime::exec {

void Exec::encode_images(const Observation& obs) {
  const int S = c.image_size, D = c.d_model, g = c.pool_grid(), G = c.gn_groups;
  const float* mean = f32(TensorIndex::kImageMean);
  const float* stdv = f32(TensorIndex::kImageStd);
  const int cout = c.cnn_out_channels(), f = c.feature_size(), cell = f / g;
  for (int n = 0; n < obs.image_count; ++n) {
    // Normalise: uint8 HWC -> float CHW.
    const uint8_t* px = obs.images[n];
    const long plane = static_cast<long>(S) * S;
    for (long i = 0; i < plane; ++i)
      for (int ch = 0; ch < 3; ++ch)
        b.image[ch * plane + i] = models::normalize_pixel(px[i * 3 + ch], mean[ch], stdv[ch]);

    float* y = b.fmap_a;
    float* r = b.fmap_b;
    float* t = b.fmap_c;
    int side = S / 2;
    int ch = c.cnn_channels[0];
    conv3x3(path, b.image, 3, S, f32(TensorIndex::kStem), f32(TensorIndex::kStem + 1), ch, 2,
            b.conv_pad, b.conv_flat, y, pool);
    group_norm(path, y, ch, static_cast<long>(side) * side, G, f32(TensorIndex::kStemNorm),
               f32(TensorIndex::kStemNorm + 1), true);
    for (int s = 0; s < c.cnn_stages; ++s) {
      const int base = ix.stage(s);
      const long pl = static_cast<long>(side) * side;
      conv3x3(path, y, ch, side, f32(base), f32(base + 1), ch, 1, b.conv_pad, b.conv_flat, r, pool);
      group_norm(path, r, ch, pl, G, f32(base + 2), f32(base + 3), true);
      conv3x3(path, r, ch, side, f32(base + 4), f32(base + 5), ch, 1, b.conv_pad, b.conv_flat, t, pool);
      group_norm(path, t, ch, pl, G, f32(base + 6), f32(base + 7), false);
      add_relu(path, y, t, ch * pl);
      if (s + 1 < c.cnn_stages) {
        const int next = c.cnn_channels[s + 1];
        conv3x3(path, y, ch, side, f32(base + 8), f32(base + 9), next, 2, b.conv_pad, b.conv_flat,
                r, pool);
        side /= 2;
        ch = next;
        group_norm(path, r, ch, static_cast<long>(side) * side, G, f32(base + 10), f32(base + 11),
                   true);
        float* tmp = y;
        y = r;
        r = tmp;
      }
    }
    // Average-pool to g x g cells, row-major, each a row of `cells` (tokens_per_view x cout).
    const float inv = 1.0f / static_cast<float>(cell * cell);
    for (int gy = 0; gy < g; ++gy)
      for (int gx = 0; gx < g; ++gx) {
        float* dst = b.cells + static_cast<long>(gy * g + gx) * cout;
        for (int k = 0; k < cout; ++k) {
          const float* src = y + static_cast<long>(k) * f * f;
          float sum = 0.0f;
          for (int py = 0; py < cell; ++py)
            for (int px2 = 0; px2 < cell; ++px2)
              sum += src[static_cast<long>(gy * cell + py) * f + gx * cell + px2];
          dst[k] = sum * inv;
        }
      }
    // Tokens of image n sit at rows n * g^2 ...; images are ordered view-major.
    float* rows = b.ctx + static_cast<long>(n) * c.tokens_per_view * D;
    linear(ix.vision_proj, b.cells, c.tokens_per_view, cout, rows, D);
    const float* view = f32(ix.view_embed) + static_cast<long>(n / c.n_frames) * D;
    for (int tkn = 0; tkn < c.tokens_per_view; ++tkn)
      for (int d = 0; d < D; ++d) rows[tkn * D + d] += view[d];
  }
}

void Exec::context_tokens(const float* proprio, const float* goal) {
  const int D = c.d_model, P = c.proprio_dim, Tv = c.vision_tokens();
  float* tmp = b.x;  // free until the transformer runs; T x D floats
  const float* pm = f32(TensorIndex::kProprioMean);
  const float* ps = f32(TensorIndex::kProprioStd);
  for (int i = 0; i < P; ++i) tmp[i] = models::normalize_proprio(proprio[i], pm[i], ps[i]);
  linear(ix.ctx_proprio, tmp, 1, P, b.ctx + static_cast<long>(Tv) * D, D);
  linear(ix.ctx_goal, goal, 1, c.text_dim, b.ctx + static_cast<long>(Tv + 1) * D, D);
  const float* pos = f32(ix.ctx_pos);
  const long n = static_cast<long>(c.context_tokens()) * D;
  for (long i = 0; i < n; ++i) b.ctx[i] += pos[i];
}

}  // namespace smodp::runtime::exec
