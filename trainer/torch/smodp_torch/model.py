"""The SMoDP policy in PyTorch, written from docs/model.md section by section.

state_dict() keys are exactly the names of the tensor list (tensors.py), the norm.*
statistics being buffers, so a checkpoint loads and saves without renaming.
"""

import math

import torch
import torch.nn.functional as F
from torch import nn

from . import diffusion
from .tensors import STATISTIC, tensor_list

LN_EPS = 1e-5
KMIN_PROPRIO_STD = 1e-6
KPROPRIO_STD_FLOOR = 1e-2  # the smallest std statistics from data store
KMIN_ACTION_RANGE = 1e-4


def _linear(i, o):
    return nn.Linear(i, o)


class _GroupNorm(nn.GroupNorm):
    """GroupNorm in its parameters' dtype. Under bf16 autocast the convolutions hand it bf16
    activations; CUDA autocast runs group_norm in float32 itself, the CPU's (PyTorch 1.13)
    rejects the mixed types. Outside autocast the input already has that dtype."""

    def forward(self, x):
        return super().forward(x.to(self.weight.dtype))


def gelu(x):
    return F.gelu(x)  # exact erf form


def unit(v, dim=-1):
    """norm(v) = v / max(|v|_2, 1e-8)."""
    return v / v.norm(dim=dim, keepdim=True).clamp_min(1e-8)


