#!/usr/bin/python3
"""Trains the PyTorch reference with DistributedDataParallel on LIBERO-layout HDF5 files and
exports a checkpoint (EMA weights, config in the metadata) that `smodp convert` accepts.

On a cluster:  torchrun --nproc_per_node 8 train_ddp.py --data libero_90/ --annotations a.json ...
  (env:// initialisation; NCCL on GPUs, gloo on CPUs)
Here:          train_ddp.py --spawn 2 --data demo.hdf5 ...
  (torch.multiprocessing.spawn, gloo over tcp://127.0.0.1:PORT; Debian's torchrun 1.13 fails
   at launch on this kind of machine)

Data, per file in LIBERO's layout: data/demo_i/obs/{agentview_rgb, eye_in_hand_rgb,
joint_states, gripper_states}, data/demo_i/actions, problem_info JSON (attribute of data/, or
a dataset) with language_instruction; or one episode in ALOHA's layout:
/observations/{qpos, images/cam_high, cam_low, cam_left_wrist, cam_right_wrist}, /action and a
language_instruction attribute on the root, read as demo_0. Annotations: {"<file
stem>/demo_<i>": {"task_skill_count": n, "skill_details": [{"skill_number",
"temporal_boundary": [start_s, end_s], "description"}]}} at --control-hz (default the
layout's: 20 for LIBERO, 50 for ALOHA). Goals and skills use the built-in lexical encoder.

--data-mode stream (default) reads samples from the files in DataLoader workers, so a rank's
memory does not grow with the data; --data-mode memory loads every frame into every rank
first (the same batches, for small data and as the reference).
"""

import argparse
import contextlib
import json
import math
import os
import resource
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.distributed as dist  # noqa: E402
from torch.nn.parallel import DistributedDataParallel as DDP  # noqa: E402

from smodp_torch import checkpoint, config, data, diffusion, losses, model as model_mod  # noqa: E402


def lr_at(step, args):
    if step < args.warmup:
        return (step + 1) / args.warmup
    p = (step - args.warmup) / max(1, args.steps - args.warmup)
    return args.min_lr_ratio + (1 - args.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * p))


def use_bf16(args, device):
    if args.precision == "fp32":
        return False
    if args.precision == "bf16":
        return True
    # auto: bf16 only where the GPU computes it natively; CPUs train in float32.
    return device.type == "cuda" and torch.cuda.is_bf16_supported()


def as_float(out):
    """The forward's outputs in float32, so the losses (softmaxes over batch similarities,
    squared errors) are not computed in bf16."""
    def f(x):
        return x.float() if torch.is_tensor(x) and x.is_floating_point() else x
    return {k: [f(x) for x in v] if isinstance(v, list) else f(v) for k, v in out.items()}


def state_path(args):
    return args.state or args.out + ".state.pt"


def save_state(path, step, m, opt, sched, ema, args, world):
    """Written by rank 0 only: weights, moments and EMA are identical on every rank, and
    nothing in it depends on the world size (the sampler's state is the step)."""
    tmp = f"{path}.{os.getpid()}.tmp"
    torch.save({"step": step, "model": m.state_dict(), "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(), "ema": {k: v.cpu() for k, v in ema.items()},
                "seed": args.seed, "micro_batch_global": args.batch * world,
                "accum": args.accum, "world": world, "config": args.config}, tmp)
    os.replace(tmp, path)


def rss_mb(who=resource.RUSAGE_SELF):
    return round(resource.getrusage(who).ru_maxrss / 1024, 1)  # ru_maxrss is in KiB


