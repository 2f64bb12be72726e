#!/usr/bin/python3
"""Export a checkpoint to ONNX graphs that compute the runtime's action chunk.

  export_onnx.py --params ck.safetensors --out DIR [--opset 17] [--unroll]

Writes DIR/context.onnx (once per chunk: observation -> the context rows' keys and values
of every layer, the skill conditioning and, with `routing: skill`, the chunk's experts and
gates), DIR/denoiser.onnx (one DDIM step: x_t, timestep, context outputs -> eps_hat and
x_prev), DIR/smodp_onnx.json (the sampler loop, names, shapes, timesteps, coefficients,
normalisation) and with --unroll DIR/chunk.onnx (observation + x_S -> de-normalised actions,
every step inside). Expert dispatch is sparse, as in the runtime (docs/deploy.md, "ONNX
export"). The graphs are built node by node rather than traced, so the operator set is
exactly the one trainer/torch/smodp_torch/onnx_eval.py implements.
"""

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

from smodp_torch import checkpoint, diffusion, safetensors  # noqa: E402
from smodp_torch.model import KMIN_ACTION_RANGE, KMIN_PROPRIO_STD, LN_EPS  # noqa: E402

MIN_OPSET, MAX_OPSET = 13, 17  # 13: axes as inputs of ReduceSum/Squeeze; 18 moves ReduceMean's
SIDECAR = "smodp_onnx.json"
FLOAT, INT64 = "float32", "int64"
# Protobuf cannot serialise a message past 2 GiB; bigger models keep weights beside the graph.
EXTERNAL_BYTES = 1 << 30


class ExportError(ValueError):
    pass


def _onnx():
    try:
        import onnx
        from onnx import helper, numpy_helper
    except ImportError:
        raise ExportError("the Python package 'onnx' is missing (Debian: apt-get install "
                          "python3-onnx)") from None
    return onnx, helper, numpy_helper


class Graph:
    """Nodes and initialisers of one ONNX graph, named so a trace of the graph reads like
    the model's tensor names."""

    def __init__(self, opset):
        self.opset = opset
        self.nodes, self.inits, self.inputs, self.outputs = [], {}, [], []
        self.n = 0

    def const(self, name, value, dtype=np.float32):
        a = np.array(value, dtype=dtype, order="C")  # ascontiguousarray would lift 0-d to 1-d
        if name in self.inits:
            if not np.array_equal(self.inits[name], a):
                raise ExportError(f"two different constants named '{name}'")
        else:
            self.inits[name] = a
        return name

    def ints(self, name, values):
        return self.const(name, values, np.int64)

    def op(self, kind, inputs, n_out=1, name=None, **attrs):
        self.n += 1
        base = name or f"{kind.lower()}_{self.n}"
        outs = [base] if n_out == 1 else [f"{base}:{i}" for i in range(n_out)]
        self.nodes.append((kind, list(inputs), outs, attrs, f"n{self.n}_{kind}"))
        return outs[0] if n_out == 1 else outs

    def input(self, name, dtype, shape):
        self.inputs.append((name, dtype, shape))
        return name

    def output(self, name, dtype, shape, source):
        self.op("Identity", [source], name=name)
        self.outputs.append((name, dtype, shape))
        return name

    def to_model(self, graph_name, doc):
        onnx, helper, numpy_helper = _onnx()
        elem = {FLOAT: onnx.TensorProto.FLOAT, INT64: onnx.TensorProto.INT64,
                "uint8": onnx.TensorProto.UINT8}
        nodes = [helper.make_node(k, i, o, name=n, **a) for k, i, o, a, n in self.nodes]
        inits = [numpy_helper.from_array(v, n) for n, v in self.inits.items()]
        g = helper.make_graph(
            nodes, graph_name,
            [helper.make_tensor_value_info(n, elem[d], s) for n, d, s in self.inputs],
            [helper.make_tensor_value_info(n, elem[d], s) for n, d, s in self.outputs],
            initializer=inits, doc_string=doc)
        m = helper.make_model(g, producer_name="smodp export_onnx",
                              opset_imports=[helper.make_opsetid("", self.opset)])
        m.ir_version = 8  # what ONNX 1.12 writes; engines from 2022 on read it
        return m