class _Attention(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.q, self.k, self.v, self.o = (_linear(d, d) for _ in range(4))


def mha(q, k, v, heads, mask=None):
    """q [B, Tq, D], k/v [B, Tk, D]; mask [Tq, Tk] bool (True: may attend). -> [B, Tq, D]."""
    B, Tq, D = q.shape
    dh = D // heads
    qh = q.reshape(B, Tq, heads, dh).transpose(1, 2)
    kh = k.reshape(B, -1, heads, dh).transpose(1, 2)
    vh = v.reshape(B, -1, heads, dh).transpose(1, 2)
    s = qh @ kh.transpose(-1, -2) / math.sqrt(dh)
    if mask is not None:
        s = s.masked_fill(~mask, float("-inf"))
    return (torch.softmax(s, dim=-1) @ vh).transpose(1, 2).reshape(B, Tq, D)


def attention_mask(cfg, device=None):
    """[T, T] bool, row i may attend to column j (docs/model.md §7)."""
    T, Tc = cfg.total_tokens, cfg.context_tokens
    i = torch.arange(T, device=device)[:, None]
    j = torch.arange(T, device=device)[None, :]
    if cfg.attention == "block":
        return ((i < Tc) & (j < Tc)) | (i >= Tc)
    if cfg.attention == "causal":
        return j <= i
    return torch.ones(T, T, dtype=torch.bool, device=device)


def top_k_mask(p, k):
    """Bool mask of the k largest entries of the last dim, ties to the lower index."""
    # A stable descending sort keeps equal values in index order.
    order = torch.sort(p.detach(), dim=-1, descending=True, stable=True).indices[..., :k]
    return torch.zeros_like(p, dtype=torch.bool).scatter(-1, order, True)


class _Mlp(nn.Module):
    def __init__(self, i, h, o):
        super().__init__()
        self.fc1, self.fc2 = _linear(i, h), _linear(h, o)

    def forward(self, x):
        return self.fc2(gelu(self.fc1(x)))


class _Stats(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        P, A = cfg.proprio_dim, cfg.action_dim
        self.register_buffer("image_mean", torch.full((3,), 0.5))
        self.register_buffer("image_std", torch.full((3,), 0.25))
        self.register_buffer("proprio_mean", torch.zeros(P))
        self.register_buffer("proprio_std", torch.ones(P))
        self.register_buffer("action_min", -torch.ones(A))
        self.register_buffer("action_max", torch.ones(A))


class _Stage(nn.Module):
    def __init__(self, c, c_next, groups):
        super().__init__()
        self.conv1 = nn.Conv2d(c, c, 3, 1, 1)
        self.norm1 = _GroupNorm(groups, c, eps=LN_EPS)
        self.conv2 = nn.Conv2d(c, c, 3, 1, 1)
        self.norm2 = _GroupNorm(groups, c, eps=LN_EPS)
        if c_next:
            self.down = nn.Conv2d(c, c_next, 3, 2, 1)
            self.down_norm = _GroupNorm(groups, c_next, eps=LN_EPS)

    def forward(self, y):
        r = F.relu(self.norm1(self.conv1(y)))
        y = F.relu(y + self.norm2(self.conv2(r)))
        if hasattr(self, "down"):
            y = F.relu(self.down_norm(self.down(y)))
        return y


class _Vision(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        ch, g = cfg.cnn_channels, cfg.gn_groups
        self.stem = nn.Conv2d(3, ch[0], 3, 2, 1)
        self.stem_norm = _GroupNorm(g, ch[0], eps=LN_EPS)
        self.stages = nn.ModuleList(
            _Stage(c, ch[i + 1] if i + 1 < len(ch) else 0, g) for i, c in enumerate(ch))
        self.proj = _linear(cfg.vision_token_width, cfg.d_model)
        self.view_embed = nn.Parameter(torch.zeros(cfg.n_views, cfg.d_model))


class _Context(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.proprio = _linear(cfg.proprio_dim, cfg.d_model)
        self.goal = _linear(cfg.text_dim, cfg.d_model)
        if cfg.goal_film:
            self.film = _linear(cfg.text_dim, cfg.d_model)
        self.pos = nn.Parameter(torch.zeros(cfg.context_tokens, cfg.d_model))


class _Skill(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        D = cfg.d_model
        self.query = nn.Parameter(torch.zeros(D))
        self.norm = nn.LayerNorm(D, eps=LN_EPS)
        self.attn = _Attention(D)
        self.ffn = _Mlp(D, cfg.skill_hidden, cfg.text_dim)


class _Cond(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.c = _linear(cfg.text_dim, cfg.d_model)
        self.z = _linear(cfg.text_dim, cfg.d_model)


class _Act(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.add_module("in", _linear(cfg.action_dim, cfg.d_model))  # "in" is a keyword
        self.pos = nn.Parameter(torch.zeros(cfg.horizon, cfg.d_model))

    def embed(self, x):
        return getattr(self, "in")(x) + self.pos


class _Head(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.norm = nn.LayerNorm(cfg.d_model, eps=LN_EPS)
        self.out = _linear(cfg.d_model, cfg.action_dim)

    def forward(self, h):
        """§8: eps_hat = head.out(LN_head(h)) on the action rows h."""
        return self.out(self.norm(h))


class Layer(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        D = cfg.d_model
        self.cfg = cfg
        self.norm1 = nn.LayerNorm(D, eps=LN_EPS)
        self.attn = _Attention(D)
        self.norm2 = nn.LayerNorm(D, eps=LN_EPS)
        if cfg.has_moe:
            self.router = _Mlp(D, cfg.router_hidden, cfg.n_experts)
            self.experts = nn.ModuleList(
                _Mlp(D, cfg.expert_hidden, D) for _ in range(cfg.n_experts))
        else:
            self.ffn = _Mlp(D, cfg.dense_hidden, D)

    # The attention half: X = H + Wo MHA(LN1(H + 1 c^T)). Split into keys/values and query
    # rows so the inference path can reuse the context's keys and values for a whole chunk.
    def kv(self, h, c):
        y = self.norm1(h + c[:, None, :])
        return y, self.attn.k(y), self.attn.v(y)

    def attend(self, h, y, k, v, mask):
        return h + self.attn.o(mha(self.attn.q(y), k, v, self.cfg.n_heads, mask))

    def gates(self, psi):
        """Psi [..., E] -> (p, kept mask, G) (docs/model.md §7)."""
        p = torch.softmax(psi / self.cfg.router_temperature, dim=-1)
        kept = top_k_mask(p, self.cfg.top_k)
        g = torch.where(kept, p, torch.zeros_like(p))
        if self.cfg.renormalize_gates:
            g = g / g.sum(-1, keepdim=True)
        return p, kept, g

    def moe(self, x, g, kept):
        """x [N, D] rows, g/kept [N, E]: x + sum_e G_e Expert_e(LN2(x)), sparse dispatch."""
        xn = self.norm2(x)
        if not self.cfg.has_moe:
            return x + self.ffn(xn)
        out = x
        for e, expert in enumerate(self.experts):
            idx = kept[:, e].nonzero(as_tuple=True)[0]
            if idx.numel() == 0:
                continue
            y = expert(xn.index_select(0, idx)) * g.index_select(0, idx)[:, e:e + 1]
            # Under autocast the expert's output is bf16 and the residual stream float32;
            # index_add is not an autocast op and needs one type.
            out = out.index_add(0, idx, y.to(out.dtype))
        return out


class SMoDP(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        self.norm = _Stats(cfg)
        self.vision = _Vision(cfg)
        self.ctx = _Context(cfg)
        self.skill = _Skill(cfg)
        self.cond = _Cond(cfg)
        self.act = _Act(cfg)
        self.time = _Mlp(cfg.d_model, cfg.d_model, cfg.d_model)
        self.layers = nn.ModuleList(Layer(cfg) for _ in range(cfg.n_layers))
        self.head = _Head(cfg)
        self.register_buffer("sinusoids", diffusion.sinusoid_table(cfg), persistent=False)
        # Not a buffer: DDP broadcasts buffers and gloo has no bool type.
        self._mask = attention_mask(cfg)

    @property
    def mask(self):
        if self._mask.device != self.sinusoids.device:
            self._mask = self._mask.to(self.sinusoids.device)
        return self._mask

    # ---- checkpoint I/O ------------------------------------------------------------------

    def load_tensors(self, tensors):
        """Loads a dict name -> tensor holding exactly the tensor list (any float dtype)."""
        specs = tensor_list(self.cfg)
        names = {s.name for s in specs}
        extra = sorted(set(tensors) - names)
        if extra:
            raise ValueError(f"tensor '{extra[0]}' is not part of config '{self.cfg.name}'")
        sd = self.state_dict()
        for s in specs:
            if s.name not in tensors:
                raise ValueError(f"tensor '{s.name}' {list(s.shape)} required by config "
                                 f"'{self.cfg.name}' is missing")
            t = tensors[s.name]
            if tuple(t.shape) != s.shape:
                raise ValueError(f"tensor '{s.name}' has shape {list(t.shape)}, config "
                                 f"'{self.cfg.name}' needs {list(s.shape)}")
            if not torch.isfinite(t.float()).all():
                raise ValueError(f"tensor '{s.name}' holds a non-finite value")
            sd[s.name].copy_(t.to(sd[s.name].dtype))

    def tensors(self):
        """name -> float32 tensor in tensor-list order (for safetensors export)."""
        sd = self.state_dict()
        return [(s.name, sd[s.name].detach().float().contiguous()) for s in tensor_list(self.cfg)]

    def trainable(self):
        """name -> parameter for every non-statistic tensor, in tensor-list order."""
        params = dict(self.named_parameters())
        return [(s.name, params[s.name]) for s in tensor_list(self.cfg) if s.role != STATISTIC]

    # ---- the forward, §1-§8 -------------------------------------------------------------

    def encode_context(self, images, proprio, goal):
        """images [B, V*Nf, S, S, 3] 0..255 -> C [B, T_ctx, D]."""
        return self.context_tokens(self.encode_images(images), proprio, goal)

    def encode_images(self, images):
        """§1-§2: images [B, V*Nf, S, S, 3] 0..255 -> vision tokens [B, V*Nf*tokens_per_view, D]."""
        cfg, st = self.cfg, self.norm
        B, N = images.shape[:2]
        x = images.reshape(B * N, cfg.image_size, cfg.image_size, 3).permute(0, 3, 1, 2)
        x = (x * (1.0 / 255.0) - st.image_mean[:, None, None]) / st.image_std[:, None, None]
        vis = self.vision
        y = F.relu(vis.stem_norm(vis.stem(x)))
        for stage in vis.stages:
            y = stage(y)
        g = cfg.pool_grid
        y = F.avg_pool2d(y, cfg.feature_size // g)  # g x g cells, row-major below
        # A token's row is cells_per_token consecutive cells side by side.
        cells = y.flatten(2).transpose(1, 2)  # [B*N, g*g, C]
        nt = cfg.tokens_per_view
        tok = vis.proj(cells.reshape(B * N, nt, cfg.vision_token_width))  # [B*N, nt, D]
        view = vis.view_embed.repeat_interleave(cfg.n_frames, dim=0)  # image n -> view n // Nf
        return (tok.reshape(B, N, nt, -1) + view[None, :, None, :]).reshape(B, N * nt, -1)

    def context_tokens(self, tok, proprio, goal):
        """§3: C = [vision tokens; ctx.proprio(p_n); ctx.goal(g)] + ctx.pos, with goal_film
        the vision tokens first scaled by 1 + ctx.film(g)."""
        st = self.norm
        sd = torch.where(st.proprio_std < KMIN_PROPRIO_STD, torch.ones_like(st.proprio_std),
                         st.proprio_std)
        pn = (proprio - st.proprio_mean) / sd
        if self.cfg.goal_film:
            # One gain per feature, shared by every view, frame and token: what a token says
            # can depend on the instruction before any attention reads it.
            tok = tok * (1.0 + self.ctx.film(goal))[:, None]
        c = torch.cat([tok, self.ctx.proprio(pn)[:, None], self.ctx.goal(goal)[:, None]], dim=1)
        return c + self.ctx.pos

    def skill_predictor(self, c):
        sk = self.skill
        cn = sk.norm(c)
        q = sk.attn.q(sk.query[None]).expand(c.shape[0], 1, -1)
        a = sk.attn.o(mha(q, sk.attn.k(cn), sk.attn.v(cn), self.cfg.n_heads))[:, 0]
        return sk.ffn(a)

    def step_embedding(self, t):
        return self.time(self.sinusoids[t.long()].to(self.ctx.pos.dtype))

    def forward(self, images, proprio, goal, x_t, t):
        """The training forward. Returns a dict: eps_hat [B,H,A], z_hat [B,U], and per layer
        logits (broadcast Psi [B,T,E], before the temperature), probs, kept."""
        cfg = self.cfg
        B, Tc = images.shape[0], cfg.context_tokens
        c_tok = self.encode_context(images, proprio, goal)
        z_hat = self.skill_predictor(c_tok)
        c = self.cond.c(z_hat)
        tau = self.step_embedding(t)
        chunk_row = self.cond.z(z_hat) if cfg.routing == "skill" else tau
        h = torch.cat([c_tok, self.act.embed(x_t) + tau[:, None]], dim=1)
        out = {"z_hat": z_hat, "logits": [], "probs": [], "kept": []}
        for layer in self.layers:
            y, k, v = layer.kv(h, c)
            x = layer.attend(h, y, k, v, self.mask)
            T, D = x.shape[1], x.shape[2]
            if cfg.has_moe:
                psi_ctx = layer.router(x[:, :Tc])
                psi_chunk = layer.router(chunk_row)
                psi = torch.cat([psi_ctx, psi_chunk[:, None].expand(B, cfg.horizon, -1)], 1)
                p, kept, g = layer.gates(psi)
                out["logits"].append(psi)
                out["probs"].append(p)
                out["kept"].append(kept)
                h = layer.moe(x.reshape(B * T, D), g.reshape(B * T, -1),
                              kept.reshape(B * T, -1)).reshape(B, T, D)
            else:
                h = layer.moe(x.reshape(B * T, D), None, None).reshape(B, T, D)
        out["eps_hat"] = self.head(h[:, Tc:])
        return out

    # ---- inference (DDIM), §9 -----------------------------------------------------------

    @torch.no_grad()
    def sample(self, images, proprio, goal, noise, trace=None):
        """One action chunk for a batch of observations. noise [B, H, A] is x_S (normalised).
        Returns the normalised x_0 [B, H, A]. With attention block/causal the context rows
        of every layer run once per chunk and only the action rows run at every step.
        `trace` (a dict) receives z_hat, per-layer chunk logits/experts and per-step eps."""
        cfg = self.cfg
        B, Tc = images.shape[0], cfg.context_tokens
        ab = diffusion.alphas_cumprod(cfg)
        steps = diffusion.ddim_timesteps(cfg)
        ratio = cfg.train_steps // cfg.infer_steps
        c_tok = self.encode_context(images, proprio, goal)
        z_hat = self.skill_predictor(c_tok)
        c = self.cond.c(z_hat)
        h_skill = self.cond.z(z_hat)
        if trace is not None:
            trace["z_hat"] = z_hat
            trace["steps"] = []
        cached = cfg.attention != "full"
        ctx_kv, chunk_gates = [], {}
        if cached:
            h = c_tok
            mask = self.mask[:Tc, :Tc]
            for layer in self.layers:
                y, k, v = layer.kv(h, c)
                ctx_kv.append((k, v))
                h = self._context_moe(layer, layer.attend(h, y, k, v, mask))
        x_s = noise
        for i, s in enumerate(steps):
            t = torch.full((B,), s, dtype=torch.long, device=noise.device)
            tau = self.step_embedding(t)
            chunk_row = h_skill if cfg.routing == "skill" else tau
            a = self.act.embed(x_s) + tau[:, None]
            layer_info = []
            if cached:
                h = a
                for l, layer in enumerate(self.layers):
                    kc, vc = ctx_kv[l]
                    y, k, v = layer.kv(h, c)
                    x = layer.attend(h, y, torch.cat([kc, k], 1), torch.cat([vc, v], 1),
                                     self.mask[Tc:])
                    h = self._action_moe(layer, x, chunk_row, chunk_gates, l, layer_info)
            else:
                h = torch.cat([c_tok, a], 1)
                for l, layer in enumerate(self.layers):
                    y, k, v = layer.kv(h, c)
                    x = layer.attend(h, y, k, v, self.mask)
                    hc = self._context_moe(layer, x[:, :Tc])
                    ha = self._action_moe(layer, x[:, Tc:], chunk_row, chunk_gates, l, layer_info)
                    h = torch.cat([hc, ha], 1)
                h = h[:, Tc:]
            eps = self.head(h)
            if trace is not None:
                trace["steps"].append({"t": s, "eps": eps, "layers": layer_info})
            ab_prev = ab[s - ratio] if s - ratio >= 0 else 1.0
            x_s = diffusion.ddim_step(float(ab[s]), float(ab_prev), eps, x_s, cfg.prediction)
        return x_s

    def _context_moe(self, layer, x):
        """Routing and MoE of context rows x [B, N, D]: every token routes itself."""
        D = x.shape[-1]
        if not self.cfg.has_moe:
            return layer.moe(x.reshape(-1, D), None, None).reshape(x.shape)
        _, kept, g = layer.gates(layer.router(x))
        E = g.shape[-1]
        return layer.moe(x.reshape(-1, D), g.reshape(-1, E), kept.reshape(-1, E)).reshape(x.shape)

    def _action_moe(self, layer, x, chunk_row, cache, l, info):
        """MoE of the H action rows x [B, H, D]: every row uses the chunk row's gates."""
        cfg = self.cfg
        if not cfg.has_moe:
            return layer.moe(x.reshape(-1, x.shape[-1]), None, None).reshape(x.shape)
        key = l if cfg.routing == "skill" else None  # skill routing is fixed for the chunk
        if key is not None and key in cache:
            psi, kept, g = cache[key]
        else:
            psi = layer.router(chunk_row)
            _, kept, g = layer.gates(psi)
            if key is not None:
                cache[key] = (psi, kept, g)
        info.append({"logits": psi, "kept": kept, "gates": g})
        B, Hn, D = x.shape
        xn = layer.norm2(x)
        out = x
        for e, expert in enumerate(layer.experts):
            rows = kept[:, e].nonzero(as_tuple=True)[0]
            if rows.numel() == 0:
                continue
            # The chunk's experts run on all H tokens of the samples that chose them.
            y = expert(xn.index_select(0, rows)) * g.index_select(0, rows)[:, None, e:e + 1]
            out = out.index_add(0, rows, y.to(out.dtype))
        return out

    def denormalize(self, x):
        lo, hi = self.norm.action_min, self.norm.action_max
        rng = hi - lo
        # A dimension the demonstrations never varied is output as that constant.
        return torch.where(rng < KMIN_ACTION_RANGE, (0.5 * (lo + hi)).expand_as(x),
                           (x + 1.0) * 0.5 * rng + lo)
