"""ModelConfig: the keys, defaults and checks of models/src/config.cc and config_json.cc."""

import dataclasses
import json
import math
import os

import numpy as np

REPO_ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
CONFIG_DIR = os.path.join(REPO_ROOT, "models", "configs")

ATTENTION = ("block", "causal", "full")
ROUTING = ("skill", "noise", "dense")
SCHEDULES = ("squaredcos_cap_v2", "linear")
LOAD_BALANCE = ("tokens", "context_and_chunks")
PREDICTION = ("epsilon", "v")


class ConfigError(ValueError):
    pass


def _f32(v):
    # The C++ struct stores float32; rounding here makes both sides agree on every value.
    return float(np.float32(v))


@dataclasses.dataclass
class ModelConfig:
    name: str = "unnamed"
    d_model: int = 64
    n_layers: int = 2
    n_heads: int = 4
    n_experts: int = 4
    top_k: int = 2
    expert_hidden: int = 128
    router_hidden: int = 32
    router_temperature: float = 1.0
    renormalize_gates: bool = False
    attention: str = "block"
    routing: str = "skill"
    horizon: int = 10
    action_dim: int = 7
    proprio_dim: int = 9
    n_exec: int = 8
    n_views: int = 2
    n_frames: int = 1
    image_size: int = 64
    tokens_per_view: int = 4
    pool_cells: int = 0  # 0: tokens_per_view (a token per cell)
    goal_film: bool = False  # vision tokens scaled by 1 + ctx.film(goal) (docs/model.md §3)
    cnn_channels: tuple = (8, 16)
    gn_groups: int = 4
    text_dim: int = 32
    skill_hidden: int = 64
    train_steps: int = 100
    infer_steps: int = 10
    schedule: str = "squaredcos_cap_v2"
    prediction: str = "epsilon"  # the head's target: "epsilon" or "v" (docs/model.md §9)
    lambda_lb: float = _f32(0.01)
    lambda_inter: float = _f32(0.1)
    lambda_intra: float = _f32(0.1)
    contrastive_temperature: float = _f32(0.1)
    keep_ratio: float = _f32(0.1)
    intra_layers: object = "all"  # "all" or a sorted tuple of layer indices
    load_balance: str = "tokens"

    # Derived sizes, as in config.h.
    @property
    def head_dim(self):
        return self.d_model // self.n_heads

    @property
    def cnn_stages(self):
        return len(self.cnn_channels)

    @property
    def vision_cells(self):
        return self.pool_cells or self.tokens_per_view

    @property
    def cells_per_token(self):
        return self.vision_cells // self.tokens_per_view

    @property
    def vision_token_width(self):
        return self.cells_per_token * self.cnn_channels[-1]

    @property
    def pool_grid(self):
        g = 1
        while g * g <= self.vision_cells:
            if g * g == self.vision_cells:
                return g
            g += 1
        return 0

    @property
    def vision_tokens(self):
        return self.n_views * self.n_frames * self.tokens_per_view

    @property
    def context_tokens(self):
        return self.vision_tokens + 2

    @property
    def total_tokens(self):
        return self.context_tokens + self.horizon

    @property
    def feature_size(self):
        return self.image_size >> self.cnn_stages

    @property
    def has_moe(self):
        return self.routing != "dense"

    @property
    def dense_hidden(self):
        return self.top_k * self.expert_hidden

    def intra_layer(self, l):
        return self.intra_layers == "all" or l in self.intra_layers

    def to_dict(self):
        d = dataclasses.asdict(self)
        d["cnn_channels"] = list(self.cnn_channels)
        if not self.pool_cells:
            del d["pool_cells"]  # as the C++ writer: absent means a token per cell
        if not self.goal_film:
            del d["goal_film"]  # as the C++ writer: absent means no goal scaling
        if self.prediction == "epsilon":
            del d["prediction"]  # as the C++ writer: absent means eps
        d["intra_layers"] = "all" if self.intra_layers == "all" else list(self.intra_layers)
        return d

    def to_json(self, indent=None):
        # Sorted keys, like nlohmann::json's std::map objects.
        if indent is None:
            return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return json.dumps(self.to_dict(), sort_keys=True, indent=indent)

    def replace(self, **kw):
        c = dataclasses.replace(self, **kw)
        validate(c)
        return c


