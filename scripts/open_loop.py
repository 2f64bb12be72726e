#!/usr/bin/env python3
"""Open-loop check of a policy on recorded demonstrations.

Feeds observations of demonstrations (LIBERO-layout HDF5, as `smodp sim collect` writes them)
to `smodp act` and compares the predicted chunk with the actions the demonstration took from
that state. Prints, per action dimension, the mean absolute error of the executed part of the
chunk against a policy that always outputs zero, and, where the demonstration moves fast
(|a| > 0.5), how often the prediction moves the same way. Several seeds per observation show
whether the policy is sure of a direction or samples one at random.

    scripts/open_loop.py --smodp build/release/apps/smodp/smodp --model policy.smodp \
        --data out/demo/data --every 5 --seeds 3
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile

import h5py
import numpy as np

NAMES = ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]


def observation(g, t, task):
    proprio = np.concatenate([g["obs/joint_states"][t], g["obs/gripper_states"][t]])
    return {
        "images": [g["obs/agentview_rgb"][t].reshape(-1).tolist(),
                   g["obs/eye_in_hand_rgb"][t].reshape(-1).tolist()],
        "proprio": proprio.tolist(),
        "task": task,
    }


def act(smodp, model, obs_path, seed):
    r = subprocess.run([smodp, "act", "--model", model, "--obs", obs_path, "--seed", str(seed)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit("smodp act failed: " + r.stderr.strip())
    out = json.loads(r.stdout)
    return np.array(out["actions"]).reshape(out["horizon"], out["action_dim"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--smodp", default="smodp", help="the smodp binary")
    ap.add_argument("--model", required=True, help=".smodp policy")
    ap.add_argument("--data", required=True, help="directory of *.hdf5 demonstration files")
    ap.add_argument("--files", type=int, default=0, help="first N files only (0: all)")
    ap.add_argument("--demo", default="demo_0", help="demonstration of each file")
    ap.add_argument("--every", type=int, default=5, help="every N-th step of the demonstration")
    ap.add_argument("--seeds", type=int, default=3, help="chunks sampled per observation")
    ap.add_argument("--n-exec", type=int, default=8, help="actions of a chunk compared")
    a = ap.parse_args()

    files = sorted(glob.glob(os.path.join(a.data, "*.hdf5")))
    if a.files > 0:
        files = files[:a.files]
    if not files:
        sys.exit(f"no *.hdf5 in {a.data}")
    err, zero, agree, moving = [], [], np.zeros(7), np.zeros(7)
    obs_path = os.path.join(tempfile.mkdtemp(prefix="smodp_open_loop_"), "obs.json")
    done = 0
    for fn in files:
        task = os.path.splitext(os.path.basename(fn))[0]
        with h5py.File(fn, "r") as f:
            g = f["data"][a.demo]
            actions = g["actions"][:]
            for t in range(0, len(actions) - a.n_exec, a.every):
                with open(obs_path, "w") as o:
                    json.dump(observation(g, t, task), o)
                ref = actions[t:t + a.n_exec]
                for seed in range(a.seeds):
                    pred = act(a.smodp, a.model, obs_path, seed)[:a.n_exec]
                    err.append(np.abs(pred - ref).mean(0))
                    zero.append(np.abs(ref).mean(0))
                    fast = np.abs(ref) > 0.5
                    moving += fast.sum(0)
                    agree += (fast & (np.sign(pred) == np.sign(ref))).sum(0)
                done += 1
        print(f"\r{done} observations from {task}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    err, zero = np.mean(err, 0), np.mean(zero, 0)
    print(f"{done} observations x {a.seeds} seeds, first {a.n_exec} actions of each chunk")
    print(f"{'dim':8} {'MAE':>7} {'zero':>7} {'same direction when |a|>0.5':>30}")
    for j, n in enumerate(NAMES):
        same = f"{agree[j] / moving[j]:.0%} of {int(moving[j])}" if moving[j] else "-"
        print(f"{n:8} {err[j]:7.3f} {zero[j]:7.3f} {same:>30}")


if __name__ == "__main__":
    main()
