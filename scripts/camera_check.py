#!/usr/bin/env python3
"""Does a policy read its cameras? A check on recorded ALOHA-layout episodes.

At the first step of a task's episodes every arm stands in the same rest pose, so the
proprio is identical and only the images (where the objects are) tell the episodes apart.
A policy that reads its cameras spreads its first chunk the way the demonstrations spread
theirs; one that predicts from the proprio and the instruction alone gives every episode
the same chunk. Prints, per joint, the spread (std over episodes) of the demonstrations'
and the policy's target H-1 steps ahead and their correlation, then how much the chunk
moves when the images of another episode replace the episode's own.

    scripts/camera_check.py --smodp build/release/apps/smodp/smodp --model bimanual.smodp \
        --data out/bimanual/data/hand_over_red_cube --episodes 16
"""
import argparse
import glob
import json
import os
import sys
import tempfile

import h5py
import numpy as np

from open_loop import ALOHA_NAMES as NAMES, ALOHA_VIEWS as VIEWS, act as act_on_file

OBS_PATH = os.path.join(tempfile.mkdtemp(prefix="smodp_camera_check_"), "obs.json")


def act(smodp, model, obs):
    with open(OBS_PATH, "w") as f:
        json.dump(obs, f)
    return act_on_file(smodp, model, OBS_PATH, 0)


def episode(fn, t):
    with h5py.File(fn, "r") as f:
        images = [f["observations/images/" + v][t].reshape(-1).tolist() for v in VIEWS]
        return {"images": images, "qpos": f["observations/qpos"][t], "action": f["action"][:]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--smodp", default="smodp", help="the smodp binary")
    ap.add_argument("--model", required=True, help=".smodp policy (14-D actions)")
    ap.add_argument("--data", required=True, help="one task's folder of episode_*.hdf5")
    ap.add_argument("--episodes", type=int, default=16, help="first N episodes")
    ap.add_argument("--step", type=int, default=0, help="observation step of each episode")
    a = ap.parse_args()
    files = sorted(glob.glob(os.path.join(a.data, "*.hdf5")))[:a.episodes]
    if len(files) < 2:
        sys.exit(f"need at least 2 episodes in {a.data}")
    task = os.path.basename(os.path.abspath(a.data))
    eps = [episode(fn, a.step) for fn in files]
    preds, demos, swap = [], [], []
    for i, e in enumerate(eps):
        obs = {"images": e["images"], "proprio": e["qpos"].tolist(), "task": task}
        p = act(a.smodp, a.model, obs)
        h = len(p)
        preds.append(p[h - 1] - e["qpos"])
        demos.append(e["action"][min(a.step + h - 1, len(e["action"]) - 1)] - e["qpos"])
        other = eps[(i + 1) % len(eps)]
        q = act(a.smodp, a.model, dict(obs, images=other["images"]))
        swap.append(np.abs(q - p).max(0))
        print(f"\r{i + 1}/{len(eps)} episodes", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    preds, demos, swap = np.array(preds), np.array(demos), np.array(swap)
    print(f"{task}, {len(eps)} episodes, observation step {a.step}, target {h - 1} steps ahead")
    print(f"{'joint':18} {'demo std':>9} {'policy std':>11} {'corr':>6} {'image swap':>11}")
    for j, n in enumerate(NAMES):
        sd, sp = demos[:, j].std(), preds[:, j].std()
        corr = f"{np.corrcoef(demos[:, j], preds[:, j])[0, 1]:6.2f}" if sd > 1e-6 and sp > 1e-9 \
            else "     -"
        print(f"{n:18} {sd:9.3f} {sp:11.3f} {corr} {swap[:, j].mean():11.3f}")


if __name__ == "__main__":
    main()