_INT_KEYS = {"d_model", "n_layers", "n_heads", "n_experts", "top_k", "expert_hidden",
             "router_hidden", "horizon", "action_dim", "proprio_dim", "n_exec", "n_views",
             "n_frames", "image_size", "tokens_per_view", "pool_cells", "gn_groups", "text_dim",
             "skill_hidden", "train_steps", "infer_steps"}
_FLOAT_KEYS = {"router_temperature", "lambda_lb", "lambda_inter", "lambda_intra",
               "contrastive_temperature", "keep_ratio"}


def _bad(key, why):
    raise ConfigError(f"config key '{key}': {why}")


def _int(v, key):
    if not isinstance(v, int) or isinstance(v, bool):
        _bad(key, "must be an integer")
    if v < -(1 << 30) or v > (1 << 30):
        _bad(key, "out of range")
    return v


def from_dict(j):
    if not isinstance(j, dict):
        raise ConfigError("config must be a JSON object")
    c = ModelConfig()
    for k, v in j.items():
        if k == "name":
            if not isinstance(v, str):
                _bad(k, "must be a string")
            if not v or len(v.encode()) >= 32:
                _bad(k, "must have 1 to 31 characters")
            c.name = v
        elif k in _INT_KEYS:
            setattr(c, k, _int(v, k))
        elif k in _FLOAT_KEYS:
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                _bad(k, "must be a number")
            setattr(c, k, _f32(v))
        elif k in ("renormalize_gates", "goal_film"):
            if not isinstance(v, bool):
                _bad(k, "must be true or false")
            setattr(c, k, v)
        elif k in ("attention", "routing", "schedule", "load_balance", "prediction"):
            if not isinstance(v, str):
                _bad(k, "must be a string")
            allowed = {"attention": ATTENTION, "routing": ROUTING, "schedule": SCHEDULES,
                       "load_balance": LOAD_BALANCE, "prediction": PREDICTION}[k]
            if v not in allowed:
                if k == "schedule":
                    _bad(k, "must be squaredcos_cap_v2 or linear")
                if k == "prediction":
                    _bad(k, "must be epsilon or v")
                _bad(k, "must be one of " + ", ".join(allowed))
            setattr(c, k, v)
        elif k == "cnn_channels":
            if not isinstance(v, list) or not v or len(v) > 6:
                _bad(k, "must be a list of 1 to 6 channel counts")
            c.cnn_channels = tuple(_int(x, k) for x in v)
        elif k == "intra_layers":
            if v == "all":
                c.intra_layers = "all"
            elif isinstance(v, list) and v:
                layers = set()
                for x in v:
                    l = _int(x, k)
                    if l < 0 or l >= 32:
                        _bad(k, "layer index out of range")
                    layers.add(l)
                c.intra_layers = tuple(sorted(layers))
            else:
                _bad(k, 'must be "all" or a non-empty list of layer indices')
        else:
            _bad(k, "unknown key")
    validate(c)
    return c


def from_json(text):
    try:
        j = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"config is not valid JSON: {e}") from None
    return from_dict(j)


