"""The schedule, DDIM step, step sinusoid and seeded initial noise of models/src/diffusion.cc.

Computed in double exactly as the C++ code does, so values agree to the last bit where the
C++ code rounds to float (initial noise, sinusoid) and to double rounding elsewhere.
"""

import math

import numpy as np
import torch

MASK64 = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15


def alphas_cumprod(cfg):
    """alphas_cumprod[t], t in [0, train_steps), as float64 numpy."""
    n = cfg.train_steps
    out = np.empty(n, dtype=np.float64)
    prod = 1.0
    for i in range(n):
        if cfg.schedule == "squaredcos_cap_v2":
            def abar(t):
                c = math.cos((t + 0.008) / 1.008 * math.pi / 2.0)
                return c * c
            beta = min(1.0 - abar((i + 1.0) / n) / abar(i / n), 0.999)
        else:
            beta = 1e-4 + (2e-2 - 1e-4) * (0.0 if n == 1 else i / (n - 1))
        prod *= 1.0 - beta
        out[i] = prod
    return out


def ddim_timesteps(cfg):
    ratio = cfg.train_steps // cfg.infer_steps
    return [(cfg.infer_steps - 1 - i) * ratio for i in range(cfg.infer_steps)]


def ddim_step(ab_t, ab_prev, out, x, prediction="epsilon"):
    """One DDIM step (eta = 0) from the head's output (eps or v), in double, rounded to x's
    dtype; eps is not recomputed after the clean estimate is clipped."""
    sa, sb = math.sqrt(ab_t), math.sqrt(1.0 - ab_t)
    pa, pb = math.sqrt(ab_prev), math.sqrt(1.0 - ab_prev)
    o, xd = out.double(), x.double()
    if prediction == "v":
        e, x0 = sb * xd + sa * o, sa * xd - sb * o
    else:
        e, x0 = o, (xd - sb * o) / sa
    return (pa * x0.clamp(-1.0, 1.0) + pb * e).to(x.dtype)


def clean_estimate(ab, out, x, prediction="epsilon"):
    """x0_hat implied by the head's output at a noise level abar = ab (a scalar or a tensor
    broadcasting against x), unclipped."""
    if prediction == "v":
        return ab.sqrt() * x - (1 - ab).sqrt() * out
    return (x - (1 - ab).sqrt() * out) / ab.sqrt()


def prediction_target(cfg, x0, eps, ab):
    """The head's training target: eps, or v = sqrt(ab) eps - sqrt(1 - ab) x0 with ab [B] in
    float64 (computed in double and rounded to float, as models::prediction_target)."""
    if cfg.prediction != "v":
        return eps
    a = ab.double().reshape(-1, *([1] * (eps.dim() - 1)))
    return (a.sqrt() * eps.double() - (1 - a).sqrt() * x0.double()).to(eps.dtype)


def step_sinusoid(step, dim):
    """float32 numpy [dim]: sin(s f_j), cos(s f_j), f_j = exp(-ln(1e4) j / half), in double."""
    half = dim // 2
    out = np.empty(dim, dtype=np.float32)
    for j in range(half):
        f = math.exp(-math.log(10000.0) * j / half)
        out[j] = math.sin(step * f)
        out[half + j] = math.cos(step * f)
    return out


def sinusoid_table(cfg):
    """[train_steps, d_model] float32 tensor of every step's sinusoid."""
    return torch.from_numpy(np.stack([step_sinusoid(s, cfg.d_model) for s in range(cfg.train_steps)]))


def noise_word(seed, n):
    z = (seed + (n + 1) * GOLDEN) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def noise_words(seed, start, n):
    """noise_word(seed, start + i) for i < n as a uint64 numpy array (wrapping arithmetic)."""
    c = np.arange(start, start + n, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = np.uint64(seed & MASK64) + (c + np.uint64(1)) * np.uint64(GOLDEN)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def initial_noise(seed, n):
    """models::initial_noise(seed, out, n) as float32 numpy [n]."""
    seed &= MASK64
    out = np.empty(n, dtype=np.float32)
    for j in range((n + 1) // 2):
        u1 = ((noise_word(seed, 2 * j) >> 11) + 1.0) * 2.0 ** -53
        u2 = (noise_word(seed, 2 * j + 1) >> 11) * 2.0 ** -53
        r = math.sqrt(-2.0 * math.log(u1))
        out[2 * j] = r * math.cos(2.0 * math.pi * u2)
        if 2 * j + 1 < n:
            out[2 * j + 1] = r * math.sin(2.0 * math.pi * u2)
    return out
