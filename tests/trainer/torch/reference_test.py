#!/usr/bin/python3
"""The PyTorch reference against the C++ contract: tensor list, config, checkpoints and the
initialisation stream of `smodp init`, plus properties of the model and losses a user relies on.

  reference_test.py [--smodp path/to/smodp]   (C++ comparisons are skipped without it)
"""

import json
import math
import os
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from smodp_torch import (checkpoint, config, diffusion, losses, model as model_mod,  # noqa: E402
                         safetensors, tensors, text)
import parity  # noqa: E402

SMODP = common.arg("--smodp")


def header_order(path):
    """Tensor names and shapes in data order (the C++ writer follows the tensor list)."""
    with open(path, "rb") as f:
        n = int.from_bytes(f.read(8), "little")
        h = json.loads(f.read(n))
    h.pop("__metadata__", None)
    return [(k, tuple(v["shape"])) for k, v in sorted(h.items(), key=lambda kv: kv[1]["data_offsets"])]


@unittest.skipUnless(SMODP and os.path.exists(SMODP), "smodp binary not given (--smodp)")
class AgainstCpp(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()

    def tearDown(self):
        self.tmp.cleanup()

    def init(self, cfg_json_or_name, seed=7):
        path = os.path.join(self.tmp.name, "ck.safetensors")
        src = cfg_json_or_name
        if isinstance(cfg_json_or_name, dict):
            src = common.write_config(cfg_json_or_name, os.path.join(self.tmp.name, "c.json"))
        common.smodp_init(SMODP, src, path, seed)
        return path

    def test_tensor_list_matches_cpp_for_every_variant(self):
        for name, routing, extra in (("tiny", "skill", {}), ("tiny", "dense", {}),
                                     ("edge", "noise", {}), ("tiny", "skill", {"goal_film": True})):
            d = common.variant(name, "block", routing, **extra)
            path = self.init(d)
            cfg = config.from_dict(d)
            mine = [(s.name, s.shape) for s in tensors.tensor_list(cfg)]
            self.assertEqual(header_order(path), mine, f"{name}/{routing}/{extra}")
            # And the module's state dict holds exactly those tensors.
            sd = model_mod.SMoDP(cfg).state_dict()
            self.assertEqual(sorted((k, tuple(v.shape)) for k, v in sd.items()), sorted(mine))

    def test_stored_config_parses_to_the_same_config(self):
        for name in ("tiny", "edge"):
            _, meta = safetensors.read(self.init(name))
            self.assertEqual(config.from_json(meta["smodp.config"]), config.load(name))
            # Our JSON is what the C++ side writes (sorted keys, float32 values).
            self.assertEqual(json.loads(config.load(name).to_json()), json.loads(meta["smodp.config"]))

    def test_init_stream_is_bit_exact(self):
        # init_checkpoint draws from noise_word: equality proves the splitmix64 stream and the
        # double arithmetic match, and the model loads the file unchanged.
        path = self.init("tiny", seed=12345)
        t, _ = safetensors.read(path)
        mine = checkpoint.init_tensors(config.load("tiny"), 12345)
        for k, v in mine.items():
            self.assertTrue(np.array_equal(t[k].numpy(), v), k)
        m, _ = checkpoint.load_model(path)
        for k, v in m.state_dict().items():
            self.assertTrue(torch.equal(v, t[k]), k)

    def test_goal_film_init_is_zero_and_draws_nothing(self):
        # ctx.film starts at zero, and every other tensor is the one the seed gives without
        # goal_film, on both sides.
        d = common.variant("tiny", "block", "skill", goal_film=True)
        t, meta = safetensors.read(self.init(d, seed=321))
        cfg = config.from_dict(d)
        self.assertEqual(json.loads(cfg.to_json()), json.loads(meta["smodp.config"]))
        self.assertTrue(json.loads(meta["smodp.config"])["goal_film"])
        mine = checkpoint.init_tensors(cfg, 321)
        self.assertEqual(sorted(mine), sorted(t))
        for k, v in mine.items():
            self.assertTrue(np.array_equal(t[k].numpy(), v), k)
        plain = checkpoint.init_tensors(cfg.replace(goal_film=False), 321)
        for k, v in mine.items():
            if k.startswith("ctx.film."):
                self.assertFalse(v.any(), k)
            else:
                self.assertTrue(np.array_equal(plain[k], v), k)
        self.assertEqual(set(mine) - set(plain), {"ctx.film.weight", "ctx.film.bias"})

    def test_torch_written_checkpoint_round_trips(self):
        m, _ = checkpoint.load_model(self.init("tiny"))
        out = os.path.join(self.tmp.name, "again.safetensors")
        checkpoint.save_model(m, out, {"origin": "torch"})
        m2, meta = checkpoint.load_model(out)
        self.assertEqual(meta["origin"], "torch")
        for k, v in m.state_dict().items():
            self.assertTrue(torch.equal(v, m2.state_dict()[k]), k)


class SafeTensors(unittest.TestCase):
    def test_round_trip_every_dtype(self):
        ts = [("a", torch.randn(3, 4)), ("b", torch.randn(5).half()),
              ("c", torch.randn(2, 2).bfloat16()), ("d", torch.tensor([-128, 0, 127], dtype=torch.int8)),
              ("e", torch.zeros(0, 3))]
        out, meta = safetensors.parse(safetensors.serialize(ts, {"k": "v"}))
        self.assertEqual(meta, {"k": "v"})
        for n, t in ts:
            self.assertEqual(out[n].dtype, t.dtype)
            self.assertTrue(torch.equal(out[n], t), n)

    def raw(self, header, data=b""):
        h = json.dumps(header).encode()
        return len(h).to_bytes(8, "little") + h + data

    def bad(self, blob, words):
        with self.assertRaises(safetensors.SafeTensorsError) as cm:
            safetensors.parse(blob, "f.safetensors")
        for w in words:
            self.assertIn(w, str(cm.exception))

    def test_rejects_malformed_files(self):
        t = {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]}
        self.bad(b"\x01\x02", ["shorter"])
        self.bad((1 << 40).to_bytes(8, "little"), ["implausible"])
        self.bad((100).to_bytes(8, "little") + b"{}", ["past the end"])
        self.bad(b"\x02\x00\x00\x00\x00\x00\x00\x00[]", ["not a JSON object"])
        self.bad(self.raw({"x": t}, b"\0" * 4), ["'x'", "truncated"])
        self.bad(self.raw({"x": dict(t, data_offsets=[0, 4])}, b"\0" * 8), ["'x'", "holds 4 bytes"])
        self.bad(self.raw({"x": dict(t, dtype="F64")}, b"\0" * 8), ["unsupported dtype"])
        self.bad(self.raw({"x": dict(t, shape=[-2])}, b"\0" * 8), ["negative"])
        self.bad(self.raw({"x": dict(t, data_offsets=[8, 0])}, b"\0" * 8), ["out of order"])
        self.bad(self.raw({"x": t, "y": dict(t, data_offsets=[4, 12])}, b"\0" * 12), ["overlap"])
        self.bad(self.raw({"__metadata__": {"a": 1}}), ["not a string"])
        h = b'{"x":' + json.dumps(t).encode() + b',"x":' + json.dumps(t).encode() + b"}"
        self.bad(len(h).to_bytes(8, "little") + h + b"\0" * 8, ["appears twice"])


