// The noise schedule, the DDIM update, the step embedding's sinusoid and the seeded initial
// noise: one definition used by the trainer, the converter and the runtime.
#pragma once

#include <cstdint>

#include "smodp/models/config.h"

namespace smodp::models {

inline constexpr int kMaxTrainSteps = 1000;

// alphas_cumprod[t] for t in [0, train_steps). `out` holds cfg.train_steps doubles.
void alphas_cumprod(const ModelConfig& cfg, double* out);

// The DDIM timesteps, highest first: t_i = (S - 1 - i) * (S_train / S), i in [0, S).
// `out` holds cfg.infer_steps ints.
void ddim_timesteps(const ModelConfig& cfg, int* out);

// One deterministic DDIM step (eta = 0), in place on x[n], from the model output out[n]:
//   epsilon: eps = out,                          x0 = (x - sqrt(1 - ab_t) eps) / sqrt(ab_t)
//   v:       eps = sqrt(1 - ab_t) x + sqrt(ab_t) out, x0 = sqrt(ab_t) x - sqrt(1 - ab_t) out
//   x0 = clip(x0, -1, 1);  x = sqrt(ab_prev) x0 + sqrt(1 - ab_prev) eps
// ab_prev = 1 for the last step. eps is not recomputed after clipping.
void ddim_step(Prediction p, double ab_t, double ab_prev, const float* out, float* x, int n);

// The head's training target for one sample (docs/model.md §9-§10): eps itself, or
// v = sqrt(ab) eps - sqrt(1 - ab) x0, each value computed in double and rounded to float.
void prediction_target(Prediction p, double ab, const float* x0, const float* eps, float* out,
                       int n);

// Sinusoidal embedding of a diffusion step: out[j] = sin(s f_j), out[half + j] = cos(s f_j),
// f_j = exp(-ln(10000) j / half), half = dim / 2.
// Each value is computed in double and rounded to the output type; the double overload serves
// the trainer's finite-difference checks.
void step_sinusoid(int step, int dim, float* out);
void step_sinusoid(int step, int dim, double* out);

// The counter-based generator of the initial noise: the n-th 64-bit word of a chunk's stream
// is splitmix64's finaliser applied to seed + (n + 1) * 0x9E3779B97F4A7C15.
uint64_t noise_word(uint64_t seed, uint64_t n);

// Standard normal samples by Box-Muller over consecutive word pairs (2j, 2j+1):
//   u1 = ((w0 >> 11) + 1) 2^-53, u2 = (w1 >> 11) 2^-53,
//   z[2j] = sqrt(-2 ln u1) cos(2 pi u2), z[2j+1] = sqrt(-2 ln u1) sin(2 pi u2).
void initial_noise(uint64_t seed, float* out, int n);

}  // namespace smodp::models
