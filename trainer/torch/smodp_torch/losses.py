"""The training loss of docs/model.md §10: L_diff, L_lb, the top-m weights, InterCL, IntraCL."""

import math

import torch

from .model import unit


def keep_count(keep_ratio, batch):
    """m = ceil(rho (B - 1) - 1e-4), in [0, B - 1]; the tolerance absorbs the float32
    rounding of rho (0.1f * 10 is 1.0000000149), as in the C++ trainer."""
    if batch < 2:
        return 0
    return max(0, min(batch - 1, int(math.ceil(float(keep_ratio) * (batch - 1) - 1e-4))))


def contrast_weights(u, keep_ratio):
    """w [B, B] from unit skill embeddings u [B, U] (no gradient)."""
    u = u.detach()
    B = u.shape[0]
    d = (u @ u.T).clamp_min(0.0)
    d.fill_diagonal_(0.0)
    m = min(keep_count(keep_ratio, B), B)
    w = torch.zeros_like(d)
    if m > 0:
        # Stable descending sort: among equal d_ij the lower j is kept.
        idx = torch.sort(d, dim=1, descending=True, stable=True).indices[:, :m]
        w.scatter_(1, idx, d.gather(1, idx))
    return w


def weighted_ce(logits, w):
    """-mean_i (1/sum_j w_ij) sum_j w_ij log softmax_j(logits_i), over rows with sum w > 0."""
    logp = torch.log_softmax(logits, dim=1)
    s = w.sum(1)
    valid = s > 0
    if not bool(valid.any()):
        return logits.sum() * 0.0
    rows = -(w * logp).sum(1)[valid] / s[valid]
    return rows.mean()


def diffusion(eps_hat, eps, weight=None):
    """L_diff: the mean of w_i (eps_hat - eps)^2 over samples, horizon and action dimensions
    (weight [B], None: all 1)."""
    sq = (eps_hat - eps) ** 2
    if weight is None:
        return sq.mean()
    return (weight.to(sq.dtype)[:, None, None] * sq).mean()


def x0_weight(ab, cap):
    """Each sample's L_diff weight clamp((1 - abar_t) / abar_t, 1, cap) for its abar_t
    (docs/model.md §10); None for cap 1, the plain loss."""
    if cap <= 1:
        return None
    return ((1 - ab) / ab).clamp(1, cap)


def inter_cl(z_hat, u, w, tau_c):
    return weighted_ce(unit(z_hat) @ u.T / tau_c, w)


def intra_cl(cfg, logits, w):
    """logits: per layer broadcast Psi [B, T, E]; averaged over cfg's intra layers."""
    terms = [weighted_ce((lambda r: r @ r.T)(unit(psi.reshape(psi.shape[0], -1)))
                         / cfg.contrastive_temperature, w)
             for l, psi in enumerate(logits) if cfg.intra_layer(l)]
    return torch.stack(terms).mean() if terms else None


def _balance(cfg, p, k):
    """E sum_e f_e P_e over the rows of p, k [N, E]."""
    f = k.to(p.dtype).sum(0) / (k.shape[0] * cfg.top_k)  # a count: carries no gradient
    return p.shape[-1] * (f * p.mean(0)).sum()


def load_balance(cfg, probs, kept):
    """Per layer over all B*T tokens (`load_balance: tokens`), or the mean of the context
    tokens' term and the chunk rows' term (`context_and_chunks`); averaged over layers."""
    terms = []
    Tc = cfg.context_tokens
    for p, k in zip(probs, kept):
        E = p.shape[-1]
        if cfg.load_balance == "context_and_chunks":
            # Every action token carries its chunk row's gates: one row per chunk suffices.
            terms.append(0.5 * (_balance(cfg, p[:, :Tc].reshape(-1, E), k[:, :Tc].reshape(-1, E))
                                + _balance(cfg, p[:, Tc], k[:, Tc])))
        else:
            terms.append(_balance(cfg, p.reshape(-1, E), k.reshape(-1, E)))
    return torch.stack(terms).mean() if terms else None


def total_loss(cfg, out, eps, skill, weight=None):
    """Returns (total, terms dict of 0-dim tensors: diff, lb, inter, intra). weight: each
    sample's L_diff weight (x0_weight), None: all 1."""
    zero = out["eps_hat"].new_zeros(())
    diff = diffusion(out["eps_hat"], eps, weight)
    w = contrast_weights(skill, cfg.keep_ratio)
    inter = inter_cl(out["z_hat"], skill, w, cfg.contrastive_temperature)
    lb = load_balance(cfg, out["probs"], out["kept"]) if cfg.has_moe else None
    intra = intra_cl(cfg, out["logits"], w) if cfg.has_moe else None
    lb = zero if lb is None else lb
    intra = zero if intra is None else intra
    total = diff + cfg.lambda_lb * lb + cfg.lambda_inter * inter + cfg.lambda_intra * intra
    return total, {"diff": diff, "lb": lb, "inter": inter, "intra": intra}