def validate(c):
    """The checks of models::validate, with the same messages."""
    fail = _bad
    for key in ("d_model", "n_layers", "n_heads", "n_experts", "top_k", "expert_hidden",
                "router_hidden", "horizon", "action_dim", "proprio_dim", "n_exec", "n_views",
                "n_frames", "image_size", "tokens_per_view", "gn_groups", "text_dim",
                "skill_hidden", "train_steps", "infer_steps"):
        if getattr(c, key) <= 0:
            fail(key, "must be a positive integer")
    if c.cnn_stages <= 0:
        fail("cnn_stages", "must be a positive integer")
    if c.d_model % c.n_heads:
        fail("n_heads", "must divide d_model")
    if c.n_layers > 32:
        fail("n_layers", "at most 32 layers")
    if c.n_experts > 64:
        fail("n_experts", "at most 64 experts")
    if c.top_k > c.n_experts:
        fail("top_k", "must not exceed n_experts")
    if c.n_exec > c.horizon:
        fail("n_exec", "must not exceed horizon")
    if c.cnn_stages > 6:
        fail("cnn_channels", "at most 6 stages")
    for ch in c.cnn_channels:
        if ch <= 0:
            fail("cnn_channels", "every stage needs a positive channel count")
        if ch % c.gn_groups:
            fail("gn_groups", "must divide every entry of cnn_channels")
    cells_key = "pool_cells" if c.pool_cells else "tokens_per_view"
    if c.pool_cells < 0:
        fail("pool_cells", "must be 0 or a positive integer")
    if c.pool_grid == 0:
        fail(cells_key, "must be a perfect square (1, 4, 9, 16, ...)")
    if c.vision_cells % c.tokens_per_view:
        fail("tokens_per_view", "must divide pool_cells (cells per token)")
    s = c.image_size
    for _ in range(c.cnn_stages):
        if s % 2:
            fail("image_size", "must be divisible by 2^cnn_stages")
        s //= 2
    if s % c.pool_grid:
        fail(cells_key, "the pooling grid must divide the CNN's output size "
             "(image_size / 2^cnn_stages)")
    if c.d_model % 2:
        fail("d_model", "must be even (sinusoidal step embedding)")
    if not (c.router_temperature > 0 and math.isfinite(c.router_temperature)):
        fail("router_temperature", "must be a positive finite number")
    if c.infer_steps > c.train_steps:
        fail("infer_steps", "must not exceed train_steps")
    if c.train_steps % c.infer_steps:
        fail("infer_steps", "must divide train_steps (evenly spaced DDIM steps)")
    if not (c.contrastive_temperature > 0 and math.isfinite(c.contrastive_temperature)):
        fail("contrastive_temperature", "must be a positive finite number")
    if not (0 < c.keep_ratio <= 1):
        fail("keep_ratio", "must be in (0, 1]")
    for v in (c.lambda_lb, c.lambda_inter, c.lambda_intra):
        if not (v >= 0 and math.isfinite(v)):
            fail("lambda_*", "loss weights must be finite and non-negative")
    if c.intra_layers != "all" and any(l >= c.n_layers for l in c.intra_layers):
        fail("intra_layers", "names a layer >= n_layers")
    if c.attention not in ATTENTION:
        fail("attention", "unknown mode")
    if c.routing not in ROUTING:
        fail("routing", "unknown mode")
    if c.schedule not in SCHEDULES:
        fail("schedule", "unknown schedule")
    if c.load_balance not in LOAD_BALANCE:
        fail("load_balance", "unknown mode")
    if c.prediction not in PREDICTION:
        fail("prediction", "unknown target")
    return c


def builtin_names():
    return sorted(f[:-5] for f in os.listdir(CONFIG_DIR) if f.endswith(".json"))


def load(name_or_path):
    """A built-in config name (tiny, edge, paper, aloha) or a JSON file."""
    builtin = os.path.join(CONFIG_DIR, name_or_path + ".json")
    if "/" not in name_or_path and os.path.exists(builtin):
        with open(builtin) as f:
            return from_json(f.read())
    if not os.path.exists(name_or_path):
        raise ConfigError(f"no built-in config named '{name_or_path}' (built-in: "
                          f"{', '.join(builtin_names())}) and no such file")
    with open(name_or_path) as f:
        text = f.read()
    try:
        return from_json(text)
    except ConfigError as e:
        raise ConfigError(f"{name_or_path}: {e}") from None
