// An independent, naive reference of the whole SMoDP forward and DDIM sampler, written
// straight from docs/model.md with plain loops in double precision. It shares nothing with the
// runtime except the initial-noise generator (so both start from the same x_S) and the
// normalisation statistics' formulas. Every denoising step recomputes the whole sequence, so it
// also checks the runtime's once-per-chunk caching of the context rows.
#pragma once

#include <cstdint>
#include <vector>

#include "smodp/models/checkpoint.h"

namespace smodp::reference {

struct Inputs {
  std::vector<std::vector<uint8_t>> images;  // V * n_frames images, HWC RGB, view-major
  std::vector<float> proprio;
  std::vector<float> goal;  // text_dim values
  uint64_t seed = 0;
};

struct Options {
  // Run every expert on every token and multiply by the (zero for unchosen) gates, instead of
  // summing only the chosen experts.
  bool dense_experts = false;
};

struct Outputs {
  std::vector<double> actions;            // horizon x action_dim, de-normalised
  std::vector<double> z_hat;              // text_dim
  std::vector<std::vector<int>> experts;  // per layer: the action chunk's experts (last step)
  std::vector<std::vector<double>> eps;   // per step: eps_hat (horizon x action_dim)
};

Outputs run(const models::Checkpoint& ckpt, const Inputs& in, const Options& opts = {});

// max_i |a_i - b_i| / max_i |b_i| (b the reference), the parity metric of the tests.
double rel_max_diff(const float* a, const double* b, size_t n);
double rel_max_diff(const float* a, const float* b, size_t n);

}  // namespace smodp::reference
