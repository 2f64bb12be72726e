#!/usr/bin/python3
"""The ONNX export against the runtime: a random `tiny` checkpoint (statistics and norm
affines perturbed), converted with --quantize none, exported by trainer/torch/export_onnx.py
and run by the numpy evaluator (smodp_torch/onnx_eval.py) on a fixed observation and seed,
gives the chunk of `smodp act --fp32` with the same experts and gates.

Tolerance: max |a_onnx - a_runtime| <= 2e-5 on the de-normalised actions (observed up to
3.6e-6: both sides are float32 with different summation orders; the DDIM clip and the ten
steps do not amplify it), gates within 1e-6, experts equal. Also checked: the unrolled
chunk graph equals the two-graph loop, the sidecar's names and shapes are the graphs', a
causal / noise-routed variant (per-step experts, the masked attention), one token per view
from its pooled cells side by side (`pool_cells`), a v-predicting head, vision tokens scaled
by the goal (`goal_film`, ctx.film made non-zero), an expert that no
row chooses, opset 13 (LayerNorm spelled out), refusal of an unknown operator, and clear
errors for a missing or corrupt checkpoint.

  onnx_export_test.py --smodp path/to/smodp
Exits 77 (skipped) without the smodp binary or the onnx package.
"""

import json
import os
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

import numpy as np  # noqa: E402

from smodp_torch import checkpoint, diffusion, onnx_eval, safetensors  # noqa: E402

SMODP = common.arg("--smodp")
EXPORT_PY = os.path.join(common.TORCH_DIR, "export_onnx.py")
ACTION_TOL = 2e-5
GATE_TOL = 1e-6

try:
    import onnx  # noqa: F401
    HAVE_ONNX = True
except ImportError:
    HAVE_ONNX = False

import export_onnx  # noqa: E402  (trainer/torch is on the path through common)


def observation(cfg, seed):
    rng = np.random.default_rng(seed)
    n, s = cfg.n_views * cfg.n_frames, cfg.image_size
    return (rng.integers(0, 256, (n, s, s, 3), dtype=np.uint8),
            rng.standard_normal(cfg.proprio_dim).astype(np.float32),
            rng.standard_normal(cfg.text_dim).astype(np.float32))


def run_runtime(model_path, obs, seed, tmp):
    images, proprio, goal = obs
    path = os.path.join(tmp, f"obs{seed}.json")
    with open(path, "w") as f:
        json.dump({"images": [im.reshape(-1).tolist() for im in images],
                   "proprio": proprio.tolist(), "embedding": goal.tolist()}, f)
    r = subprocess.run([SMODP, "act", "--model", model_path, "--fp32", "--obs", path,
                        "--seed", str(seed)], capture_output=True, text=True)
    if r.returncode != 0:
        raise AssertionError(f"smodp act failed:\n{r.stderr}")
    return json.loads(r.stdout)


def run_onnx(out_dir, obs, seed):
    """The sampler loop of the sidecar over context.onnx and denoiser.onnx."""
    with open(os.path.join(out_dir, export_onnx.SIDECAR)) as f:
        side = json.load(f)
    cfg = side["config"]
    images, proprio, goal = obs
    ctx = onnx_eval.Model(os.path.join(out_dir, "context.onnx")).run(
        {"images": images[None], "proprio": proprio[None], "goal": goal[None]})
    den = onnx_eval.Model(os.path.join(out_dir, "denoiser.onnx"))
    names = [i["name"] for i in side["graphs"]["denoiser.onnx"]["inputs"]]
    x = diffusion.initial_noise(seed, cfg["horizon"] * cfg["action_dim"])
    x = x.reshape(1, cfg["horizon"], cfg["action_dim"])
    experts = ctx.get("experts")
    for t in side["sampler"]["timesteps"]:
        feeds = {k: ctx[k] for k in names if k in ctx}
        out = den.run({**feeds, "x_t": x, "timestep": np.array([t], np.int64)})
        x = out["x_prev"]
        experts = out.get("experts", experts)  # noise routing: the last step's, as reported
    norm = side["normalization"]
    actions = x[0] * np.float32(norm["action_scale"]) + np.float32(norm["action_offset"])
    return actions, ctx, experts, side


