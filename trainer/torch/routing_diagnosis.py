#!/usr/bin/env python3
"""Why does routing collapse? Measures a checkpoint's routing on training samples.

For a random set of training samples (teacher-forced: the demonstrations' own observations,
a random diffusion step and noise per sample, as in training) it reports per layer:
  - the expert usage f_e and mean probability P_e of the context tokens and of the action
    chunk's row separately (docs/model.md §10 averages L_lb over both together);
  - the action chunk's routed sets: how many distinct, their entropy, and the normalised
    mutual information with the annotated skill and with the skill's verb;
  - the chunk row's router logits: the spread across samples against the gap between experts
    (a router whose chunk logits barely move routes every chunk alike);
  - the router input's norm: h_skill (the chunk row) against the context tokens;
  - the gradient each loss term sends to the router (norm), to the chunk row h_skill and to
    the observation encoder the denoiser and the skill predictor share;
and, for the skill predictor, the share of samples whose z_hat is nearest to its own label,
and where InterCL's positive weight goes: the share on samples of the anchor's own label
(d_ii = 0, so the rest falls on other labels the text encoder places near it).

    python3 trainer/torch/routing_diagnosis.py --model ckpt.safetensors --data DIR \
        --annotations DIR/annotations.json --samples 1024 --out diag.json
"""

import argparse
import json
import math
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from smodp_torch import checkpoint, data, diffusion, losses  # noqa: E402
from smodp_torch.model import unit  # noqa: E402

VERBS = ("approach", "pick up", "move", "place")


def verb_of(label):
    low = label.lower()
    for v in VERBS:
        if low.startswith(v):
            return v
    return low.split(" ")[0] if low else "?"


def entropy(counts):
    p = np.asarray(counts, dtype=np.float64)
    p = p[p > 0] / p.sum()
    return float(-(p * np.log(p)).sum())


def nmi(a, b):
    """Normalised mutual information I(a;b) / sqrt(H(a) H(b)) of two label sequences."""
    a, b = np.asarray(a), np.asarray(b)
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    joint = np.zeros((ai.max() + 1, bi.max() + 1))
    np.add.at(joint, (ai, bi), 1)
    ha, hb = entropy(joint.sum(1)), entropy(joint.sum(0))
    mi = ha + hb - entropy(joint.ravel())
    return float(mi / math.sqrt(ha * hb)) if ha > 0 and hb > 0 else 0.0


def load_batch(ds, ids):
    items = [ds[int(i)] for i in ids]
    return {k: torch.from_numpy(np.stack([it[k] for it in items])) for k in items[0]}


def grad_norm(gs):
    gs = [x for x in gs if x is not None]
    return float(torch.sqrt(sum((x ** 2).sum() for x in gs))) if gs else 0.0


def term_grads(model, cfg, out, eps, skill, w, h_skill):
    """Norm of each loss term's gradient on the routers' parameters, on h_skill and on the
    observation encoder (vision and context tokens), which the denoiser and the skill
    predictor share. w: the batch's contrastive weights."""
    router_params = [p for layer in model.layers for p in layer.router.parameters()]
    trunk_params = list(model.vision.parameters()) + list(model.ctx.parameters())
    nr = len(router_params)
    terms = {
        "diff": ((out["eps_hat"] - eps) ** 2).mean(),
        "lb": cfg.lambda_lb * losses.load_balance(cfg, out["probs"], out["kept"]),
        "inter": cfg.lambda_inter * losses.inter_cl(out["z_hat"], skill, w,
                                                    cfg.contrastive_temperature),
        "intra": cfg.lambda_intra * losses.intra_cl(cfg, out["logits"], w),
    }
    res = {}
    for name, v in terms.items():
        g = torch.autograd.grad(v, router_params + [h_skill] + trunk_params,
                                retain_graph=True, allow_unused=True)
        res[name] = {"value": float(v),
                     "router_grad_norm": grad_norm(g[:nr]),
                     "h_skill_grad_norm": float(g[nr].norm()) if g[nr] is not None else 0.0,
                     "encoder_grad_norm": grad_norm(g[nr + 1:])}
    return res


def mean_or_none(xs):
    return float(np.mean(xs)) if xs else None