class Config(unittest.TestCase):
    def test_rejects_unknown_keys_and_bad_values(self):
        good = config.load("tiny").to_dict()
        for change, words in [({"d_modle": 64}, ["d_modle", "unknown key"]),
                              ({"d_model": 63}, ["n_heads"]),
                              ({"top_k": 5}, ["top_k"]),
                              ({"attention": "sparse"}, ["attention"]),
                              ({"prediction": "x0"}, ["prediction", "epsilon or v"]),
                              ({"d_model": 64.0}, ["d_model", "integer"]),
                              ({"renormalize_gates": 1}, ["renormalize_gates"]),
                              ({"goal_film": 1}, ["goal_film", "true or false"]),
                              ({"intra_layers": [2]}, ["intra_layers"]),
                              ({"tokens_per_view": 3}, ["tokens_per_view"]),
                              ({"pool_cells": 8}, ["pool_cells", "perfect square"]),
                              ({"pool_cells": 4, "tokens_per_view": 3},
                               ["tokens_per_view", "must divide pool_cells"])]:
            with self.assertRaises(config.ConfigError) as cm:
                config.from_dict(dict(good, **change))
            for w in words:
                self.assertIn(w, str(cm.exception))

    def test_prediction_is_written_only_when_v(self):
        self.assertNotIn("prediction", config.load("tiny").to_dict())
        v = config.from_dict(dict(config.load("tiny").to_dict(), prediction="v"))
        self.assertEqual(v.to_dict()["prediction"], "v")
        self.assertEqual(config.from_dict(v.to_dict()), v)

    def test_goal_film_is_written_only_when_true(self):
        tiny = config.load("tiny")
        self.assertFalse(tiny.goal_film)
        self.assertNotIn("goal_film", tiny.to_dict())
        f = config.from_dict(dict(tiny.to_dict(), goal_film=True))
        self.assertIs(f.to_dict()["goal_film"], True)
        self.assertEqual(config.from_dict(f.to_dict()), f)
        self.assertEqual(config.from_dict(dict(tiny.to_dict(), goal_film=False)), tiny)
        self.assertEqual(len(tensors.tensor_list(f)), len(tensors.tensor_list(tiny)) + 2)

    def test_builtin_parameter_counts(self):
        # The paper config is the LIBERO-scale model: about 400M parameters.
        self.assertTrue(3.5e8 < tensors.parameter_count(config.load("paper")) < 4.5e8)