@unittest.skipUnless(SMODP and os.path.exists(SMODP), "smodp binary not given (--smodp)")
@unittest.skipUnless(HAVE_ONNX, "python3-onnx is not installed")
class AgainstRuntime(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.worst = 0.0

    @classmethod
    def tearDownClass(cls):
        print(f"worst action difference vs smodp act --fp32: {cls.worst:.2e} "
              f"(tolerance {ACTION_TOL:.0e})")
        cls.tmp.cleanup()

    def prepare(self, tag, cfg_src, seed, unroll=False, starve=None):
        tmp = self.tmp.name
        ck = os.path.join(tmp, f"{tag}.safetensors")
        common.smodp_init(SMODP, cfg_src, ck, seed)
        common.perturb_checkpoint(ck, seed)
        if starve is not None:
            # A router bias no logit overcomes: expert `starve` gets no row at all, the
            # dispatch's empty case (a Gemm over zero rows, an empty ScatterND).
            tensors, meta = safetensors.read(ck)
            for name, t in tensors.items():
                if name.endswith(".router.fc2.bias"):
                    t[starve] = -1e3
            safetensors.write(ck, list(tensors.items()), meta)
        model_path = os.path.join(tmp, f"{tag}.smodp")
        subprocess.run([SMODP, "convert", ck, "-o", model_path, "--quantize", "none"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        model, _ = checkpoint.load_model(ck)
        models, side = export_onnx.build(model.eval(), unroll=unroll)
        out = os.path.join(tmp, tag)
        export_onnx.save(models, side, out)
        return model.cfg, model_path, out

    def check_chunk(self, cfg, model_path, out, obs_seed, seed):
        obs = observation(cfg, obs_seed)
        ref = run_runtime(model_path, obs, seed, self.tmp.name)
        actions, ctx, experts, _ = run_onnx(out, obs, seed)
        err = float(np.abs(actions - np.array(ref["actions"], np.float32)).max())
        type(self).worst = max(type(self).worst, err)
        self.assertLessEqual(err, ACTION_TOL, f"seed {seed}")
        self.assertEqual(float(np.abs(ctx["z_hat"][0] - np.float32(ref["z_hat"])).max()) < 1e-5,
                         True)
        if cfg.has_moe:
            # The runtime lists a layer's experts in index order; TopK in gate order.
            order = np.argsort(experts, axis=1, kind="stable")
            self.assertEqual(np.take_along_axis(experts, order, 1).tolist(), ref["experts"])
            if "gates" in ctx:
                g = np.take_along_axis(ctx["gates"], order, 1)
                self.assertLess(float(np.abs(g - np.float32(ref["gates"])).max()), GATE_TOL)
        return obs, actions

    def test_tiny_matches_the_runtime(self):
        cfg, model_path, out = self.prepare("tiny", "tiny", 3, unroll=True)
        for obs_seed, seed in ((1, 5), (2, 17), (3, 123456789)):
            obs, actions = self.check_chunk(cfg, model_path, out, obs_seed, seed)
        # The unrolled graph is the same computation in one call.
        images, proprio, goal = obs
        noise = diffusion.initial_noise(123456789, cfg.horizon * cfg.action_dim)
        got = onnx_eval.Model(os.path.join(out, "chunk.onnx")).run(
            {"images": images[None], "proprio": proprio[None], "goal": goal[None],
             "noise": noise.reshape(1, cfg.horizon, cfg.action_dim)})
        self.assertLess(float(np.abs(got["actions"][0] - actions).max()), 1e-6)
        # The sidecar documents the graphs as they are.
        with open(os.path.join(out, export_onnx.SIDECAR)) as f:
            side = json.load(f)
        for name, io in side["graphs"].items():
            g = onnx.load(os.path.join(out, name)).graph
            init = {t.name for t in g.initializer}
            self.assertEqual([i["name"] for i in io["inputs"]],
                             [i.name for i in g.input if i.name not in init])
            for o, v in zip(io["outputs"], g.output):
                dims = [d.dim_value for d in v.type.tensor_type.shape.dim]
                self.assertEqual((o["name"], o["shape"]), (v.name, dims))
        self.assertEqual(side["sampler"]["timesteps"], diffusion.ddim_timesteps(cfg))

    def test_causal_noise_routing_matches_the_runtime(self):
        src = common.write_config(common.variant("tiny", "causal", "noise",
                                                 renormalize_gates=True, router_temperature=0.7),
                                  os.path.join(self.tmp.name, "causal_noise.json"))
        cfg, model_path, out = self.prepare("causal_noise", src, 4)
        self.check_chunk(cfg, model_path, out, 6, 99)

    def test_cells_side_by_side_in_one_token_match_the_runtime(self):
        src = common.write_config(common.variant("tiny", "block", "skill", tokens_per_view=1,
                                                 pool_cells=4),
                                  os.path.join(self.tmp.name, "cells.json"))
        cfg, model_path, out = self.prepare("cells", src, 6)
        self.check_chunk(cfg, model_path, out, 8, 5)

    def test_a_v_predicting_head_matches_the_runtime(self):
        src = common.write_config(common.variant("tiny", "block", "skill", prediction="v"),
                                  os.path.join(self.tmp.name, "vpred.json"))
        cfg, model_path, out = self.prepare("vpred", src, 11)
        self.check_chunk(cfg, model_path, out, 12, 13)

    def test_goal_scaled_vision_tokens_match_the_runtime(self):
        src = common.write_config(common.variant("tiny", "block", "skill", goal_film=True),
                                  os.path.join(self.tmp.name, "film.json"))
        cfg, model_path, out = self.prepare("film", src, 14)
        self.assertIn("ctx.film.weight", {t.name for t in onnx.load(
            os.path.join(out, "context.onnx")).graph.initializer})
        self.check_chunk(cfg, model_path, out, 15, 16)

    def test_an_expert_no_row_chooses(self):
        cfg, model_path, out = self.prepare("starved", "tiny", 5, starve=3)
        self.check_chunk(cfg, model_path, out, 7, 8)
        ctx = onnx_eval.Model(os.path.join(out, "context.onnx")).run(
            dict(zip(("images", "proprio", "goal"), (v[None] for v in observation(cfg, 7)))))
        self.assertNotIn(3, ctx["experts"].reshape(-1).tolist())

    def test_older_opset_decomposes_layer_norm(self):
        cfg, model_path, out = self.prepare("tiny13", "tiny", 8)
        models, side = export_onnx.build(checkpoint.load_model(
            os.path.join(self.tmp.name, "tiny13.safetensors"))[0].eval(), opset=13)
        export_onnx.save(models, side, out)
        ops = {n.op_type for n in models["denoiser.onnx"].graph.node}
        self.assertNotIn("LayerNormalization", ops)
        self.check_chunk(cfg, model_path, out, 9, 10)


@unittest.skipUnless(HAVE_ONNX, "python3-onnx is not installed")
class Errors(unittest.TestCase):
    def test_unknown_operator_is_refused(self):
        from onnx import TensorProto, helper
        g = helper.make_graph([helper.make_node("Tanh", ["x"], ["y"], name="t")], "g",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [2])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [2])])
        m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
        with self.assertRaisesRegex(onnx_eval.OnnxEvalError, "'Tanh'.*not implemented"):
            onnx_eval.Model(m)

    def test_unsupported_opset_is_refused(self):
        with self.assertRaisesRegex(export_onnx.ExportError, "opset 18"):
            export_onnx.build(None, opset=18)

    def test_missing_and_corrupt_checkpoints(self):
        with tempfile.TemporaryDirectory() as tmp:
            bad = os.path.join(tmp, "bad.safetensors")
            with open(bad, "wb") as f:
                f.write(b"\x10\x00\x00\x00\x00\x00\x00\x00{\"a\":")
            for path, why in ((os.path.join(tmp, "none.safetensors"), "no such checkpoint"),
                              (bad, "bad.safetensors")):
                r = subprocess.run([sys.executable, EXPORT_PY, "--params", path, "--out",
                                    os.path.join(tmp, "o")], capture_output=True, text=True)
                self.assertEqual(r.returncode, 1, r.stderr)
                self.assertIn(why, r.stderr)
                self.assertNotIn("Traceback", r.stderr)
                self.assertFalse(os.path.exists(os.path.join(tmp, "o", "context.onnx")))


def main():
    if not SMODP or not os.path.exists(SMODP):
        print("SKIP: the smodp binary is not built (needed for smodp init, convert, act)")
        return common.SKIP
    if not HAVE_ONNX:
        print("SKIP: python3-onnx is not installed (scripts/setup.sh installs it)")
        return common.SKIP
    argv = [a for i, a in enumerate(sys.argv)
            if a != "--smodp" and (i == 0 or sys.argv[i - 1] != "--smodp")]
    prog = unittest.main(argv=argv, exit=False)
    return 0 if prog.result.wasSuccessful() else 1


if __name__ == "__main__":
    sys.exit(main())