class Exporter:
    """Emits the model's sections (docs/model.md) into Graphs. Weights are read from the
    loaded torch module in float32; rows are [tokens, D], the batch of one implicit."""

    def __init__(self, model):
        self.m, self.cfg = model, model.cfg
        self.sd = {k: v.detach().float().numpy() for k, v in model.state_dict().items()}
        cfg = self.cfg
        if cfg.attention == "full":
            raise ExportError("attention 'full' makes every context row depend on the actions, "
                              "so no context graph exists; export supports 'block' and 'causal'")

    def w(self, name):
        return self.sd[name]

    # ---- building blocks ---------------------------------------------------------------

    def linear(self, g, x, prefix):
        W = g.const(prefix + ".weight", self.w(prefix + ".weight"))
        b = g.const(prefix + ".bias", self.w(prefix + ".bias"))
        return g.op("Gemm", [x, W, b], transB=1)

    def gelu(self, g, x):
        # Exact erf GELU (opset 20 has Gelu; ONNX 1.12 does not).
        e = g.op("Erf", [g.op("Mul", [x, g.const("c.inv_sqrt2", 1.0 / math.sqrt(2.0))])])
        return g.op("Mul", [g.op("Mul", [x, g.const("c.half", 0.5)]),
                            g.op("Add", [e, g.const("c.one", 1.0)])])

    def mlp(self, g, x, prefix):
        return self.linear(g, self.gelu(g, self.linear(g, x, prefix + ".fc1")), prefix + ".fc2")

    def layer_norm(self, g, x, prefix):
        gamma = g.const(prefix + ".weight", self.w(prefix + ".weight"))
        beta = g.const(prefix + ".bias", self.w(prefix + ".bias"))
        if g.opset >= 17:
            return g.op("LayerNormalization", [x, gamma, beta], axis=-1, epsilon=LN_EPS)
        mu = g.op("ReduceMean", [x], axes=[-1], keepdims=1)
        d = g.op("Sub", [x, mu])
        var = g.op("ReduceMean", [g.op("Mul", [d, d])], axes=[-1], keepdims=1)
        r = g.op("Sqrt", [g.op("Add", [var, g.const("c.ln_eps", LN_EPS)])])
        return g.op("Add", [g.op("Mul", [g.op("Div", [d, r]), gamma]), beta])

    def group_norm(self, g, x, prefix, channels, side):
        """x [N, C, s, s]; statistics over (C/G, s, s) per group, biased variance."""
        G = self.cfg.gn_groups
        n_img = self.cfg.n_views * self.cfg.n_frames
        y = g.op("Reshape", [x, g.ints(f"s.gn_{channels}_{side}", [n_img, G, -1])])
        mu = g.op("ReduceMean", [y], axes=[2], keepdims=1)
        d = g.op("Sub", [y, mu])
        var = g.op("ReduceMean", [g.op("Mul", [d, d])], axes=[2], keepdims=1)
        r = g.op("Sqrt", [g.op("Add", [var, g.const("c.gn_eps", LN_EPS)])])
        y = g.op("Reshape", [g.op("Div", [d, r]),
                             g.ints(f"s.img_{channels}_{side}", [n_img, channels, side, side])])
        gamma = g.const(prefix + ".weight", self.w(prefix + ".weight").reshape(-1, 1, 1))
        beta = g.const(prefix + ".bias", self.w(prefix + ".bias").reshape(-1, 1, 1))
        return g.op("Add", [g.op("Mul", [y, gamma]), beta])

    def conv(self, g, x, prefix, stride):
        W = g.const(prefix + ".weight", self.w(prefix + ".weight"))
        b = g.const(prefix + ".bias", self.w(prefix + ".bias"))
        return g.op("Conv", [x, W, b], kernel_shape=[3, 3], strides=[stride, stride],
                    pads=[1, 1, 1, 1])

    def mha(self, g, q, k, v, additive_mask=None):
        """q [Tq, D], k/v [Tk, D] -> [Tq, D]; the mask adds -inf where a row may not look."""
        h, dh = self.cfg.n_heads, self.cfg.head_dim
        split = g.ints("s.heads", [-1, h, dh])
        qh = g.op("Transpose", [g.op("Reshape", [q, split])], perm=[1, 0, 2])   # [h, Tq, dh]
        kh = g.op("Transpose", [g.op("Reshape", [k, split])], perm=[1, 2, 0])   # [h, dh, Tk]
        vh = g.op("Transpose", [g.op("Reshape", [v, split])], perm=[1, 0, 2])   # [h, Tk, dh]
        s = g.op("Mul", [g.op("MatMul", [qh, kh]), g.const("c.att_scale", 1.0 / math.sqrt(dh))])
        if additive_mask is not None:
            s = g.op("Add", [s, additive_mask])
        o = g.op("MatMul", [g.op("Softmax", [s], axis=-1), vh])                # [h, Tq, dh]
        return g.op("Reshape", [g.op("Transpose", [o], perm=[1, 0, 2]),
                                g.ints("s.rows_d", [-1, self.cfg.d_model])])

    def mask_const(self, g, name, rows, cols):
        """The §7 mask restricted to rows x cols as an additive constant, or None if all open."""
        allowed = self.m.mask[rows][:, cols].numpy()
        if allowed.all():
            return None
        return g.const(name, np.where(allowed, 0.0, -np.inf).astype(np.float32)[None])

    def gates(self, g, psi):
        """psi [N, E] -> (kept gates [N, k], experts [N, k] int64), §7: softmax with the
        temperature, the k largest (TopK puts the lower index first among equal values)."""
        cfg = self.cfg
        p = g.op("Softmax", [g.op("Mul", [psi, g.const("c.inv_temp",
                                                       1.0 / cfg.router_temperature)])], axis=-1)
        val, idx = g.op("TopK", [p, g.ints("c.top_k", [cfg.top_k])], n_out=2, axis=-1,
                        largest=1, sorted=1)
        if cfg.renormalize_gates:
            val = g.op("Div", [val, g.op("ReduceSum", [val, g.ints("c.axis_last", [-1])],
                                         keepdims=1)])
        return val, idx

    def token_moe(self, g, x, l):
        """Context rows x [N, D], each routing itself: per expert, the rows that chose it are
        gathered, run through the expert and added back (NonZero -> Gather -> Gemm ->
        ScatterND), so an expert computes only its own rows as the runtime's dispatch does."""
        cfg = self.cfg
        pre = f"layers.{l}"
        xn = self.layer_norm(g, x, pre + ".norm2")
        val, idx = self.gates(g, self.mlp(g, x, pre + ".router"))
        out = x
        for e in range(cfg.n_experts):
            hit = g.op("Cast", [g.op("Equal", [idx, g.ints(f"c.expert_{e}", e)])], to=1)  # [N, k]
            gate = g.op("ReduceSum", [g.op("Mul", [hit, val]), g.ints("c.axis_last", [-1])],
                        keepdims=0)                                                 # [N]
            chose = g.op("ReduceSum", [hit, g.ints("c.axis_last", [-1])], keepdims=0)
            rows = g.op("NonZero", [chose])                                          # [1, n]
            rows_1d = g.op("Squeeze", [rows, g.ints("c.axis0", [0])])               # [n]
            at = g.op("Transpose", [rows], perm=[1, 0])                              # [n, 1]
            y = self.mlp(g, g.op("Gather", [xn, rows_1d], axis=0), f"{pre}.experts.{e}")
            y = g.op("Mul", [y, g.op("Unsqueeze", [g.op("Gather", [gate, rows_1d], axis=0),
                                                   g.ints("c.axis_last", [-1])])])
            out = g.op("ScatterND", [out, at,
                                     g.op("Add", [g.op("Gather", [out, rows_1d], axis=0), y])])
        return out

    def stacked_experts(self, g, l):
        cfg, pre = self.cfg, f"layers.{l}.experts"
        W1 = np.stack([self.w(f"{pre}.{e}.fc1.weight").T for e in range(cfg.n_experts)])
        W2 = np.stack([self.w(f"{pre}.{e}.fc2.weight").T for e in range(cfg.n_experts)])
        b1 = np.stack([self.w(f"{pre}.{e}.fc1.bias") for e in range(cfg.n_experts)])[:, None]
        b2 = np.stack([self.w(f"{pre}.{e}.fc2.bias") for e in range(cfg.n_experts)])[:, None]
        return (g.const(f"{pre}.fc1.weight_t", W1), g.const(f"{pre}.fc1.bias", b1),
                g.const(f"{pre}.fc2.weight_t", W2), g.const(f"{pre}.fc2.bias", b2))

    def chunk_moe(self, g, x, l, experts, gates):
        """The H action rows x [H, D] share the chunk's k experts (experts [k] int64, gates
        [k]): the k experts' weights are gathered from the stacked [E, ...] tensors and every
        row goes through them in one batched MatMul; the other E - k experts never run."""
        xn = self.layer_norm(g, x, f"layers.{l}.norm2")
        W1, b1, W2, b2 = self.stacked_experts(g, l)
        h = g.op("Add", [g.op("MatMul", [xn, g.op("Gather", [W1, experts], axis=0)]),
                         g.op("Gather", [b1, experts], axis=0)])                     # [k, H, F]
        y = g.op("Add", [g.op("MatMul", [self.gelu(g, h), g.op("Gather", [W2, experts], axis=0)]),
                         g.op("Gather", [b2, experts], axis=0)])                     # [k, H, D]
        w = g.op("Reshape", [gates, g.ints("s.gates_k11", [-1, 1, 1])])
        return g.op("Add", [x, g.op("ReduceSum", [g.op("Mul", [y, w]), g.ints("c.axis0", [0])],
                                    keepdims=0)])

    def dense_ffn(self, g, x, l):
        return g.op("Add", [x, self.mlp(g, self.layer_norm(g, x, f"layers.{l}.norm2"),
                                         f"layers.{l}.ffn")])

    # ---- the two graphs ----------------------------------------------------------------

    def context(self, g, images, proprio, goal):
        """§1-§5 and the context rows of §7: -> dict of output name -> (tensor, dtype, shape)."""
        cfg, D = self.cfg, self.cfg.d_model
        N, S = cfg.n_views * cfg.n_frames, cfg.image_size
        x = g.op("Cast", [images], to=1)
        x = g.op("Transpose", [g.op("Reshape", [x, g.ints("s.images", [N, S, S, 3])])],
                 perm=[0, 3, 1, 2])
        x = g.op("Mul", [x, g.const("c.inv255", 1.0 / 255.0)])
        per_channel = lambda name: g.const(name, self.w(name).reshape(1, 3, 1, 1))  # noqa: E731
        x = g.op("Sub", [x, per_channel("norm.image_mean")])
        x = g.op("Div", [x, per_channel("norm.image_std")])
        ch, side = cfg.cnn_channels, S // 2
        y = g.op("Relu", [self.group_norm(g, self.conv(g, x, "vision.stem", 2), "vision.stem_norm",
                                          ch[0], side)])
        for i, c in enumerate(ch):
            pre = f"vision.stages.{i}"
            r = g.op("Relu", [self.group_norm(g, self.conv(g, y, pre + ".conv1", 1),
                                              pre + ".norm1", c, side)])
            y = g.op("Relu", [g.op("Add", [y, self.group_norm(g, self.conv(g, r, pre + ".conv2", 1),
                                                              pre + ".norm2", c, side)])])
            if i + 1 < len(ch):
                side //= 2
                y = g.op("Relu", [self.group_norm(g, self.conv(g, y, pre + ".down", 2),
                                                  pre + ".down_norm", ch[i + 1], side)])
        cell, grid = cfg.feature_size // cfg.pool_grid, cfg.pool_grid
        y = g.op("AveragePool", [y], kernel_shape=[cell, cell], strides=[cell, cell])
        y = g.op("Transpose", [g.op("Reshape", [y, g.ints("s.cells", [N, ch[-1], grid * grid])])],
                 perm=[0, 2, 1])
        tok = self.linear(g, g.op("Reshape", [y, g.ints("s.cell_rows",
                                                        [-1, cfg.vision_token_width])]),
                          "vision.proj")  # a row: cells_per_token cells side by side
        view = np.repeat(self.w("vision.view_embed"), cfg.n_frames, axis=0)[:, None, :]
        tok = g.op("Add", [g.op("Reshape", [tok, g.ints("s.img_cells", [N, cfg.tokens_per_view, D])]),
                           g.const("vision.view_embed_per_image", view)])
        tok = g.op("Reshape", [tok, g.ints("s.rows_d", [-1, D])])
        if cfg.goal_film:
            # §3: every vision row times the one gain [1, D], before ctx.pos.
            gain = g.op("Add", [self.linear(g, goal, "ctx.film"), g.const("c.one", 1.0)])
            tok = g.op("Mul", [tok, gain])
        sd = self.w("norm.proprio_std")
        sd = np.where(sd < KMIN_PROPRIO_STD, 1.0, sd).astype(np.float32)
        mean = g.const("norm.proprio_mean", self.w("norm.proprio_mean"))
        pn = g.op("Div", [g.op("Sub", [proprio, mean]), g.const("norm.proprio_std_used", sd)])
        C = g.op("Concat", [tok, self.linear(g, pn, "ctx.proprio"),
                            self.linear(g, goal, "ctx.goal")], axis=0)
        C = g.op("Add", [C, g.const("ctx.pos", self.w("ctx.pos"))])
        # §4: the query row depends on weights only, so it is folded into a constant.
        sk = self.m.skill
        q = (sk.attn.q(sk.query[None])).detach().float().numpy()
        cn = self.layer_norm(g, C, "skill.norm")
        a = self.mha(g, g.const("skill.attn.q_of_query", q), self.linear(g, cn, "skill.attn.k"),
                     self.linear(g, cn, "skill.attn.v"))
        z_hat = self.mlp(g, self.linear(g, a, "skill.attn.o"), "skill.ffn")
        c = self.linear(g, z_hat, "cond.c")
        Tc = cfg.context_tokens
        mask = self.mask_const(g, "mask.context", slice(0, Tc), slice(0, Tc))
        h, kv, experts, gates = C, [], [], []
        for l in range(cfg.n_layers):
            pre = f"layers.{l}"
            yn = self.layer_norm(g, g.op("Add", [h, c]), pre + ".norm1")
            k, v = self.linear(g, yn, pre + ".attn.k"), self.linear(g, yn, pre + ".attn.v")
            kv += [k, v]
            if l + 1 == cfg.n_layers:
                break  # the last layer's context rows feed nothing the action rows read
            x = g.op("Add", [h, self.linear(g, self.mha(g, self.linear(g, yn, pre + ".attn.q"),
                                                        k, v, mask), pre + ".attn.o")])
            h = self.token_moe(g, x, l) if cfg.has_moe else self.dense_ffn(g, x, l)
        out = {"context_kv": (g.op("Reshape", [g.op("Concat", kv, axis=0),
                                               g.ints("s.kv", [cfg.n_layers, 2, Tc, D])]),
                              FLOAT, [cfg.n_layers, 2, Tc, D]),
               "cond_c": (c, FLOAT, [1, D]), "z_hat": (z_hat, FLOAT, [1, cfg.text_dim])}
        if cfg.has_moe and cfg.routing == "skill":
            h_skill = self.linear(g, z_hat, "cond.z")
            for l in range(cfg.n_layers):
                val, idx = self.gates(g, self.mlp(g, h_skill, f"layers.{l}.router"))
                experts.append(idx)
                gates.append(val)
            K = cfg.top_k
            out["experts"] = (g.op("Concat", experts, axis=0), INT64, [cfg.n_layers, K])
            out["gates"] = (g.op("Concat", gates, axis=0), FLOAT, [cfg.n_layers, K])
        return out

    def denoiser(self, g, x_t, t, kv, c, experts=None, gates=None):
        """§5-§9 for the action rows at one timestep t ([1] int64): -> dict like context()."""
        cfg, H, A = self.cfg, self.cfg.horizon, self.cfg.action_dim
        Tc = cfg.context_tokens
        sinus = diffusion.sinusoid_table(cfg).numpy()
        tau = self.mlp(g, g.op("Gather", [g.const("time.sinusoids", sinus), t], axis=0), "time")
        xs = g.op("Reshape", [x_t, g.ints("s.chunk_rows", [H, A])])
        pos = g.const("act.pos", self.w("act.pos"))
        h = g.op("Add", [g.op("Add", [self.linear(g, xs, "act.in"), pos]), tau])
        mask = self.mask_const(g, "mask.actions", slice(Tc, cfg.total_tokens),
                               slice(0, cfg.total_tokens))
        step_experts = []
        for l in range(cfg.n_layers):
            pre = f"layers.{l}"
            kv_l = g.op("Gather", [kv, g.ints(f"c.layer_{l}", l)], axis=0)              # [2, Tc, D]
            kc = g.op("Gather", [kv_l, g.ints("c.zero", 0)], axis=0)
            vc = g.op("Gather", [kv_l, g.ints("c.one_i", 1)], axis=0)
            yn = self.layer_norm(g, g.op("Add", [h, c]), pre + ".norm1")
            k = g.op("Concat", [kc, self.linear(g, yn, pre + ".attn.k")], axis=0)
            v = g.op("Concat", [vc, self.linear(g, yn, pre + ".attn.v")], axis=0)
            x = g.op("Add", [h, self.linear(g, self.mha(g, self.linear(g, yn, pre + ".attn.q"),
                                                        k, v, mask), pre + ".attn.o")])
            if not cfg.has_moe:
                h = self.dense_ffn(g, x, l)
                continue
            if cfg.routing == "skill":
                lid = g.ints(f"c.layer_{l}", l)
                e_l = g.op("Gather", [experts, lid], axis=0)
                g_l = g.op("Gather", [gates, lid], axis=0)
            else:  # routing: noise, the chunk row is tau(s): the experts change per step
                g_l, e_l = self.gates(g, self.mlp(g, tau, pre + ".router"))
                step_experts.append(e_l)
                e_l = g.op("Reshape", [e_l, g.ints("s.flat", [-1])])
                g_l = g.op("Reshape", [g_l, g.ints("s.flat", [-1])])
            h = self.chunk_moe(g, x, l, e_l, g_l)
        eps = self.linear(g, self.layer_norm(g, h, "head.norm"), "head.out")
        # §9 DDIM (eta 0) with the coefficients of each timestep tabled by t.
        ab = diffusion.alphas_cumprod(cfg)
        ratio = cfg.train_steps // cfg.infer_steps
        prev = np.array([ab[s - ratio] if s >= ratio else 1.0 for s in range(cfg.train_steps)])
        def co(name, v):
            return g.op("Gather", [g.const(name, v.astype(np.float32)), t], axis=0)
        sa, sb = co("ddim.sqrt_ab", np.sqrt(ab)), co("ddim.sqrt_1m_ab", np.sqrt(1.0 - ab))
        pa = co("ddim.sqrt_ab_prev", np.sqrt(prev))
        pb = co("ddim.sqrt_1m_ab_prev", np.sqrt(1.0 - prev))
        if cfg.prediction == "v":
            # The head's output is v: eps = sqrt(1-ab) x + sqrt(ab) v, x0 = sqrt(ab) x - sqrt(1-ab) v.
            noise = g.op("Add", [g.op("Mul", [xs, sb]), g.op("Mul", [eps, sa])])
            clean = g.op("Sub", [g.op("Mul", [xs, sa]), g.op("Mul", [eps, sb])])
        else:
            noise = eps
            clean = g.op("Div", [g.op("Sub", [xs, g.op("Mul", [eps, sb])]), sa])
        x0 = g.op("Clip", [clean, g.const("c.minus_one", -1.0), g.const("c.one", 1.0)])
        x_prev = g.op("Add", [g.op("Mul", [x0, pa]), g.op("Mul", [noise, pb])])
        shape = g.ints("s.chunk", [1, H, A])
        out = {"eps": (g.op("Reshape", [eps, shape]), FLOAT, [1, H, A]),
               "x_prev": (g.op("Reshape", [x_prev, shape]), FLOAT, [1, H, A])}
        if step_experts:
            out["experts"] = (g.op("Concat", step_experts, axis=0), INT64,
                              [cfg.n_layers, cfg.top_k])
        return out

    def denormalize(self):
        """Per action dimension out = x * scale + offset (§1; a constant dimension: scale 0)."""
        lo = self.w("norm.action_min").astype(np.float64)
        hi = self.w("norm.action_max").astype(np.float64)
        rng = hi - lo
        const = rng < KMIN_ACTION_RANGE
        scale = np.where(const, 0.0, 0.5 * rng)
        offset = np.where(const, 0.5 * (lo + hi), 0.5 * rng + lo)
        return scale.astype(np.float32), offset.astype(np.float32)


