#!/usr/bin/python3
"""The reference's backward against its own central finite differences in float64, for
every trainable tensor and every attention mask / routing mode. Each tensor is checked
along a random direction: (L(p + h v) - L(p - h v)) / 2h must equal <dL/dp, v>."""

import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
import torch  # noqa: E402

from smodp_torch import config, model as model_mod  # noqa: E402
from smodp_torch.checkpoint import init_tensors  # noqa: E402
import parity  # noqa: E402

SMALL = dict(d_model=16, n_heads=2, expert_hidden=16, router_hidden=8, image_size=16,
             cnn_channels=[4, 8], gn_groups=2, text_dim=8, skill_hidden=8, horizon=4,
             n_exec=4, action_dim=3, proprio_dim=4)


def perturbed_model(cfg, seed):
    m = model_mod.SMoDP(cfg).double()
    t = {k: torch.from_numpy(v) for k, v in init_tensors(cfg, seed).items()}
    g = torch.Generator().manual_seed(seed)
    for k, v in t.items():
        if "norm" in k and not k.startswith("norm."):
            t[k] = v + 0.2 * torch.randn(v.shape, generator=g)
    # Larger embeddings than the 0.02 of init, so every path carries a visible signal.
    for k in ("ctx.pos", "act.pos", "skill.query", "vision.view_embed"):
        t[k] = torch.randn(t[k].shape, generator=g)
    m.load_tensors(t)
    return m


class FiniteDifferences(unittest.TestCase):
    def check(self, attention, routing, **extra):
        d = common.variant("tiny", attention, routing, **SMALL)
        d.update(extra)
        cfg = config.from_dict(d)
        m = perturbed_model(cfg, seed=3)
        b = {k: v.double() for k, v in common.random_batch(cfg, 6, seed=5).items()}
        b["t"] = b["t"].long()
        total, _ = parity.run(m, b)
        total.backward()
        g = torch.Generator().manual_seed(11)
        h = 1e-6
        worst = (0.0, "")
        with torch.no_grad():
            for name, p in m.trainable():
                v = torch.randn(p.shape, generator=g, dtype=torch.float64)
                analytic = float((p.grad * v).sum()) if p.grad is not None else 0.0
                p.add_(h * v)
                up = float(parity.run(m, b)[0])
                p.sub_(2 * h * v)
                down = float(parity.run(m, b)[0])
                p.add_(h * v)
                numeric = (up - down) / (2 * h)
                err = abs(numeric - analytic) / max(abs(numeric), abs(analytic), 1e-3)
                worst = max(worst, (err, name))
                self.assertLess(err, 1e-5, f"{name}: finite difference {numeric:.10g}, "
                                           f"backward {analytic:.10g}")
        print(f"{attention}/{routing}: worst relative error {worst[0]:.2e} ({worst[1]})")

    def test_block_skill(self):
        self.check("block", "skill")

    def test_causal_skill_renormalized(self):
        self.check("causal", "skill", renormalize_gates=True, router_temperature=0.7)

    def test_full_noise(self):
        self.check("full", "noise", intra_layers=[1])

    def test_block_dense(self):
        self.check("block", "dense")


if __name__ == "__main__":
    unittest.main()
