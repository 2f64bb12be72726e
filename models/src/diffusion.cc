#include "smodp/models/diffusion.h"

#include <algorithm>
#include <cmath>

namespace smodp::models {

void alphas_cumprod(const ModelConfig& cfg, double* out) {
  const int n = cfg.train_steps;
  double prod = 1.0;
  for (int i = 0; i < n; ++i) {
    double beta;
    if (cfg.schedule == NoiseSchedule::kSquaredCosCapV2) {
      auto abar = [](double t) {
        const double c = std::cos((t + 0.008) / 1.008 * M_PI / 2.0);
        return c * c;
      };
      beta = std::min(1.0 - abar((i + 1.0) / n) / abar(static_cast<double>(i) / n), 0.999);
    } else {
      // Linear betas from 1e-4 to 2e-2 (DDPM's), kept for comparison with older policies.
      beta = 1e-4 + (2e-2 - 1e-4) * (n == 1 ? 0.0 : static_cast<double>(i) / (n - 1));
    }
    prod *= 1.0 - beta;
    out[i] = prod;
  }
}

void ddim_timesteps(const ModelConfig& cfg, int* out) {
  const int ratio = cfg.train_steps / cfg.infer_steps;
  for (int i = 0; i < cfg.infer_steps; ++i) out[i] = (cfg.infer_steps - 1 - i) * ratio;
}

void ddim_step(Prediction p, double ab_t, double ab_prev, const float* out, float* x, int n) {
  const double sa = std::sqrt(ab_t), sb = std::sqrt(1.0 - ab_t);
  const double pa = std::sqrt(ab_prev), pb = std::sqrt(1.0 - ab_prev);
  const bool v = p == Prediction::kV;
  for (int i = 0; i < n; ++i) {
    const double xi = x[i], o = out[i];
    const double eps = v ? sb * xi + sa * o : o;
    const double x0 = std::clamp(v ? sa * xi - sb * o : (xi - sb * o) / sa, -1.0, 1.0);
    x[i] = static_cast<float>(pa * x0 + pb * eps);
  }
}

void prediction_target(Prediction p, double ab, const float* x0, const float* eps, float* out,
                       int n) {
  if (p == Prediction::kEpsilon) {
    std::copy_n(eps, n, out);
    return;
  }
  const double sa = std::sqrt(ab), sb = std::sqrt(1.0 - ab);
  for (int i = 0; i < n; ++i) out[i] = static_cast<float>(sa * eps[i] - sb * x0[i]);
}

namespace {

template <class T>
void sinusoid_of(int step, int dim, T* out) {
  const int half = dim / 2;
  for (int j = 0; j < half; ++j) {
    const double f = std::exp(-std::log(10000.0) * j / half);
    out[j] = static_cast<T>(std::sin(step * f));
    out[half + j] = static_cast<T>(std::cos(step * f));
  }
}

}  // namespace

void step_sinusoid(int step, int dim, float* out) {
  sinusoid_of(step, dim, out);
}

void step_sinusoid(int step, int dim, double* out) {
  sinusoid_of(step, dim, out);
}

uint64_t noise_word(uint64_t seed, uint64_t n) {
  uint64_t z = seed + (n + 1) * 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

void initial_noise(uint64_t seed, float* out, int n) {
  for (int j = 0; 2 * j < n; ++j) {
    const double u1 = (static_cast<double>(noise_word(seed, 2 * j) >> 11) + 1.0) * 0x1p-53;
    const double u2 = static_cast<double>(noise_word(seed, 2 * j + 1) >> 11) * 0x1p-53;
    const double r = std::sqrt(-2.0 * std::log(u1));
    out[2 * j] = static_cast<float>(r * std::cos(2.0 * M_PI * u2));
    if (2 * j + 1 < n) out[2 * j + 1] = static_cast<float>(r * std::sin(2.0 * M_PI * u2));
  }
}

}  // namespace smodp::models
