#!/usr/bin/python3
"""Trains the PyTorch reference with DistributedDataParallel on LIBERO-layout HDF5 files and
exports a checkpoint (EMA weights, config in the metadata) that `smodp convert` accepts.

On a cluster:  torchrun --nproc_per_node 8 train_ddp.py --data libero_90/ --annotations a.json ...
  (env:// initialisation; NCCL on GPUs, gloo on CPUs)
Here:          train_ddp.py --spawn 2 --data demo.hdf5 ...
  (torch.multiprocessing.spawn, gloo over tcp://127.0.0.1:PORT; Debian's torchrun 1.13 fails
   at launch on this kind of machine)

Data: data/demo_i/obs/{agentview_rgb, eye_in_hand_rgb, joint_states, gripper_states},
data/demo_i/actions, problem_info JSON (attribute of data/, or a dataset) with
language_instruction. Annotations: {"<file stem>/demo_<i>": {"task_skill_count": n,
"skill_details": [{"skill_number", "temporal_boundary": [start_s, end_s], "description"}]}}
at --control-hz (20). Goals and skills use the built-in lexical encoder.
"""

import argparse
import glob
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.distributed as dist  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from torch.nn.parallel import DistributedDataParallel as DDP  # noqa: E402

from smodp_torch import checkpoint, config, diffusion, losses, model as model_mod, text  # noqa: E402

VIEWS = ("agentview_rgb", "eye_in_hand_rgb")


# ---- data --------------------------------------------------------------------------------

def data_files(paths):
    out = []
    for p in paths:
        if os.path.isdir(p):
            out += sorted(glob.glob(os.path.join(p, "*.hdf5")) + glob.glob(os.path.join(p, "*.h5")))
        else:
            out.append(p)
    if not out:
        raise SystemExit("train_ddp: no HDF5 files given")
    return out


def instruction(f):
    raw = f["data"].attrs.get("problem_info")
    if raw is None and "problem_info" in f:
        raw = f["problem_info"][()]
    if raw is None:
        return ""
    if isinstance(raw, bytes):
        raw = raw.decode()
    try:
        return json.loads(raw).get("language_instruction", "")
    except (ValueError, AttributeError):
        return ""


def skill_at(ann, t_seconds, fallback):
    if not ann:
        return fallback
    best = None
    for s in ann.get("skill_details", []):
        a, b = s["temporal_boundary"]
        if a <= t_seconds <= b:
            return s["description"]
        d = min(abs(t_seconds - a), abs(t_seconds - b))
        if best is None or d < best[0]:
            best = (d, s["description"])
    return best[1] if best else fallback


