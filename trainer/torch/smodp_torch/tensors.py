"""The tensor list of models/src/tensors.cc: the same names, shapes, roles and order."""

import collections

Spec = collections.namedtuple("Spec", "name shape role module layer expert")

LINEAR_WEIGHT, BIAS, NORM_WEIGHT, NORM_BIAS, CONV_WEIGHT, EMBEDDING, STATISTIC = (
    "linear_weight", "bias", "norm_weight", "norm_bias", "conv_weight", "embedding", "statistic")


def tensor_list(cfg):
    out = []
    scope = {"module": "vision", "layer": -1, "expert": -1}

    def emit(name, role, *shape):
        out.append(Spec(name, tuple(shape), role, scope["module"], scope["layer"], scope["expert"]))

    def linear(p, o, i):
        emit(p + ".weight", LINEAR_WEIGHT, o, i)
        emit(p + ".bias", BIAS, o)

    def norm(p, w):
        emit(p + ".weight", NORM_WEIGHT, w)
        emit(p + ".bias", NORM_BIAS, w)

    def conv(p, o, i):
        emit(p + ".weight", CONV_WEIGHT, o, i, 3, 3)
        emit(p + ".bias", BIAS, o)

    def attention(p, d):
        for x in "qkvo":
            linear(f"{p}.{x}", d, d)

    def set_scope(m, layer=-1, expert=-1):
        scope.update(module=m, layer=layer, expert=expert)

    D, ch = cfg.d_model, cfg.cnn_channels
    set_scope("statistics")
    emit("norm.image_mean", STATISTIC, 3)
    emit("norm.image_std", STATISTIC, 3)
    emit("norm.proprio_mean", STATISTIC, cfg.proprio_dim)
    emit("norm.proprio_std", STATISTIC, cfg.proprio_dim)
    emit("norm.action_min", STATISTIC, cfg.action_dim)
    emit("norm.action_max", STATISTIC, cfg.action_dim)

    set_scope("vision")
    conv("vision.stem", ch[0], 3)
    norm("vision.stem_norm", ch[0])
    for i, c in enumerate(ch):
        conv(f"vision.stages.{i}.conv1", c, c)
        norm(f"vision.stages.{i}.norm1", c)
        conv(f"vision.stages.{i}.conv2", c, c)
        norm(f"vision.stages.{i}.norm2", c)
        if i + 1 < len(ch):
            conv(f"vision.stages.{i}.down", ch[i + 1], c)
            norm(f"vision.stages.{i}.down_norm", ch[i + 1])
    linear("vision.proj", D, cfg.vision_token_width)
    emit("vision.view_embed", EMBEDDING, cfg.n_views, D)

    set_scope("context")
    linear("ctx.proprio", D, cfg.proprio_dim)
    linear("ctx.goal", D, cfg.text_dim)
    if cfg.goal_film:
        linear("ctx.film", D, cfg.text_dim)
    emit("ctx.pos", EMBEDDING, cfg.context_tokens, D)

    set_scope("skill_predictor")
    emit("skill.query", EMBEDDING, D)
    norm("skill.norm", D)
    attention("skill.attn", D)
    linear("skill.ffn.fc1", cfg.skill_hidden, D)
    linear("skill.ffn.fc2", cfg.text_dim, cfg.skill_hidden)

    set_scope("skill_conditioning")
    linear("cond.c", D, cfg.text_dim)
    linear("cond.z", D, cfg.text_dim)

    set_scope("action_tokens")
    linear("act.in", D, cfg.action_dim)
    emit("act.pos", EMBEDDING, cfg.horizon, D)

    set_scope("step_embedding")
    linear("time.fc1", D, D)
    linear("time.fc2", D, D)

    for l in range(cfg.n_layers):
        set_scope("layer_norms", l)
        norm(f"layers.{l}.norm1", D)
        set_scope("attention", l)
        attention(f"layers.{l}.attn", D)
        set_scope("layer_norms", l)
        norm(f"layers.{l}.norm2", D)
        if cfg.has_moe:
            set_scope("router", l)
            linear(f"layers.{l}.router.fc1", cfg.router_hidden, D)
            linear(f"layers.{l}.router.fc2", cfg.n_experts, cfg.router_hidden)
            for x in range(cfg.n_experts):
                set_scope("experts", l, x)
                linear(f"layers.{l}.experts.{x}.fc1", cfg.expert_hidden, D)
                linear(f"layers.{l}.experts.{x}.fc2", D, cfg.expert_hidden)
        else:
            set_scope("dense_ffn", l)
            linear(f"layers.{l}.ffn.fc1", cfg.dense_hidden, D)
            linear(f"layers.{l}.ffn.fc2", D, cfg.dense_hidden)

    set_scope("head")
    norm("head.norm", D)
    linear("head.out", cfg.action_dim, D)
    return out


def parameter_count(cfg):
    n = 0
    for s in tensor_list(cfg):
        if s.role != STATISTIC:
            k = 1
            for d in s.shape:
                k *= d
            n += k
    return n