def worker(rank, world, args):
    if args.spawn:
        dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{args.port}",
                                rank=rank, world_size=world)
    else:
        dist.init_process_group("nccl" if torch.cuda.is_available() and not args.cpu else "gloo",
                                init_method="env://")
        rank, world = dist.get_rank(), dist.get_world_size()
    cuda = torch.cuda.is_available() and not args.cpu
    local = int(os.environ.get("LOCAL_RANK", rank))
    device = torch.device(f"cuda:{local}" if cuda else "cpu")
    if cuda:
        torch.cuda.set_device(device)
    torch.set_num_threads(args.threads)
    bf16 = use_bf16(args, device)

    def log(msg):
        if rank == 0:
            print(f"train_ddp: {msg}", flush=True)

    cfg = config.load(args.config)
    annotations = {}
    if args.annotations:
        with open(args.annotations) as f:
            annotations = json.load(f)
    files = data.data_files(args.data)
    try:
        # Rank 0 scans and writes the caches; the others then read them instead of
        # scanning the same files at the same time.
        if rank == 0:
            index = data.Index(cfg, files, annotations, args.control_hz, log)
        dist.barrier()
        if rank != 0:
            index = data.Index(cfg, files, annotations, args.control_hz)
    except data.DataError as e:
        raise SystemExit(f"train_ddp: {e}") from None
    log(f"{len(index)} samples in {len(index.demos)} demos of {len(files)} files")

    state = None
    if args.resume and os.path.exists(state_path(args)):
        state = torch.load(state_path(args), map_location="cpu")
        if state["seed"] != args.seed:
            raise SystemExit(f"train_ddp: {state_path(args)} was trained with --seed "
                             f"{state['seed']}, not {args.seed}")
        if state["micro_batch_global"] * state["accum"] != args.batch * world * args.accum:
            log("resuming with another global batch: the data order is not the one an "
                "uninterrupted run would have seen")
        log(f"resuming at step {state['step']} (saved by {state['world']} processes)")
    start = state["step"] if state else 0
    end = min(args.steps, args.until) if args.until else args.steps

    stats = index.stats
    if args.data_mode == "memory":
        ds, workers = data.MemoryDataset(index), 0
    else:
        ds, workers = data.StreamDataset(index), args.workers
    sampler = data.ShardedBatches(len(index), args.batch, world, rank, args.seed,
                                  start * args.accum, max(0, end - start) * args.accum)
    loader = torch.utils.data.DataLoader(
        ds, batch_sampler=sampler, num_workers=workers, pin_memory=cuda,
        prefetch_factor=args.prefetch if workers else 2)
    # Workers fork here, before the model and optimiser exist, so they carry no copy of them.
    batches = iter(loader)

    m = model_mod.SMoDP(cfg)
    if args.init:
        m.load_tensors(checkpoint.read(args.init, cfg)[1])
    else:
        m.load_tensors({k: torch.from_numpy(v) for k, v in checkpoint.init_tensors(cfg, args.seed).items()})
    for k, v in stats.items():  # the statistics of this data set
        getattr(m.norm, k).copy_(torch.from_numpy(np.asarray(v, dtype=np.float32)))
    if state:
        m.load_state_dict(state["model"])
        stats = {k: getattr(m.norm, k).numpy() for k in stats}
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
    if state:
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        for k, v in state["ema"].items():
            ema[k].copy_(v)
        del state
    ab_all = torch.from_numpy(diffusion.alphas_cumprod(cfg)).to(device)
    log(f"{args.data_mode} data, {workers} loader workers per process, "
        f"{'bf16 autocast' if bf16 else 'float32'} on {device.type}, global batch "
        f"{args.batch} x {args.accum} x {world}")

    t0 = time.time()
    t_log, wait_log, wait_all, steps_log = t0, 0.0, 0.0, 0
    for step in range(start, end):
        opt.zero_grad(set_to_none=True)
        sums = None
        for micro in range(args.accum):
            u = step * args.accum + micro
            tw = time.time()
            b = next(batches)
            dt = time.time() - tw
            wait_log += dt
            wait_all += dt
            eps, t = data.step_noise(cfg, args.seed, u, args.batch, world, rank)
            images = b["images"].to(device, non_blocking=True).float()
            x0 = data.normalize_actions(b["actions"], stats).to(device)
            eps, t = eps.to(device), t.to(device)
            ab = ab_all[t]
            x_t = ab.sqrt().float()[:, None, None] * x0 + (1 - ab).sqrt().float()[:, None, None] * eps
            # Gradients are all-reduced once per update, on its last micro-batch.
            sync = contextlib.nullcontext() if micro == args.accum - 1 else ddp.no_sync()
            with sync:
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                    out = ddp(images, b["proprio"].to(device), b["goal"].to(device), x_t, t)
                weight = losses.x0_weight(ab, args.x0_weight_cap)
                target = diffusion.prediction_target(cfg, x0, eps, ab)
                total, terms = losses.total_loss(cfg, as_float(out), target,
                                                 b["skill"].to(device), weight)
                (total / args.accum).backward()
            vals = {"loss": float(total), **{k: float(v) for k, v in terms.items()}}
            sums = vals if sums is None else {k: sums[k] + vals[k] for k in vals}
        torch.nn.utils.clip_grad_norm_(m.parameters(), args.clip)
        opt.step()
        sched.step()
        with torch.no_grad():
            decay_ema = min(args.ema, (1 + step) / (10 + step))
            for name, p in m.trainable():
                ema[name].mul_(decay_ema).add_(p.detach(), alpha=1 - decay_ema)
        steps_log += 1
        if rank == 0 and (step % args.log_every == 0 or step == args.steps - 1):
            now = time.time()
            rec = {"step": step, **{k: round(v / args.accum, 5) for k, v in sums.items()},
                   "lr": sched.get_last_lr()[0], "s": round(now - t0, 2),
                   "samples_per_s": round(steps_log * args.accum * args.batch * world
                                          / max(now - t_log, 1e-9), 1),
                   "data_wait": round(wait_log / max(now - t_log, 1e-9), 3)}
            print(json.dumps(rec), flush=True)
            t_log, wait_log, steps_log = now, 0.0, 0
        if args.save_every and (step + 1) % args.save_every == 0 and step + 1 < end:
            if rank == 0:
                save_state(state_path(args), step + 1, m, opt, sched, ema, args, world)
            dist.barrier()
    elapsed = time.time() - t0
    del batches  # joins the workers, so RUSAGE_CHILDREN covers them
    summary = {"rank": rank, "rss_peak_mb": rss_mb(),
               "worker_rss_peak_mb": rss_mb(resource.RUSAGE_CHILDREN) if workers else 0.0,
               "data_wait": round(wait_all / max(elapsed, 1e-9), 3),
               "samples_per_s": round(max(0, end - start) * args.accum * args.batch * world
                                      / max(elapsed, 1e-9), 1)}
    print(json.dumps({"summary": summary}), flush=True)
    if rank == 0:
        save_state(state_path(args), max(start, end), m, opt, sched, ema, args, world)
    if rank == 0 and end == args.steps:
        export = model_mod.SMoDP(cfg)
        export.load_state_dict(m.state_dict())
        with torch.no_grad():
            params = dict(export.named_parameters())
            for name, v in ema.items():
                params[name].copy_(v.cpu())
        checkpoint.save_model(export.cpu().float(), args.out, {
            "smodp.trainer": "torch-ddp", "smodp.steps": str(args.steps),
            "smodp.world_size": str(world), "smodp.weights": f"ema {args.ema}",
            "smodp.precision": "bf16-autocast" if bf16 else "float32"})
        print(f"train_ddp: wrote {args.out}", flush=True)
    dist.barrier()
    dist.destroy_process_group()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--data", nargs="+", required=True, help="HDF5 files or directories")
    ap.add_argument("--annotations", help="skill annotations JSON")
    ap.add_argument("--config", default="tiny")
    ap.add_argument("--init", help="start from this checkpoint (fine-tuning)")
    ap.add_argument("--out", required="--index-only" not in (argv or sys.argv))
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=64, help="per process and micro-batch")
    ap.add_argument("--accum", type=int, default=1,
                    help="micro-batches per update (effective batch = batch x accum x processes)")
    ap.add_argument("--data-mode", choices=("stream", "memory"), default="stream")
    ap.add_argument("--workers", type=int, default=2, help="DataLoader workers per process (stream)")
    ap.add_argument("--prefetch", type=int, default=2, help="batches each worker keeps ready")
    ap.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto",
                    help="auto: bf16 autocast on GPUs that support it, float32 otherwise")
    ap.add_argument("--save-every", type=int, default=0, help="training state every N steps")
    ap.add_argument("--state", help="training state file (default OUT.state.pt)")
    ap.add_argument("--resume", action="store_true", help="continue from the training state")
    ap.add_argument("--index-only", action="store_true",
                    help="build and validate the index and statistics caches, then exit")
    ap.add_argument("--until", type=int, default=0,
                    help="stop after this step with the state saved (a slice of the schedule, "
                         "for jobs with a time limit); no export until the last step")
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--min-lr-ratio", type=float, default=0.1)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--weight-decay", type=float, default=0.05)
    ap.add_argument("--clip", type=float, default=1.0)
    ap.add_argument("--x0-weight-cap", type=float, default=1.0,
                    help="weigh each sample's diffusion loss by (1-abar_t)/abar_t clamped to "
                         "[1, C], as smodp train --x0-weight-cap (1: the plain eps loss)")
    ap.add_argument("--ema", type=float, default=0.999)
    ap.add_argument("--control-hz", type=float, default=None,
                    help="control frequency of the annotations (default: the layout's, LIBERO 20 Hz, "
                         "ALOHA 50 Hz)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="CPU threads per process")
    ap.add_argument("--log-every", type=int, default=50)
    ap.add_argument("--cpu", action="store_true", help="ignore GPUs")
    ap.add_argument("--spawn", type=int, default=0, help="start N local processes (gloo)")
    ap.add_argument("--port", type=int, default=29531)
    args = ap.parse_args(argv)
    if args.accum < 1 or args.batch < 1 or args.steps < 1:
        ap.error("--steps, --batch and --accum must be positive")
    if not (args.x0_weight_cap >= 1 and math.isfinite(args.x0_weight_cap)):
        ap.error("--x0-weight-cap must be a finite number >= 1")
    args.warmup = max(1, min(args.warmup, args.steps))
    if args.index_only:
        # Builds the caches in one process (e.g. on a login node before the job), so the
        # ranks of the job start from them.
        annotations = {}
        if args.annotations:
            with open(args.annotations) as f:
                annotations = json.load(f)
        try:
            ix = data.Index(config.load(args.config), data.data_files(args.data), annotations,
                            args.control_hz, lambda m: print(f"train_ddp: {m}", flush=True))
        except data.DataError as e:
            raise SystemExit(f"train_ddp: {e}") from None
        print(json.dumps({"samples": len(ix), "demos": len(ix.demos), "files": len(ix.files),
                          "skills": len(ix.labels)}))
        return 0
    if args.spawn:
        torch.multiprocessing.spawn(worker, args=(args.spawn, args), nprocs=args.spawn, join=True)
    else:
        worker(0, 1, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
