// One training minibatch as the trainer's math core consumes it.
#pragma once

#include <vector>

namespace smodp::trainer {

// All float32 and row-major. Images are raw pixel values (normalisation happens inside the
// model with the norm.image_* statistics, as it does in the runtime).
struct Batch {
  int size = 0;  // B
  // [B][V*n_frames][S][S][3] pixel values 0..255 (HWC, after augmentation);
  // image index = view * n_frames + frame (oldest frame first).
  std::vector<float> images;
  std::vector<float> proprio;  // [B][P] raw (normalised inside with norm.proprio_*)
  std::vector<float> goal;     // [B][U] goal embeddings
  std::vector<float> x0;       // [B][H][A] normalised action chunk (in [-1, 1])
  std::vector<float> eps;      // [B][H][A] the noise
  std::vector<int> t;          // [B] diffusion step in [0, train_steps)
  std::vector<float> skill;    // [B][U] unit text embedding u_i of the chunk's first skill label
  // [B] each sample's weight in L_diff (docs/model.md §10, `--x0-weight-cap`); empty: all 1.
  std::vector<float> weight;
};

}  // namespace smodp::trainer
