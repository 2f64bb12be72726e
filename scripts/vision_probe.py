#!/usr/bin/env python3
"""Can the policy's vision encoder read the initial state from the cameras when asked directly?

Trains the config's vision encoder (docs/model.md §2, the PyTorch reference's modules, fresh
weights) with a linear head on the tokens to regress the demonstrations' joint targets
--ahead steps after each of the first --starts steps of every ALOHA-layout episode, where
every episode shares one rest pose and only the images tell them apart. Reports the
held-out R^2 per joint (every fifth episode is held out). A high R^2 means the encoder and
the data carry the information, so a policy that ignores its cameras does so because of
its training signal, not its eyes.

With --checkpoint the encoder starts from a trained policy's weights instead, and the script
first prints how much that encoder's vision tokens differ between the episodes (std over
episodes relative to the tokens' mean norm, per camera): a policy cannot act on what its
tokens do not carry.

With --places the encoder is not trained: its tokens (of --checkpoint's policy, or of a fresh
one) are fitted by ridge regression, in closed form, to where each of the red, green and blue
cubes stands at the first step (its place in the row, -1, 0 or +1, from the centroid of its
colour in cam_high), and the held-out R^2 per cube is printed. No instruction is involved: it
says whether the tokens a policy reads tell the cubes apart.

With --save the probed encoder is written back into the whole policy (the --checkpoint's, or
a fresh one of --config with `smodp init`'s weights) as a checkpoint that
`smodp train --init-from` starts from: the encoder arrives already reading the place, and
`--freeze vision` keeps it so while the rest learns to use it.

    scripts/vision_probe.py --data out/bi2/data --config models/configs/aloha_edge.json
    scripts/vision_probe.py --data out/bi2/data --checkpoint out/bi2/train/model.safetensors
    scripts/vision_probe.py --data out/bi2/data --config cfg.json --save init.safetensors
    scripts/vision_probe.py --data out/hand_overs --checkpoint run/model.safetensors --places
"""
import argparse
import glob
import os
import sys
import time

import h5py
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "trainer",
                                "torch"))
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

from open_loop import ALOHA_NAMES as NAMES, ALOHA_VIEWS as VIEWS  # noqa: E402
from smodp_torch import checkpoint, config, model  # noqa: E402


def start_images(f, starts):
    """The episode's first `starts` observations, the views stacked in the policy's order."""
    return [np.stack([f["observations/images/" + v][t] for v in VIEWS]) for t in range(starts)]


def check_fits(images, cfg):
    if images.shape[1] != cfg.n_views or images.shape[2] != cfg.image_size:
        sys.exit(f"the episodes' {images.shape[1]} views of {images.shape[2]} px do not fit "
                 f"the config's {cfg.n_views} of {cfg.image_size}")


def set_image_stats(m, x):
    """A fresh policy's image normalisation, from these images (as `--stats data` would)."""
    m.norm.image_mean.copy_(x.mean((0, 1, 2, 3)) / 255.0)
    m.norm.image_std.copy_(x.std((0, 1, 2, 3)) / 255.0)