class Demos:
    """Every demo in memory (images resized to the model's resolution), one sample per step."""

    def __init__(self, cfg, files, annotations, hz):
        import h5py
        self.cfg = cfg
        self.demos = []  # dicts: images [N, T, S, S, 3] uint8, proprio, actions, goal, skills
        self.index = []  # (demo, t)
        for path in files:
            stem = os.path.splitext(os.path.basename(path))[0]
            with h5py.File(path, "r") as f:
                instr = instruction(f)
                goal = text.lexical_embedding(instr or stem, cfg.text_dim)
                names = sorted(f["data"].keys(), key=lambda k: int(k.split("_")[-1]))
                for name in names:
                    g = f["data"][name]
                    views = []
                    for v in VIEWS[:cfg.n_views]:
                        im = torch.from_numpy(np.asarray(g["obs"][v]))  # [T, h, w, 3]
                        if im.shape[1] != cfg.image_size or im.shape[2] != cfg.image_size:
                            im = F.interpolate(im.permute(0, 3, 1, 2).float(),
                                               size=(cfg.image_size, cfg.image_size),
                                               mode="bilinear", align_corners=False)
                            im = im.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1)
                        views.append(im.numpy())
                    if len(views) < cfg.n_views:
                        raise SystemExit(f"{path}:{name}: the config needs {cfg.n_views} views")
                    proprio = np.concatenate([np.asarray(g["obs"]["joint_states"]),
                                              np.asarray(g["obs"]["gripper_states"])], 1)
                    if proprio.shape[1] != cfg.proprio_dim:
                        raise SystemExit(f"{path}:{name}: proprio has {proprio.shape[1]} values "
                                         f"(joint + gripper), the config needs {cfg.proprio_dim}")
                    actions = np.asarray(g["actions"], dtype=np.float32)
                    if actions.shape[1] != cfg.action_dim:
                        raise SystemExit(f"{path}:{name}: actions have {actions.shape[1]} dims, "
                                         f"the config needs {cfg.action_dim}")
                    ann = annotations.get(f"{stem}/{name}")
                    T = actions.shape[0]
                    labels = [skill_at(ann, t / hz, instr) for t in range(T)]
                    table = {s: text.lexical_embedding(s, cfg.text_dim) for s in set(labels)}
                    d = len(self.demos)
                    self.demos.append({"images": np.stack(views), "proprio": proprio.astype(np.float32),
                                       "actions": actions, "goal": goal,
                                       "skills": np.stack([table[s] for s in labels])})
                    self.index += [(d, t) for t in range(T)]
        self._stats()

    def _stats(self):
        px = np.concatenate([d["images"][:, ::4].reshape(-1, 3) for d in self.demos]) / 255.0
        pr = np.concatenate([d["proprio"] for d in self.demos])
        ac = np.concatenate([d["actions"] for d in self.demos])
        self.stats = {"image_mean": px.mean(0), "image_std": np.maximum(px.std(0), 1e-3),
                      "proprio_mean": pr.mean(0),
                      "proprio_std": np.maximum(pr.std(0), model_mod.KPROPRIO_STD_FLOOR),
                      "action_min": ac.min(0), "action_max": ac.max(0)}

    def batch(self, idx, gen):
        cfg = self.cfg
        H, Nf = cfg.horizon, cfg.n_frames
        lo = torch.from_numpy(self.stats["action_min"]).float()
        hi = torch.from_numpy(self.stats["action_max"]).float()
        imgs, prop, goal, x0, skill = [], [], [], [], []
        for i in idx:
            d, t = self.index[i]
            demo = self.demos[d]
            T = demo["actions"].shape[0]
            frames = [max(t - (Nf - 1 - k), 0) for k in range(Nf)]  # oldest first
            imgs.append(demo["images"][:, frames].reshape(-1, cfg.image_size, cfg.image_size, 3))
            prop.append(demo["proprio"][t])
            goal.append(demo["goal"])
            steps = [min(t + k, T - 1) for k in range(H)]  # the last action repeats at the end
            x0.append(demo["actions"][steps])
            skill.append(demo["skills"][t])
        a = torch.from_numpy(np.stack(x0))
        rng = hi - lo
        x0n = torch.where(rng < model_mod.KMIN_ACTION_RANGE, a - 0.5 * (lo + hi),
                          2 * (a - lo) / torch.where(rng > 0, rng, torch.ones_like(rng)) - 1)
        B = len(idx)
        return {"images": torch.from_numpy(np.stack(imgs)).float(),
                "proprio": torch.from_numpy(np.stack(prop)),
                "goal": torch.from_numpy(np.stack(goal)), "x0": x0n,
                "eps": torch.randn(B, H, cfg.action_dim, generator=gen),
                "t": torch.randint(0, cfg.train_steps, (B,), generator=gen),
                "skill": torch.from_numpy(np.stack(skill))}


# ---- training -----------------------------------------------------------------------------

def lr_at(step, args):
    if step < args.warmup:
        return (step + 1) / args.warmup
    p = (step - args.warmup) / max(1, args.steps - args.warmup)
    return args.min_lr_ratio + (1 - args.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * p))


