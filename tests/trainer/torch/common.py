"""Shared helpers of the PyTorch reference tests: paths, small configs, random batches."""

import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
TORCH_DIR = os.path.join(ROOT, "trainer", "torch")
sys.path.insert(0, TORCH_DIR)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from smodp_torch import config, safetensors, text  # noqa: E402

SKIP = 77  # ctest SKIP_RETURN_CODE

LABELS = ["pick up the bowl", "pick up the red bowl", "place the bowl on the plate",
          "open the top drawer", "close the top drawer", "turn on the stove",
          "put the mug in the basket", "pick up the mug"]


def variant(base, attention, routing, **kw):
    """A config derived from a built-in one with another attention mask / routing."""
    c = config.load(base).to_dict()
    c.update(name=f"{base}-{attention}-{routing}", attention=attention, routing=routing, **kw)
    return c


def write_config(d, path):
    with open(path, "w") as f:
        json.dump(d, f, indent=1)
    return path


def smodp_init(smodp, cfg_path, out, seed=1):
    subprocess.run([smodp, "init", "--config", cfg_path, "--seed", str(seed), "-o", out],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def perturb_checkpoint(path, seed):
    """Gives the statistics, norm affines and ctx.film non-trivial values, so their effect and
    their gradients are exercised (an initialised checkpoint has them neutral; a zero ctx.film
    is the identity scaling)."""
    tensors, meta = safetensors.read(path)
    g = torch.Generator().manual_seed(seed)
    for name, t in tensors.items():
        if name.startswith("norm."):
            if name.endswith("_std"):
                tensors[name] = 0.5 + torch.rand(t.shape, generator=g)
            elif name == "norm.image_mean":
                tensors[name] = 0.3 + 0.4 * torch.rand(t.shape, generator=g)
            elif name == "norm.action_min":
                tensors[name] = -1.0 - torch.rand(t.shape, generator=g)
            elif name == "norm.action_max":
                tensors[name] = 1.0 + torch.rand(t.shape, generator=g)
            else:
                tensors[name] = torch.randn(t.shape, generator=g)
        elif "norm" in name and name.endswith(".weight"):
            tensors[name] = 1.0 + 0.2 * torch.randn(t.shape, generator=g)
        elif "norm" in name and name.endswith(".bias"):
            tensors[name] = 0.1 * torch.randn(t.shape, generator=g)
        elif name.startswith("ctx.film."):
            tensors[name] = torch.rand(t.shape, generator=g) - 0.5  # in [-0.5, 0.5)
    safetensors.write(path, list(tensors.items()), meta)


def random_batch(cfg, batch, seed):
    """A batch dict of float32 tensors as parity.py reads it."""
    g = torch.Generator().manual_seed(seed)
    N, S = cfg.n_views * cfg.n_frames, cfg.image_size
    labels = [LABELS[(seed + 3 * i) % len(LABELS)] for i in range(batch)]
    skill = torch.from_numpy(np.stack([text.lexical_embedding(s, cfg.text_dim) for s in labels]))
    goal = torch.from_numpy(np.stack([text.lexical_embedding("task " + s, cfg.text_dim)
                                      for s in labels]))
    return {
        "images": torch.randint(0, 256, (batch, N, S, S, 3), generator=g).float(),
        "proprio": torch.randn(batch, cfg.proprio_dim, generator=g),
        "goal": goal,
        "x0": torch.rand(batch, cfg.horizon, cfg.action_dim, generator=g) * 2 - 1,
        "eps": torch.randn(batch, cfg.horizon, cfg.action_dim, generator=g),
        "t": torch.randint(0, cfg.train_steps, (batch,), generator=g).float(),
        "skill": skill,
    }


def write_batch(b, path):
    safetensors.write(path, list(b.items()))
    return path


def arg(name, default=None):
    """--name VALUE from sys.argv."""
    if name in sys.argv:
        i = sys.argv.index(name)
        if i + 1 < len(sys.argv):
            return sys.argv[i + 1]
    return default
