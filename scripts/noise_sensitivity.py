#!/usr/bin/env python3
"""At which noise levels does a policy's denoiser use its cameras? A check on ALOHA episodes.

At the first step of a task's episodes every arm stands in the same rest pose, so only the
images tell the episodes apart. For diffusion steps t, this noises each episode's own first
chunk (one fixed eps), runs the PyTorch reference of the checkpoint once with the episode's
images and once with the next episode's, and prints, for one joint, the rms error of the
implied clean chunk x0_hat (from eps_hat, or from v_hat for a v-predicting config) against the
demonstration's, how much x0_hat moves when the images are swapped, and the spread of the
demonstrations' chunks over episodes (all in normalised action units). A denoiser that reads
the cameras moves x0_hat by about the spread where x_t says little (large t).

    scripts/noise_sensitivity.py --checkpoint run/train/checkpoint.safetensors \\
        --data out/bimanual/data/hand_over_red_cube --episodes 8
"""
import argparse
import glob
import os
import sys

import h5py
import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "trainer",
                                "torch"))
from smodp_torch import checkpoint, data, diffusion, text  # noqa: E402

from open_loop import ALOHA_NAMES, ALOHA_VIEWS  # noqa: E402


def first_steps(files, horizon, stats):
    images, proprio, x0, instruction = [], [], [], None
    for fn in files:
        with h5py.File(fn, "r") as f:
            images.append(np.stack([f["observations/images/" + v][0] for v in ALOHA_VIEWS]))
            proprio.append(f["observations/qpos"][0])
            a = f["action"][:]
            a = a[np.minimum(np.arange(horizon), len(a) - 1)]
            x0.append(data.normalize_actions(torch.from_numpy(a).float(), stats).numpy())
            instruction = f.attrs["language_instruction"]
    if isinstance(instruction, bytes):
        instruction = instruction.decode()
    as_t = [torch.tensor(np.stack(v)).float() for v in (images, proprio, x0)]
    return (*as_t, instruction)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", required=True, help="a .safetensors checkpoint (14-D actions)")
    ap.add_argument("--data", required=True, help="one task's folder of episode_*.hdf5")
    ap.add_argument("--episodes", type=int, default=8, help="first N episodes (by number)")
    ap.add_argument("--joint", default="left_waist", choices=ALOHA_NAMES)
    ap.add_argument("--steps", default="5,30,60,90", help="diffusion steps t, comma-separated")
    ap.add_argument("--seed", type=int, default=0, help="seed of the fixed eps")
    a = ap.parse_args()
    torch.set_num_threads(1)
    m, _ = checkpoint.load_model(a.checkpoint)
    m.eval()
    cfg = m.cfg
    files = sorted(glob.glob(os.path.join(a.data, "episode_*.hdf5")),
                   key=lambda f: int(os.path.basename(f)[8:-5]))[:a.episodes]
    if len(files) < 2:
        sys.exit(f"need at least 2 episodes in {a.data}")
    stats = {"action_min": m.norm.action_min.numpy(), "action_max": m.norm.action_max.numpy()}
    images, proprio, x0, instruction = first_steps(files, cfg.horizon, stats)
    goal = torch.tensor(text.lexical_embedding(instruction, cfg.text_dim)).float()
    goal = goal[None].expand(len(files), -1)
    other = images.roll(1, 0)
    abar = torch.tensor(diffusion.alphas_cumprod(cfg)).float()
    eps = torch.randn(x0.shape, generator=torch.Generator().manual_seed(a.seed))
    j = ALOHA_NAMES.index(a.joint)
    spread = float((x0 - x0.mean(0))[..., j].pow(2).mean().sqrt())
    print(f"{os.path.basename(os.path.abspath(a.data))}, {len(files)} episodes at step 0, "
          f"{a.joint} over the chunk, normalised units; spread over episodes {spread:.4f}")
    print(f"{'t':>3} {'x0_hat rms error':>17} {'change, other images':>21}")
    with torch.no_grad():
        for t in (int(s) for s in a.steps.split(",")):
            ab = abar[t]
            x_t = ab.sqrt() * x0 + (1 - ab).sqrt() * eps
            steps = torch.full((len(files),), t, dtype=torch.long)
            x_hat = [diffusion.clean_estimate(ab, m(im, proprio, goal, x_t, steps)["eps_hat"], x_t,
                                              cfg.prediction) for im in (images, other)]
            err = float((x_hat[0] - x0)[..., j].pow(2).mean().sqrt())
            moved = float((x_hat[0] - x_hat[1])[..., j].pow(2).mean().sqrt())
            print(f"{t:3d} {err:17.4f} {moved:21.4f}")


if __name__ == "__main__":
    main()
