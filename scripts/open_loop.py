#!/usr/bin/env python3
"""Open-loop check of a policy on recorded demonstrations.

Feeds observations of demonstrations (as `smodp sim collect` writes them: LIBERO's layout for
the single arm, ALOHA's for the bimanual robot) to `smodp act` and compares the predicted chunk
with the actions the demonstration took from that state. Prints, per action dimension, the
mean absolute error of the executed part of the chunk against a baseline, and, where the
demonstration moves fast, how often the prediction moves the same way. Several seeds per
observation show whether the policy is sure of a direction or samples one at random.

The baseline and the motion depend on the action: the single arm's actions are motions
(baseline: always zero; fast: |a| > 0.5); ALOHA's are joint targets (baseline: hold the
measured joints, a = qpos; fast: |a - qpos| > 0.05 rad, or 0.2 for the grippers' opening).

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
ALOHA_JOINTS = ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate",
                "gripper"]
ALOHA_NAMES = [f"{arm}_{j}" for arm in ("left", "right") for j in ALOHA_JOINTS]
ALOHA_VIEWS = ["cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist"]
ALOHA_FAST = np.array([0.05] * 6 + [0.2] + [0.05] * 6 + [0.2])


class Libero:
    """One demonstration of a LIBERO-layout file: its actions and observations."""
    names = NAMES

    def __init__(self, f, fn, demo):
        self.g = f["data"][demo]
        self.task = os.path.splitext(os.path.basename(fn))[0]
        self.actions = self.g["actions"][:]

    def observation(self, t):
        return observation(self.g, t, self.task)

    def baseline(self, t, n):
        return np.zeros((n, self.actions.shape[1]))

    def fast(self, ref, t):
        return np.abs(ref) > 0.5


class Aloha:
    """An ALOHA-layout episode file: the task is its folder."""
    names = ALOHA_NAMES

    def __init__(self, f, fn, demo):
        self.f = f
        self.task = os.path.basename(os.path.dirname(os.path.abspath(fn)))
        self.actions = f["action"][:]
        self.qpos = f["observations/qpos"][:]

    def observation(self, t):
        return {"images": [self.f["observations/images/" + v][t].reshape(-1).tolist()
                           for v in ALOHA_VIEWS],
                "proprio": self.qpos[t].tolist(), "task": self.task}

    def baseline(self, t, n):
        return np.repeat(self.qpos[t][None, :], n, axis=0)

    def fast(self, ref, t):
        return np.abs(ref - self.qpos[t]) > ALOHA_FAST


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
    ap.add_argument("--demo", default="demo_0",
                    help="demonstration of each LIBERO file (an ALOHA file is one episode)")
    ap.add_argument("--every", type=int, default=5, help="every N-th step of the demonstration")
    ap.add_argument("--seeds", type=int, default=3, help="chunks sampled per observation")
    ap.add_argument("--n-exec", type=int, default=8, help="actions of a chunk compared")
    a = ap.parse_args()

    # The folder's files and those of its immediate subdirectories (ALOHA: a folder per task).
    files = sorted(glob.glob(os.path.join(a.data, "*.hdf5")) +
                   glob.glob(os.path.join(a.data, "*", "*.hdf5")))
    if a.files > 0:
        files = files[:a.files]
    if not files:
        sys.exit(f"no *.hdf5 in {a.data} or its subdirectories")
    err, base, agree, moving, names = [], [], None, None, None
    obs_path = os.path.join(tempfile.mkdtemp(prefix="smodp_open_loop_"), "obs.json")
    done = 0
    for fn in files:
        with h5py.File(fn, "r") as f:
            d = (Aloha if "observations" in f and "action" in f else Libero)(f, fn, a.demo)
            names = d.names
            if agree is None:
                agree, moving = np.zeros(len(names)), np.zeros(len(names))
            for t in range(0, len(d.actions) - a.n_exec, a.every):
                with open(obs_path, "w") as o:
                    json.dump(d.observation(t), o)
                ref = d.actions[t:t + a.n_exec]
                hold = d.baseline(t, len(ref))
                fast = d.fast(ref, t)
                for seed in range(a.seeds):
                    pred = act(a.smodp, a.model, obs_path, seed)[:a.n_exec]
                    err.append(np.abs(pred - ref).mean(0))
                    base.append(np.abs(hold - ref).mean(0))
                    moving += fast.sum(0)
                    agree += (fast & (np.sign(pred - hold) == np.sign(ref - hold))).sum(0)
                done += 1
        print(f"\r{done} observations from {d.task}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    err, base = np.mean(err, 0), np.mean(base, 0)
    print(f"{done} observations x {a.seeds} seeds, first {a.n_exec} actions of each chunk")
    print(f"{'dim':18} {'MAE':>7} {'baseline':>9} {'same direction when fast':>26}")
    for j, n in enumerate(names):
        same = f"{agree[j] / moving[j]:.0%} of {int(moving[j])}" if moving[j] else "-"
        print(f"{n:18} {err[j]:7.3f} {base[j]:9.3f} {same:>26}")


if __name__ == "__main__":
    main()