def own_label_share(w, y, verbs):
    """Of InterCL's positive weight w [B, B]: the share on samples of the anchor's own label
    (y: label index per sample), the share on other labels of the same verb (verbs: verb per
    label index), and the share of anchors with none of their label among their positives.
    With d_ii = 0 the rest goes to other labels the text encoder places near the anchor's."""
    w = w.numpy()
    same = y[:, None] == y[None, :]
    v = np.asarray([verbs[i] for i in y])
    same_verb = (v[:, None] == v[None, :]) & ~same
    s = w.sum(1)
    rows = s > 0
    own = (w * same).sum(1)[rows] / s[rows]
    verb = (w * same_verb).sum(1)[rows] / s[rows]
    return float(own.mean()), float(verb.mean()), float((own == 0).mean())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True, help="float32 checkpoint (.safetensors)")
    ap.add_argument("--data", nargs="+", required=True, help="HDF5 files or directories")
    ap.add_argument("--annotations", required=True)
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--batch", type=int, default=32, help="batch for the loss gradients")
    ap.add_argument("--control-hz", type=float, default=None,
                    help="control frequency of the annotations (default: the layout's, LIBERO 20 Hz, "
                         "ALOHA 50 Hz)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="write the measures as JSON here")
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)
    model, _ = checkpoint.load_model(args.model)
    cfg = model.cfg
    if not cfg.has_moe:
        raise SystemExit("routing_diagnosis: the checkpoint has no router (routing: dense)")
    with open(args.annotations) as f:
        ann = json.load(f)
    index = data.Index(cfg, data.data_files(args.data), ann, args.control_hz)
    ds = data.StreamDataset(index)
    rng = np.random.default_rng(args.seed)
    ids = rng.choice(len(index), size=min(args.samples, len(index)), replace=False)
    labels = [index.labels[index.step_skill[i]] for i in ids]
    label_verbs = [verb_of(x) for x in index.labels]
    stats = {k: np.asarray(getattr(model.norm, k).detach()) for k in
             ("action_min", "action_max")}
    ab = torch.from_numpy(diffusion.alphas_cumprod(cfg)).float()
    Tc, H, E, k = cfg.context_tokens, cfg.horizon, cfg.n_experts, cfg.top_k

    sets = [[] for _ in range(cfg.n_layers)]
    acc = {"f_ctx": np.zeros((cfg.n_layers, E)), "f_chunk": np.zeros((cfg.n_layers, E)),
           "p_ctx": np.zeros((cfg.n_layers, E)), "p_chunk": np.zeros((cfg.n_layers, E)),
           "logit_chunk": [[] for _ in range(cfg.n_layers)],
           "norm_ctx": np.zeros(cfg.n_layers), "norm_h_skill": 0.0, "n": 0,
           "own_label": [], "same_verb": [], "no_own_label": []}
    z_correct = 0
    table = torch.from_numpy(index.skills).float()
    grads = []
    for start in range(0, len(ids), args.batch):
        chunk_ids = ids[start:start + args.batch]
        b = load_batch(ds, chunk_ids)
        B = len(chunk_ids)
        eps = torch.randn(B, H, cfg.action_dim)
        t = torch.randint(0, cfg.train_steps, (B,))
        x0 = data.normalize_actions(b["actions"], stats)
        a = ab[t]
        x_t = a.sqrt()[:, None, None] * x0 + (1 - a).sqrt()[:, None, None] * eps
        # model.forward itself; hooks keep the chunk row h_skill (for its gradient) and each
        # router's input rows (for their norms).
        seen = {"router_in": []}
        hooks = [model.cond.z.register_forward_hook(lambda m, i, o: seen.__setitem__("h", o))]
        for layer in model.layers:
            hooks.append(layer.router.register_forward_hook(
                lambda m, i, o: seen["router_in"].append(i[0])))
        try:
            out = model(b["images"].float(), b["proprio"], b["goal"], x_t, t)
        finally:
            for h in hooks:
                h.remove()
        z_hat, h_skill = out["z_hat"], seen["h"]
        h_skill.retain_grad()
        accumulate(cfg, out, seen["router_in"][0::2], acc)
        pred = (unit(z_hat.detach()) @ table.T).argmax(1).numpy()
        truth = index.step_skill[chunk_ids]
        z_correct += int((pred == truth).sum())
        acc["norm_h_skill"] += float(h_skill.detach().norm(dim=1).sum())
        acc["n"] += B
        for l, kept in enumerate(out["kept"]):
            kc = kept[:, Tc].numpy()  # the chunk row (broadcast to every action token)
            sets[l].extend(tuple(np.flatnonzero(r)) for r in kc)
        if B == args.batch:
            w = losses.contrast_weights(b["skill"].float(), cfg.keep_ratio)
            own, verb, none = own_label_share(w, truth, label_verbs)
            acc["own_label"].append(own)
            acc["same_verb"].append(verb)
            acc["no_own_label"].append(none)
            if len(grads) < 8:
                grads.append(term_grads(model, cfg, out, eps, b["skill"].float(), w, h_skill))
    n = acc["n"]
    verbs = [verb_of(s) for s in labels]
    report = {"model": args.model, "samples": n, "skills": len(index.labels),
              "skill_predictor_accuracy": z_correct / n,
              "chance": 1.0 / len(index.labels),
              "h_skill_norm": acc["norm_h_skill"] / n,
              "inter_cl_positive_weight_on_own_label": mean_or_none(acc["own_label"]),
              "inter_cl_positive_weight_on_other_labels_of_the_verb":
                  mean_or_none(acc["same_verb"]),
              "inter_cl_anchors_without_own_label_positive": mean_or_none(acc["no_own_label"]),
              "layers": []}
    for l in range(cfg.n_layers):
        s = [",".join(map(str, x)) for x in sets[l]]
        uniq, counts = np.unique(s, return_counts=True)
        lg = np.concatenate(acc["logit_chunk"][l])  # [n, E]
        mean = lg.mean(0)
        report["layers"].append({
            "layer": l,
            "f_ctx": (acc["f_ctx"][l] / (n * Tc * k)).round(4).tolist(),
            "f_chunk": (acc["f_chunk"][l] / (n * k)).round(4).tolist(),
            "p_ctx": (acc["p_ctx"][l] / (n * Tc)).round(4).tolist(),
            "p_chunk": (acc["p_chunk"][l] / n).round(4).tolist(),
            "chunk_sets": {u: int(c) for u, c in zip(uniq, counts)},
            "chunk_set_entropy_bits": entropy(counts) / math.log(2),
            "nmi_skill": nmi(labels, s), "nmi_verb": nmi(verbs, s),
            "chunk_logit_mean": mean.round(3).tolist(),
            "chunk_logit_std_across_samples": lg.std(0).round(3).tolist(),
            "chunk_logit_gap_top2_to_rest": float(np.sort(mean)[-2] - np.sort(mean)[-3]),
            "context_token_norm": acc["norm_ctx"][l] / (n * Tc),
        })
    report["loss_term_gradients"] = {
        name: {m: float(np.median([g[name][m] for g in grads])) for m in grads[0][name]}
        for name in grads[0]} if grads else {}
    text = json.dumps(report, indent=1)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0


def accumulate(cfg, out, ctx_rows, acc):
    """Adds one batch's expert shares, chunk logits and context-row norms to acc. ctx_rows[l]
    is layer l's router input for the context tokens [B, T_ctx, D]."""
    Tc = cfg.context_tokens
    with torch.no_grad():
        for l, (psi, p, kept) in enumerate(zip(out["logits"], out["probs"], out["kept"])):
            acc["f_ctx"][l] += kept[:, :Tc].float().sum((0, 1)).numpy()
            acc["f_chunk"][l] += kept[:, Tc].float().sum(0).numpy()
            acc["p_ctx"][l] += p[:, :Tc].sum((0, 1)).numpy()
            acc["p_chunk"][l] += p[:, Tc].sum(0).numpy()
            acc["logit_chunk"][l].append(psi[:, Tc].numpy().copy())
            acc["norm_ctx"][l] += float(ctx_rows[l].norm(dim=2).sum())


if __name__ == "__main__":
    sys.exit(main())