def worker(rank, world, args):
    if args.spawn:
        dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{args.port}",
                                rank=rank, world_size=world)
    else:
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo",
                                init_method="env://")
        rank, world = dist.get_rank(), dist.get_world_size()
    cuda = torch.cuda.is_available() and not args.cpu
    local = int(os.environ.get("LOCAL_RANK", rank))
    device = torch.device(f"cuda:{local}" if cuda else "cpu")
    if cuda:
        torch.cuda.set_device(device)
    torch.set_num_threads(args.threads)

    cfg = config.load(args.config)
    annotations = {}
    if args.annotations:
        with open(args.annotations) as f:
            annotations = json.load(f)
    data = Demos(cfg, data_files(args.data), annotations, args.control_hz)

    m = model_mod.SMoDP(cfg)
    if args.init:
        m.load_tensors(checkpoint.read(args.init, cfg)[1])
    else:
        m.load_tensors({k: torch.from_numpy(v) for k, v in checkpoint.init_tensors(cfg, args.seed).items()})
    for k, v in data.stats.items():  # the statistics of this data set
        getattr(m.norm, k).copy_(torch.from_numpy(np.asarray(v, dtype=np.float32)))
    m.to(device)
    ddp = DDP(m, device_ids=[local] if cuda else None, find_unused_parameters=True)

    decay, no_decay = [], []
    for name, p in m.trainable():
        (decay if p.dim() >= 2 and "embed" not in name and ".pos" not in name else no_decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": args.weight_decay},
                             {"params": no_decay, "weight_decay": 0.0}], lr=args.lr,
                            betas=(0.9, 0.95))
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_at(s, args))
    ema = {n: p.detach().clone() for n, p in m.trainable()}
    gen = torch.Generator().manual_seed(args.seed * 1000 + rank)
    n = len(data.index)
    t0 = time.time()
    for step in range(args.steps):
        idx = torch.randint(0, n, (args.batch,), generator=gen).tolist()
        b = {k: v.to(device) for k, v in data.batch(idx, gen).items()}
        ab = torch.from_numpy(diffusion.alphas_cumprod(cfg)).to(device)[b["t"]]
        x_t = ab.sqrt().float()[:, None, None] * b["x0"] + (1 - ab).sqrt().float()[:, None, None] * b["eps"]
        out = ddp(b["images"], b["proprio"], b["goal"], x_t, b["t"])
        total, terms = losses.total_loss(cfg, out, b["eps"], b["skill"])
        opt.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(m.parameters(), args.clip)
        opt.step()
        sched.step()
        with torch.no_grad():
            decay_ema = min(args.ema, (1 + step) / (10 + step))
            for name, p in m.trainable():
                ema[name].mul_(decay_ema).add_(p.detach(), alpha=1 - decay_ema)
        if rank == 0 and (step % args.log_every == 0 or step == args.steps - 1):
            t = {k: round(float(v), 5) for k, v in terms.items()}
            print(json.dumps({"step": step, "loss": round(float(total), 5), **t,
                              "lr": sched.get_last_lr()[0], "s": round(time.time() - t0, 2)}),
                  flush=True)
    if rank == 0:
        export = model_mod.SMoDP(cfg)
        export.load_state_dict(m.state_dict())
        with torch.no_grad():
            params = dict(export.named_parameters())
            for name, v in ema.items():
                params[name].copy_(v.cpu())
        checkpoint.save_model(export.cpu().float(), args.out, {
            "smodp.trainer": "torch-ddp", "smodp.steps": str(args.steps),
            "smodp.world_size": str(world), "smodp.weights": f"ema {args.ema}"})
        print(f"train_ddp: wrote {args.out}", flush=True)
    dist.barrier()
    dist.destroy_process_group()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", nargs="+", required=True, help="HDF5 files or directories")
    ap.add_argument("--annotations", help="skill annotations JSON")
    ap.add_argument("--config", default="tiny")
    ap.add_argument("--init", help="start from this checkpoint (fine-tuning)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=64, help="per process")
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--min-lr-ratio", type=float, default=0.1)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--weight-decay", type=float, default=0.05)
    ap.add_argument("--clip", type=float, default=1.0)
    ap.add_argument("--ema", type=float, default=0.999)
    ap.add_argument("--control-hz", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="CPU threads per process")
    ap.add_argument("--log-every", type=int, default=50)
    ap.add_argument("--cpu", action="store_true", help="ignore GPUs")
    ap.add_argument("--spawn", type=int, default=0, help="start N local processes (gloo)")
    ap.add_argument("--port", type=int, default=29531)
    args = ap.parse_args(argv)
    args.warmup = max(1, min(args.warmup, args.steps))
    if args.spawn:
        torch.multiprocessing.spawn(worker, args=(args.spawn, args), nprocs=args.spawn, join=True)
    else:
        worker(0, 1, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