class Diffusion(unittest.TestCase):
    def test_schedule_and_timesteps(self):
        cfg = config.load("tiny")
        ab = diffusion.alphas_cumprod(cfg)
        self.assertTrue(np.all(np.diff(ab) < 0) and 0 < ab[-1] < ab[0] < 1)
        self.assertEqual(diffusion.ddim_timesteps(cfg), [90, 80, 70, 60, 50, 40, 30, 20, 10, 0])

    def test_initial_noise_is_a_seeded_standard_normal(self):
        a = diffusion.initial_noise(42, 20001)
        self.assertTrue(np.array_equal(a[:71], diffusion.initial_noise(42, 71)))
        self.assertFalse(np.array_equal(a[:70], diffusion.initial_noise(43, 70)))
        self.assertAlmostEqual(float(a.mean()), 0.0, delta=0.03)
        self.assertAlmostEqual(float(a.std()), 1.0, delta=0.03)
        # Word 0 of seed 0 is splitmix64's first output for state 0 (a published value).
        self.assertEqual(diffusion.noise_word(0, 0), 0xE220A8397B1DCDAF)


class Text(unittest.TestCase):
    def test_lexical_embedding(self):
        a = text.lexical_embedding("Pick up the bowl", 64)
        self.assertAlmostEqual(float(np.linalg.norm(a.astype(np.float64))), 1.0, places=6)
        self.assertTrue(np.array_equal(a, text.lexical_embedding("pick  up, the BOWL!", 64)))
        near = float(a @ text.lexical_embedding("pick up the red bowl", 64))
        far = float(a @ text.lexical_embedding("open drawer", 64))
        self.assertGreater(near, far + 0.3)
        self.assertFalse(text.lexical_embedding("  ,; ", 8).any())


class Losses(unittest.TestCase):
    def test_weights_keep_top_m_and_zero_rows_leave_the_mean(self):
        u = model_mod.unit(torch.tensor([[1.0, 0, 0], [1.0, 0.1, 0], [0.9, 0.3, 0], [0, 0, 1.0]]))
        w = losses.contrast_weights(u, 0.5)  # m = ceil(0.5 * 3) = 2
        self.assertTrue(torch.all((w > 0).sum(1)[:3] == 2))
        self.assertEqual(float(w[3].sum()), 0.0)  # orthogonal to everyone
        self.assertEqual(float(w.diagonal().abs().sum()), 0.0)
        logits = torch.randn(4, 4)
        full = losses.weighted_ce(logits, w)
        three = losses.weighted_ce(logits[:3], w[:3])
        self.assertAlmostEqual(float(full), float(three), places=6)
        self.assertEqual(float(losses.weighted_ce(logits, torch.zeros(4, 4))), 0.0)

    def test_keep_count_absorbs_float32_rounding(self):
        rho = config.load("tiny").keep_ratio  # 0.1f = 0.10000000149
        self.assertEqual(losses.keep_count(rho, 11), 1)
        self.assertEqual(losses.keep_count(rho, 12), 2)
        self.assertEqual(losses.keep_count(rho, 1), 0)
        self.assertEqual(losses.keep_count(1.0, 5), 4)

    def test_top_k_ties_go_to_the_lower_index(self):
        p = torch.tensor([[0.25, 0.25, 0.25, 0.25], [0.1, 0.4, 0.1, 0.4]])
        self.assertEqual(model_mod.top_k_mask(p, 2).tolist(),
                         [[True, True, False, False], [False, True, False, True]])