def _inputs_obs(g, cfg):
    N, S = cfg.n_views * cfg.n_frames, cfg.image_size
    return (g.input("images", "uint8", [1, N, S, S, 3]),
            g.input("proprio", FLOAT, [1, cfg.proprio_dim]),
            g.input("goal", FLOAT, [1, cfg.text_dim]))


def _emit(g, outs):
    for name, (src, dt, shape) in outs.items():
        g.output(name, dt, shape, src)


def build(model, opset=17, unroll=False):
    """-> (dict file name -> onnx ModelProto, sidecar dict)."""
    if not MIN_OPSET <= opset <= MAX_OPSET:
        raise ExportError(f"--opset {opset} is not supported: {MIN_OPSET} to {MAX_OPSET}")
    ex = Exporter(model)
    cfg = ex.cfg
    H, A, L, K, D, Tc = (cfg.horizon, cfg.action_dim, cfg.n_layers, cfg.top_k, cfg.d_model,
                         cfg.context_tokens)
    skill = cfg.has_moe and cfg.routing == "skill"
    models = {}

    gc = Graph(opset)
    ctx_out = ex.context(gc, *_inputs_obs(gc, cfg))
    _emit(gc, ctx_out)
    models["context.onnx"] = gc.to_model("smodp_context", "SMoDP context (once per chunk)")

    gd = Graph(opset)
    x_t = gd.input("x_t", FLOAT, [1, H, A])
    t = gd.input("timestep", INT64, [1])
    kv = gd.input("context_kv", FLOAT, [L, 2, Tc, D])
    c = gd.input("cond_c", FLOAT, [1, D])
    e = gd.input("experts", INT64, [L, K]) if skill else None
    gt = gd.input("gates", FLOAT, [L, K]) if skill else None
    den_out = ex.denoiser(gd, x_t, t, kv, c, e, gt)
    _emit(gd, den_out)
    models["denoiser.onnx"] = gd.to_model("smodp_denoiser", "SMoDP denoiser (one DDIM step)")

    steps = diffusion.ddim_timesteps(cfg)
    scale, offset = ex.denormalize()
    if unroll:
        gu = Graph(opset)
        co = ex.context(gu, *_inputs_obs(gu, cfg))
        x = gu.input("noise", FLOAT, [1, H, A])
        ex_step = []
        for s in steps:
            o = ex.denoiser(gu, x, gu.ints(f"c.timestep_{s}", [s]), co["context_kv"][0],
                            co["cond_c"][0], co.get("experts", (None,))[0],
                            co.get("gates", (None,))[0])
            x = o["x_prev"][0]
            if "experts" in o:
                ex_step.append(o["experts"][0])
        act = gu.op("Add", [gu.op("Mul", [x, gu.const("norm.action_scale", scale)]),
                            gu.const("norm.action_offset", offset)])
        gu.output("actions", FLOAT, [1, H, A], act)
        gu.output("z_hat", FLOAT, [1, cfg.text_dim], co["z_hat"][0])
        if skill:
            gu.output("experts", INT64, [L, K], co["experts"][0])
            gu.output("gates", FLOAT, [L, K], co["gates"][0])
        elif ex_step:
            gu.output("experts", INT64, [L, K], ex_step[-1])
        models["chunk.onnx"] = gu.to_model("smodp_chunk", "SMoDP chunk, DDIM unrolled")

    ab = diffusion.alphas_cumprod(cfg)
    ratio = cfg.train_steps // cfg.infer_steps

    def io(gr):
        return {"inputs": [{"name": n, "dtype": d, "shape": s} for n, d, s in gr.inputs],
                "outputs": [{"name": n, "dtype": d, "shape": s} for n, d, s in gr.outputs]}

    sidecar = {
        "format": "smodp-onnx/1",
        "config": cfg.to_dict(),
        "opset": opset,
        "graphs": {"context.onnx": io(gc), "denoiser.onnx": io(gd)},
        "routing": {
            "mode": cfg.routing if cfg.has_moe else "dense",
            "context_rows": "per token: softmax(router(x)/T), top-k (ties to the lower index), "
                            "each expert runs only the rows that chose it",
            "action_rows": ("per chunk: the context graph's experts/gates, fixed for all steps"
                            if skill else "per step: router(tau(t)) inside the denoiser"
                            if cfg.has_moe else "dense feed-forward"),
        },
        "sampler": {
            "timesteps": steps,
            "alpha_bar": [float(ab[s]) for s in steps],
            "alpha_bar_prev": [float(ab[s - ratio]) if s >= ratio else 1.0 for s in steps],
            "initial_noise": "x_S = models::initial_noise(seed, H*A) (docs/model.md §9), shape "
                             "[1, H, A], row-major",
            "loop": ["ctx = context(images, proprio, goal)",
                     "x = x_S",
                     "for t in timesteps: x = denoiser(x_t=x, timestep=[t], context_kv, cond_c"
                     + (", experts, gates" if skill else "") + ").x_prev",
                     "actions = x * action_scale + action_offset"],
            "x_prev": ("x0 = clip(sqrt(ab) x - sqrt(1-ab) v, -1, 1); eps = sqrt(1-ab) x + "
                       "sqrt(ab) v (the output 'eps' holds the head's v); "
                       if cfg.prediction == "v" else
                       "x0 = clip((x - sqrt(1-ab) eps) / sqrt(ab), -1, 1); ")
                      + "x_prev = sqrt(ab_prev) x0 + sqrt(1-ab_prev) eps",
        },
        "normalization": {
            "images": "uint8 HWC RGB, image index = view * n_frames + frame; "
                      "(v/255 - mean)/std inside the context graph",
            "proprio": "raw; (p - mean)/std inside the context graph",
            "goal": "the instruction's text embedding (text_dim), as given",
            "action_scale": [float(v) for v in scale],
            "action_offset": [float(v) for v in offset],
        },
    }
    if unroll:
        sidecar["graphs"]["chunk.onnx"] = io(gu)
    return models, sidecar