def load(data, starts, ahead):
    images, targets, episode = [], [], []
    files = sorted(glob.glob(os.path.join(data, "*", "*.hdf5")))
    if not files:
        sys.exit(f"no */*.hdf5 episodes in {data}")
    for i, fn in enumerate(files):
        with h5py.File(fn, "r") as f:
            act = f["action"][:]
            images += start_images(f, starts)
            targets += [act[min(t + ahead, len(act) - 1)] for t in range(starts)]
            episode += [i] * starts
        print(f"\rloading {i + 1}/{len(files)} episodes", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return np.array(images), np.array(targets, dtype=np.float32), np.array(episode)


CUBES = ("red", "green", "blue")


def cube_places(top):
    """Each cube's place in the row of three (-1, 0, +1) from its colour's centroid in cam_high."""
    r, g, b = (top[..., c].astype(int) for c in range(3))
    masks = {"red": (r > g + 60) & (r > b + 60), "green": (g > r + 60) & (g > b + 60),
             "blue": (b > r + 60) & (b > g + 60)}
    rows = {}
    for c, m in masks.items():
        if not m.any():
            return None
        rows[c] = np.nonzero(m)[0].mean()
    order = sorted(CUBES, key=lambda c: rows[c])
    return [order.index(c) - 1.0 for c in CUBES]


def place_targets(data, starts):
    """Images of the first `starts` steps and each cube's place, for the three-cube episodes."""
    images, targets, episode = [], [], []
    for i, fn in enumerate(sorted(glob.glob(os.path.join(data, "*", "*.hdf5")))):
        with h5py.File(fn, "r") as f:
            places = cube_places(f["observations/images/cam_high"][0])
            if places is None:
                continue  # not a scene of three cubes
            images += start_images(f, starts)
            targets += [places] * starts
            episode += [i] * starts
    if not images:
        sys.exit(f"no episode of {data} shows the red, green and blue cubes in cam_high")
    return np.array(images), np.array(targets, dtype=np.float64), np.array(episode)


def probe_places(m, data, starts, ridge, fresh):
    images, y, episode = place_targets(data, starts)
    check_fits(images, m.cfg)
    x = torch.from_numpy(images).float()
    if fresh:
        set_image_stats(m, x)
    with torch.no_grad():
        tok = torch.cat([m.encode_images(x[i:i + 64]).flatten(1) for i in range(0, len(x), 64)])
    z = tok.double().numpy()
    test = episode % 5 == 0
    mu, sd = z[~test].mean(0), z[~test].std(0) + 1e-8
    z = (z - mu) / sd
    a, b = z[~test], z[test]
    ym = y[~test].mean(0)
    w = np.linalg.solve(a.T @ a + ridge * np.eye(a.shape[1]), a.T @ (y[~test] - ym))
    p = b @ w + ym
    n_ep = len(np.unique(episode))
    print(f"{n_ep} episodes ({int(test.sum())} held-out observations), {z.shape[1]} token values, "
          f"ridge {ridge}")
    print(f"{'cube':6} {'held-out R^2':>13}")
    for j, c in enumerate(CUBES):
        r2 = 1 - ((p[:, j] - y[test, j]) ** 2).mean() / y[test, j].var()
        print(f"{c:6} {r2:13.2f}")


def token_spread(m, x, episode, cfg):
    """Per camera: std over episodes of its step-0 vision tokens / their mean norm."""
    first = np.unique(episode, return_index=True)[1]
    with torch.no_grad():
        tok = torch.cat([m.encode_images(x[first[i:i + 64]]) for i in range(0, len(first), 64)])
    g2 = cfg.tokens_per_view * cfg.n_frames
    print("vision tokens at step 0, std over episodes / mean norm, per camera:")
    for v, name in enumerate(VIEWS):
        t = tok[:, v * g2:(v + 1) * g2]
        print(f"  {name:16} {float(t.std(0).norm(dim=-1).mean() / t.mean(0).norm(dim=-1).mean()):.3f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="folder of per-task folders of episode_*.hdf5")
    ap.add_argument("--config", default="aloha_edge", help="built-in config name or JSON file")
    ap.add_argument("--checkpoint", help="start from this policy's encoder (and its config)")
    ap.add_argument("--starts", type=int, default=4, help="first N steps of each episode")
    ap.add_argument("--ahead", type=int, default=15, help="target this many steps ahead")
    ap.add_argument("--iterations", type=int, default=1000,
                    help="probe training iterations (0 with --checkpoint: the token spread only)")
    ap.add_argument("--head", choices=["tokens", "pooled"], default="tokens",
                    help="tokens: a linear map of all tokens side by side; pooled: one linear "
                         "map shared by every token, averaged over them (what an attention row "
                         "with even weights and one value projection can read)")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save", help="write the policy with the probed encoder to this checkpoint")
    ap.add_argument("--init-seed", type=int, default=0,
                    help="without --checkpoint: the seed of the fresh policy's weights")
    ap.add_argument("--init", choices=["smodp", "torch"], default="smodp",
                    help="without --checkpoint: start from smodp init's weights (what --save "
                         "should hand to smodp train) or from the PyTorch modules' default "
                         "initialisation (how the probe tables in docs/results.md before "
                         "'Predicting v' were made)")
    ap.add_argument("--places", action="store_true",
                    help="fit each cube's place in the row to the tokens (ridge regression, "
                         "no training of the encoder) and report the held-out R^2 per cube")
    ap.add_argument("--ridge", type=float, default=10.0, help="--places: the ridge penalty")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    if a.checkpoint:
        m, _ = checkpoint.load_model(a.checkpoint)
        cfg = m.cfg
    else:
        cfg = config.load(a.config)
        m = model.SMoDP(cfg)
        if a.init == "smodp":
            m.load_tensors({k: torch.from_numpy(v) for k, v in
                            checkpoint.init_tensors(cfg, a.init_seed).items()})
    if a.places:
        probe_places(m, a.data, a.starts, a.ridge, not a.checkpoint)
        return
    images, y, episode = load(a.data, a.starts, a.ahead)
    check_fits(images, cfg)
    std = y.std(0)
    y = torch.from_numpy((y - y.mean(0)) / np.maximum(std, 1e-3))
    x = torch.from_numpy(images).float()
    if a.checkpoint:
        token_spread(m, x, episode, cfg)
        if a.iterations == 0:
            return
    else:
        set_image_stats(m, x)
    pooled = a.head == "pooled"
    head = torch.nn.Linear(cfg.d_model if pooled else cfg.vision_tokens * cfg.d_model, y.shape[1])
    params = list(m.vision.parameters()) + list(head.parameters())
    opt = torch.optim.AdamW(params, 3e-4)
    test = episode % 5 == 0
    train_idx, test_idx = np.where(~test)[0], np.where(test)[0]

    def predict(idx):
        tokens = m.encode_images(x[idx])
        return head(tokens.mean(1)) if pooled else head(tokens.flatten(1))

    t0 = time.time()
    for it in range(1, a.iterations + 1):
        idx = rng.choice(train_idx, a.batch)
        loss = F.mse_loss(predict(idx), y[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        if it % 100 == 0:
            print(f"\riteration {it}/{a.iterations} loss {loss.item():.3f} "
                  f"{time.time() - t0:.0f} s", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    with torch.no_grad():
        p = torch.cat([predict(test_idx[i:i + 64]) for i in range(0, len(test_idx), 64)])
    yt = y[test_idx]
    print(f"{len(train_idx)} training and {len(test_idx)} held-out observations (steps 0-"
          f"{a.starts - 1}), targets {a.ahead} steps ahead, {a.iterations} iterations")
    print(f"{'joint':18} {'target std':>10} {'held-out R^2':>13}")
    for j, n in enumerate(NAMES):
        if std[j] < 1e-3:
            print(f"{n:18} {std[j]:10.3f} {'-':>13}")
            continue
        r2 = 1 - float(((p[:, j] - yt[:, j]) ** 2).mean() / yt[:, j].var())
        print(f"{n:18} {std[j]:10.3f} {r2:13.2f}")
    if a.save:
        checkpoint.save_model(m, a.save)
        print(f"wrote {a.save} (the policy with this encoder; smodp train --init-from)")


if __name__ == "__main__":
    main()
