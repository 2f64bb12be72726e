"""Checkpoints: safetensors with the config JSON under __metadata__["smodp.config"]
(models/include/smodp/models/checkpoint.h), and the deterministic initialisation of
models::init_checkpoint reproduced value for value."""

import math

import numpy as np
import torch

from . import config as config_mod
from . import safetensors
from .diffusion import noise_words
from .model import SMoDP
from .tensors import (BIAS, CONV_WEIGHT, EMBEDDING, LINEAR_WEIGHT, NORM_BIAS, NORM_WEIGHT,
                      STATISTIC, tensor_list)

CONFIG_KEY = safetensors.CONFIG_KEY


def read(path, config_override=None):
    """-> (cfg, tensors dict, metadata). Checks the stored config against an override."""
    tensors, meta = safetensors.read(path)
    if CONFIG_KEY in meta:
        try:
            cfg = config_mod.from_json(meta[CONFIG_KEY])
        except config_mod.ConfigError as e:
            raise safetensors.SafeTensorsError(f"{path}: stored config is invalid: {e}") from None
        if config_override is not None and config_override != cfg:
            raise safetensors.SafeTensorsError(
                f"{path}: the given config '{config_override.name}' does not match the config "
                f"stored in the checkpoint ('{cfg.name}')")
    elif config_override is not None:
        cfg = config_override
    else:
        raise safetensors.SafeTensorsError(f"{path}: the checkpoint stores no config")
    return cfg, tensors, meta


def load_model(path, config_override=None, dtype=torch.float32):
    cfg, tensors, meta = read(path, config_override)
    m = SMoDP(cfg).to(dtype)
    try:
        m.load_tensors(tensors)
    except ValueError as e:
        raise safetensors.SafeTensorsError(f"{path}: {e}") from None
    return m, meta


def save_model(model, path, metadata=None):
    meta = dict(metadata or {})
    meta[CONFIG_KEY] = model.cfg.to_json()
    safetensors.write(path, model.tensors(), meta)


def init_tensors(cfg, seed):
    """name -> float32 numpy, equal to `smodp init --seed seed` (same stream, same order)."""
    counter = [0]

    def uniform(n):
        z = noise_words(seed, counter[0], n)
        counter[0] += n
        return (z >> np.uint64(11)).astype(np.float64) * 2.0 ** -53

    out, fan_in = {}, 1
    for s in tensor_list(cfg):
        n = int(np.prod(s.shape)) if s.shape else 1
        if s.name.startswith("ctx.film."):
            # Zero and no draw: the goal scaling starts as the identity and every other
            # tensor is what the seed gives without goal_film (docs/model.md §12).
            v = np.zeros(n, np.float32)
        elif s.role in (LINEAR_WEIGHT, CONV_WEIGHT):
            fan_in = n // s.shape[0]
            b = 1.0 / math.sqrt(fan_in)
            v = ((2.0 * uniform(n) - 1.0) * b).astype(np.float32)
        elif s.role == BIAS:
            b = 1.0 / math.sqrt(fan_in)
            v = ((2.0 * uniform(n) - 1.0) * b).astype(np.float32)
        elif s.role == NORM_WEIGHT:
            v = np.ones(n, np.float32)
        elif s.role == NORM_BIAS:
            v = np.zeros(n, np.float32)
        elif s.role == EMBEDDING:
            u = uniform(2 * n)
            v = np.empty(n, np.float32)
            # libm's log and cos (math module), as the C++ code calls them.
            for i in range(n):
                r = math.sqrt(-2.0 * math.log(1.0 - u[2 * i]))
                v[i] = 0.02 * (r * math.cos(2.0 * math.pi * u[2 * i + 1]))
        else:
            fill = {"norm.image_mean": 0.5, "norm.image_std": 0.25, "norm.proprio_std": 1.0,
                    "norm.action_min": -1.0, "norm.action_max": 1.0}.get(s.name, 0.0)
            v = np.full(n, fill, np.float32)
        out[s.name] = v.reshape(s.shape)
    return out