def save(models, sidecar, out_dir):
    onnx, _, _ = _onnx()
    os.makedirs(out_dir, exist_ok=True)
    for name, m in models.items():
        path = os.path.join(out_dir, name)
        big = sum(t.ByteSize() for t in m.graph.initializer) > EXTERNAL_BYTES
        if big:
            onnx.save_model(m, path, save_as_external_data=True, all_tensors_to_one_file=True,
                            location=name + ".data", size_threshold=1024)
            onnx.checker.check_model(path)
        else:
            onnx.checker.check_model(m)
            onnx.save_model(m, path)
    with open(os.path.join(out_dir, SIDECAR), "w") as f:
        json.dump(sidecar, f, indent=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", required=True,
                    help="checkpoint (.safetensors), as smodp convert accepts it")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--opset", type=int, default=17, help=f"{MIN_OPSET}..{MAX_OPSET}")
    ap.add_argument("--unroll", action="store_true", help="also chunk.onnx, the DDIM loop unrolled")
    a = ap.parse_args(argv)
    try:
        if not os.path.isfile(a.params):
            raise ExportError(f"{a.params}: no such checkpoint")
        model, _ = checkpoint.load_model(a.params)
        model.eval()
        models, sidecar = build(model, a.opset, a.unroll)
        save(models, sidecar, a.out)
    except (ExportError, safetensors.SafeTensorsError) as e:
        print(f"export_onnx: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # onnx's checker raises its own types
        if type(e).__module__.startswith("onnx"):
            print(f"export_onnx: the exported graph is invalid: {e}", file=sys.stderr)
            return 1
        raise
    for name in models:
        print(os.path.join(a.out, name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