class Inference(unittest.TestCase):
    def test_cached_sampler_matches_the_training_forward(self):
        # The sampler computes context rows once per chunk (block/causal); its first step
        # must equal the full-sequence forward on the same x_S and step.
        for attention in ("block", "causal", "full"):
            for routing in ("skill", "noise", "dense"):
                cfg = config.from_dict(common.variant("tiny", attention, routing))
                m = model_mod.SMoDP(cfg).double()
                m.load_tensors({k: torch.from_numpy(v) for k, v in
                                checkpoint.init_tensors(cfg, 9).items()})
                b = {k: v.double() for k, v in common.random_batch(cfg, 2, seed=4).items()}
                noise = torch.randn(2, cfg.horizon, cfg.action_dim, dtype=torch.float64)
                tr = {}
                m.sample(b["images"], b["proprio"], b["goal"], noise, trace=tr)
                with torch.no_grad():
                    out = m(b["images"], b["proprio"], b["goal"], noise, torch.full((2,), 90))
                self.assertLess(float((tr["steps"][0]["eps"] - out["eps_hat"]).abs().max()), 1e-10,
                                f"{attention}/{routing}")
                self.assertLess(float((tr["z_hat"] - out["z_hat"]).abs().max()), 1e-12)

    def test_block_context_ignores_the_actions(self):
        cfg = config.load("tiny")
        m = model_mod.SMoDP(cfg).double()
        m.load_tensors({k: torch.from_numpy(v) for k, v in checkpoint.init_tensors(cfg, 2).items()})
        b = {k: v.double() for k, v in common.random_batch(cfg, 3, seed=1).items()}
        t = torch.tensor([5, 50, 99])
        with torch.no_grad():
            o1 = m(b["images"], b["proprio"], b["goal"], b["x0"], t)
            o2 = m(b["images"], b["proprio"], b["goal"], b["eps"], t.flip(0))
        Tc = cfg.context_tokens
        for l1, l2 in zip(o1["logits"], o2["logits"]):
            self.assertTrue(torch.equal(l1[:, :Tc], l2[:, :Tc]))

    def test_goal_film_scales_only_the_vision_tokens(self):
        # C's vision rows minus ctx.pos are the unscaled model's times 1 + W g + b, feature by
        # feature; the proprio and goal rows are unchanged; a zero ctx.film changes nothing.
        cfg = config.from_dict(common.variant("tiny", "block", "skill", goal_film=True))
        plain = model_mod.SMoDP(cfg.replace(goal_film=False)).double()
        film = model_mod.SMoDP(cfg).double()
        t = {k: torch.from_numpy(v) for k, v in checkpoint.init_tensors(cfg, 5).items()}
        plain.load_tensors({k: v for k, v in t.items() if not k.startswith("ctx.film.")})
        film.load_tensors(t)
        b = {k: v.double() for k, v in common.random_batch(cfg, 3, seed=2).items()}
        obs = (b["images"], b["proprio"], b["goal"])
        Tv, pos = cfg.vision_tokens, film.ctx.pos
        with torch.no_grad():
            ref = plain.encode_context(*obs)
            self.assertTrue(torch.equal(film.encode_context(*obs), ref))
            g = torch.Generator().manual_seed(3)
            W = torch.rand(cfg.d_model, cfg.text_dim, generator=g, dtype=torch.float64) - 0.5
            bias = torch.rand(cfg.d_model, generator=g, dtype=torch.float64) - 0.5
            film.ctx.film.weight.copy_(W)
            film.ctx.film.bias.copy_(bias)
            got = film.encode_context(*obs)
        gain = 1.0 + b["goal"] @ W.T + bias  # [B, D]
        want = (ref[:, :Tv] - pos[:Tv]) * gain[:, None] + pos[:Tv]
        self.assertLess(float((got[:, :Tv] - want).abs().max()), 1e-12)
        self.assertGreater(float((got[:, :Tv] - ref[:, :Tv]).abs().max()), 1e-2)
        self.assertTrue(torch.equal(got[:, Tv:], ref[:, Tv:]))

    def test_all_loss_terms_are_active(self):
        cfg = config.load("tiny")
        m = model_mod.SMoDP(cfg)
        m.load_tensors({k: torch.from_numpy(v) for k, v in checkpoint.init_tensors(cfg, 2).items()})
        b = common.random_batch(cfg, 6, seed=3)
        b["t"] = b["t"].long()
        total, terms = parity.run(m, b)
        for k, v in terms.items():
            self.assertGreater(float(v), 0.0, k)
        expect = terms["diff"] + cfg.lambda_lb * terms["lb"] + cfg.lambda_inter * terms["inter"] \
            + cfg.lambda_intra * terms["intra"]
        self.assertAlmostEqual(float(total), float(expect), places=5)
        self.assertTrue(math.isfinite(float(total)))


if __name__ == "__main__":
    argv = [a for i, a in enumerate(sys.argv) if a != "--smodp" and (i == 0 or sys.argv[i - 1] != "--smodp")]
    unittest.main(argv=argv)
