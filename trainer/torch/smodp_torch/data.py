"""Training samples from HDF5 files in LIBERO's or ALOHA's layout (docs/data.md), in memory
or streamed from disk. The layout is told apart per file: LIBERO's data/demo_<i> groups, or
one ALOHA episode per file (/observations/{qpos, images/<camera>}, /action) in a folder per
task, keyed "<folder>/episode_<i>" as LIBERO's demos are "<file stem>/demo_<i>".

Both datasets share one `Index` (every (file, demo, step) of the data, as per-demo lengths
plus a per-step skill id) and return the same sample for the same global index, so a run
gives the same batches whichever one feeds it. `MemoryDataset` holds every frame in the
process (one machine, a few demos); `StreamDataset` opens the files lazily inside each
DataLoader worker and reads only the frames of the sample asked for, so its memory does not
depend on the size of the data.

The scan that builds the index also computes the normalisation statistics as mergeable
partial moments per file; both are cached beside each HDF5 file in `<file>.smodp-index.json`
and reused while the file's size and modification time are unchanged.
"""

import glob
import json
import os

import numpy as np
import torch
import torch.nn.functional as F

from . import model as model_mod, text

VIEWS = ("agentview_rgb", "eye_in_hand_rgb")
PROPRIO_KEYS = ("joint_states", "gripper_states")
ALOHA_VIEWS = ("cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist")
# Per layout: cameras, proprio keys, the actions dataset, where proprio and images live in a
# demo's group, and the control frequency when the caller gives none.
LAYOUTS = {
    "libero": {"views": VIEWS, "proprio": PROPRIO_KEYS, "actions": "actions", "obs": "obs",
               "images": "obs", "hz": 20.0},
    "aloha": {"views": ALOHA_VIEWS, "proprio": ("qpos",), "actions": "action",
              "obs": "observations", "images": "observations/images", "hz": 50.0},
}
INDEX_VERSION = 1
INDEX_SUFFIX = ".smodp-index.json"
STATS_FRAME_STRIDE = 4  # image statistics use every 4th frame of every demo
SCAN_FRAMES = 64  # frames decoded at once by the scan (bounds its memory)
CHUNK_CACHE_BYTES = 1 << 20  # HDF5 raw-chunk cache per open dataset in a worker


class DataError(ValueError):
    """A data file that cannot be trained on; the message names the file, demo and key."""


def data_files(paths):
    """Files, and the *.hdf5 / *.h5 of directories and of their immediate subdirectories
    (ALOHA's folders per task), sorted per directory."""
    out = []
    for p in paths:
        if os.path.isdir(p):
            out += sorted(f for pat in ("*.hdf5", "*.h5", "*/*.hdf5", "*/*.h5")
                          for f in glob.glob(os.path.join(p, pat)))
        elif os.path.exists(p):
            out.append(p)
        else:
            raise DataError(f"{p}: no such file or directory")
    if not out:
        raise DataError("no HDF5 files given")
    return out


def open_h5(path, **kw):
    import h5py
    try:
        return h5py.File(path, "r", **kw)
    except OSError as e:
        raise DataError(f"{path}: not a readable HDF5 file ({e})") from None


def layout_of(f, path):
    if "data" in f:
        return "libero"
    if "observations" in f and "action" in f:
        return "aloha"
    raise DataError(f"{path}: neither LIBERO's layout (group data/) nor ALOHA's "
                    "(/observations and /action)")


def demo_group(f, layout, name):
    return f if layout == "aloha" else f["data"][name]


def instruction(f):
    if layout_of(f, f.filename) == "aloha":
        raw = f.attrs.get("language_instruction", "")
        return raw.decode() if isinstance(raw, bytes) else str(raw)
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


def resize(frames, size):
    """uint8 [n, h, w, 3] -> [n, size, size, 3], bilinear; per frame, so a frame resizes the
    same alone or within a whole demo."""
    if frames.shape[1] == size and frames.shape[2] == size:
        return frames
    im = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float()
    im = F.interpolate(im, size=(size, size), mode="bilinear", align_corners=False)
    return im.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).numpy()


def demo_names(f, path):
    if layout_of(f, path) == "aloha":  # the episode: named after its file
        return [os.path.splitext(os.path.basename(path))[0]]
    names = [k for k in f["data"].keys() if k.startswith("demo_")]
    try:
        return sorted(names, key=lambda k: int(k.split("_")[-1]))
    except ValueError:
        raise DataError(f"{path}: demo group names must be demo_<integer>") from None


def _get(g, key, where):
    if key not in g:
        raise DataError(f"{where}: missing dataset {key}")
    return g[key]


# ---- streaming moments --------------------------------------------------------------------

def moments(x):
    """(n, mean, M2) per column of a float64 [n, d] array."""
    m = x.mean(0)
    return [int(x.shape[0]), m, ((x - m) ** 2).sum(0)]


def merge(a, b):
    """Chan et al.'s pairwise update: the moments of the union of two samples."""
    if a is None or a[0] == 0:
        return b
    if b is None or b[0] == 0:
        return a
    n = a[0] + b[0]
    d = b[1] - a[1]
    return [n, a[1] + d * (b[0] / n), a[2] + b[2] + d * d * (a[0] * b[0] / n)]


def _enc(m):
    return None if m is None else [m[0], m[1].tolist(), m[2].tolist()]


def _dec(m):
    return None if m is None else [m[0], np.array(m[1]), np.array(m[2])]


# ---- scan and cache ----------------------------------------------------------------------

def _file_key(path):
    st = os.stat(path)
    return {"version": INDEX_VERSION, "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def scan_file(path, views, image_size):
    """One pass over a file: validates every demo and returns its layout, lengths, shapes,
    instruction and partial statistics (proprio/action moments, image moments at
    `image_size` over `views`)."""
    out = {"demos": [], "proprio": None, "action_min": None, "action_max": None, "images": {}}
    with open_h5(path) as f:
        layout = out["layout"] = layout_of(f, path)
        lay = LAYOUTS[layout]
        out["instruction"] = instruction(f)
        names = demo_names(f, path)
        if not names:
            raise DataError(f"{path}: data/ holds no demo_<i> groups")
        img = None
        for name in names:
            where = f"{path}:{name}"
            g = demo_group(f, layout, name)
            akey = lay["actions"]
            actions = np.asarray(_get(g, akey, where), dtype=np.float32)
            if actions.ndim != 2 or actions.shape[0] == 0:
                raise DataError(f"{where}: {akey} must be [T, A] with T > 0, got {actions.shape}")
            T = actions.shape[0]
            parts = []
            for k in lay["proprio"]:
                a = np.asarray(_get(g, f"{lay['obs']}/{k}", where))
                if a.ndim != 2 or a.shape[0] != T:
                    raise DataError(f"{where}: {lay['obs']}/{k} has shape {a.shape}, expected [{T}, n]")
                parts.append(a)
            proprio = np.concatenate(parts, 1).astype(np.float32)
            for key, a in ((akey, actions), (lay["obs"] + "/" + "+".join(lay["proprio"]), proprio)):
                bad = np.argwhere(~np.isfinite(a))
                if len(bad):
                    raise DataError(f"{where}: {key} is not finite at step {bad[0][0]}, "
                                    f"column {bad[0][1]}")
            shapes = []
            for v in views:
                ds = _get(g, f"{lay['images']}/{v}", where)
                if ds.dtype != np.uint8 or ds.ndim != 4 or ds.shape[3] != 3 or ds.shape[0] != T:
                    raise DataError(f"{where}: {lay['images']}/{v} is {ds.dtype} {ds.shape}, "
                                    f"expected uint8 [{T}, h, w, 3]")
                shapes.append(list(ds.shape[1:3]))
                for s in range(0, T, SCAN_FRAMES * STATS_FRAME_STRIDE):
                    e = min(T, s + SCAN_FRAMES * STATS_FRAME_STRIDE)
                    px = resize(ds[s:e:STATS_FRAME_STRIDE], image_size).reshape(-1, 3) / 255.0
                    img = merge(img, moments(px))
            out["demos"].append({"name": name, "T": T, "views": shapes,
                                 "proprio_dim": proprio.shape[1], "action_dim": actions.shape[1]})
            out["proprio"] = merge(out["proprio"], moments(proprio.astype(np.float64)))
            lo, hi = actions.min(0), actions.max(0)
            out["action_min"] = lo if out["action_min"] is None else np.minimum(out["action_min"], lo)
            out["action_max"] = hi if out["action_max"] is None else np.maximum(out["action_max"], hi)
    out["images"][f"{','.join(views)}@{image_size}"] = img
    return out


def file_layout(path):
    with open_h5(path) as f:
        return layout_of(f, path)


def _cache_path(path):
    return path + INDEX_SUFFIX


def load_or_scan(path, views, image_size, log=None):
    """The scan of `path`, from its cache when the cache is valid for the file as it is now
    and holds image statistics for these views and size; otherwise scanned and written back
    (a read-only data directory just goes without a cache)."""
    key = _file_key(path)
    img_key = f"{','.join(views)}@{image_size}"
    cached = None
    try:
        with open(_cache_path(path)) as f:
            c = json.load(f)
        if c.get("key") == key:
            cached = c
    except (OSError, ValueError):
        pass
    if cached is not None and img_key in cached["images"]:
        return _decode_scan(cached)
    if log:
        log(f"indexing {path}")
    s = scan_file(path, views, image_size)
    if cached is not None:  # same file, another resolution: keep the other entries
        for k, v in cached["images"].items():
            s["images"].setdefault(k, _dec(v))
    enc = {"key": key, "layout": s["layout"], "instruction": s["instruction"], "demos": s["demos"],
           "proprio": _enc(s["proprio"]), "action_min": s["action_min"].tolist(),
           "action_max": s["action_max"].tolist(),
           "images": {k: _enc(v) for k, v in s["images"].items()}}
    tmp = f"{_cache_path(path)}.{os.getpid()}.tmp"
    try:
        with open(tmp, "w") as f:
            json.dump(enc, f)
        os.replace(tmp, _cache_path(path))
    except OSError as e:
        if log:
            log(f"cannot cache the index of {path} ({e}); continuing without")
    return s


def _decode_scan(c):
    return {"layout": c.get("layout", "libero"), "instruction": c["instruction"],
            "demos": c["demos"], "proprio": _dec(c["proprio"]),
            "action_min": np.array(c["action_min"], dtype=np.float32),
            "action_max": np.array(c["action_max"], dtype=np.float32),
            "images": {k: _dec(v) for k, v in c["images"].items()}}


# ---- index -------------------------------------------------------------------------------

class Index:
    """Every (file, demo, step) of the data. Global sample i is step i - starts[d] of demo
    d = the last demo with starts[d] <= i; demos in sorted file order, numeric demo order.
    Holds O(demos) metadata, a 4-byte skill id per step and the embedding tables."""

    def __init__(self, cfg, files, annotations, hz=None, log=None):
        """hz: the control frequency of the annotations' seconds; None: each file's layout's
        (LIBERO 20 Hz, ALOHA 50 Hz)."""
        self.cfg = cfg
        self.files = list(files)
        self.layouts, self.views = [], []  # per file
        self.demos = []  # (file index, demo name, T, goal id)
        goals, labels, label_id = [], [], {}
        step_skill, lengths = [], []
        img = prop = None
        amin = amax = None
        for fi, path in enumerate(self.files):
            layout = file_layout(path)
            views = LAYOUTS[layout]["views"][:cfg.n_views]
            if len(views) < cfg.n_views:
                raise DataError(f"{path}: the config needs {cfg.n_views} views, {layout}'s "
                                f"layout has {len(LAYOUTS[layout]['views'])} cameras")
            self.layouts.append(layout)
            self.views.append(views)
            file_hz = hz if hz else LAYOUTS[layout]["hz"]
            s = load_or_scan(path, views, cfg.image_size, log)
            # The task's name in annotation keys: LIBERO's file stem, ALOHA's folder.
            stem = (os.path.basename(os.path.dirname(os.path.abspath(path))) if layout == "aloha"
                    else os.path.splitext(os.path.basename(path))[0])
            instr = s["instruction"]
            goals.append(text.lexical_embedding(instr or stem, cfg.text_dim))
            for d in s["demos"]:
                where = f"{path}:{d['name']}"
                if d["proprio_dim"] != cfg.proprio_dim:
                    raise DataError(f"{where}: proprio has {d['proprio_dim']} values (joint + "
                                    f"gripper), the config needs {cfg.proprio_dim}")
                if d["action_dim"] != cfg.action_dim:
                    raise DataError(f"{where}: actions have {d['action_dim']} dims, the config "
                                    f"needs {cfg.action_dim}")
                ann = annotations.get(f"{stem}/{d['name']}")
                T = d["T"]
                ids = np.empty(T, dtype=np.int32)
                for t in range(T):
                    lab = skill_at(ann, t / file_hz, instr)
                    if lab not in label_id:
                        label_id[lab] = len(labels)
                        labels.append(lab)
                    ids[t] = label_id[lab]
                step_skill.append(ids)
                lengths.append(T)
                self.demos.append((fi, d["name"], T, fi))
            img = merge(img, s["images"][f"{','.join(views)}@{cfg.image_size}"])
            prop = merge(prop, s["proprio"])
            amin = s["action_min"] if amin is None else np.minimum(amin, s["action_min"])
            amax = s["action_max"] if amax is None else np.maximum(amax, s["action_max"])
        self.starts = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        self.step_skill = np.concatenate(step_skill)
        self.goals = np.stack(goals).astype(np.float32)
        self.labels = labels
        self.skills = np.stack([text.lexical_embedding(s, cfg.text_dim) for s in labels])
        self.stats = stats_from_moments(img, prop, amin, amax)

    def __len__(self):
        return int(self.starts[-1])

    def locate(self, i):
        d = int(np.searchsorted(self.starts, i, side="right")) - 1
        return d, int(i - self.starts[d])


def stats_from_moments(img, prop, amin, amax):
    """The statistics exported in norm.*, with the floors of the in-memory computation."""
    return {"image_mean": img[1], "image_std": np.maximum(np.sqrt(img[2] / img[0]), 1e-3),
            "proprio_mean": prop[1],
            "proprio_std": np.maximum(np.sqrt(prop[2] / prop[0]), model_mod.KPROPRIO_STD_FLOOR),
            "action_min": amin, "action_max": amax}


# ---- samples -----------------------------------------------------------------------------

def frame_steps(t, n_frames):
    return [max(t - (n_frames - 1 - k), 0) for k in range(n_frames)]  # oldest first


def chunk_steps(t, T, horizon):
    return [min(t + k, T - 1) for k in range(horizon)]  # the last action repeats at the end


class _Base(torch.utils.data.Dataset):
    def __init__(self, index):
        self.index = index

    def __len__(self):
        return len(self.index)

    def _finish(self, d, t, images, proprio, actions):
        ix = self.index
        return {"images": images, "proprio": proprio, "actions": actions,
                "goal": ix.goals[ix.demos[d][3]],
                "skill": ix.skills[ix.step_skill[ix.starts[d] + t]]}


class MemoryDataset(_Base):
    """Every demo's frames (resized), proprio and actions held in this process."""

    def __init__(self, index):
        super().__init__(index)
        cfg = index.cfg
        self.data = []
        for fi, name, T, _ in index.demos:
            lay = LAYOUTS[index.layouts[fi]]
            with open_h5(index.files[fi]) as f:
                g = demo_group(f, index.layouts[fi], name)
                views = [resize(np.asarray(g[lay["images"]][v]), cfg.image_size)
                         for v in index.views[fi]]
                proprio = np.concatenate([np.asarray(g[lay["obs"]][k]) for k in lay["proprio"]], 1)
                self.data.append({"images": np.stack(views),  # [V, T, S, S, 3]
                                  "proprio": proprio.astype(np.float32),
                                  "actions": np.asarray(g[lay["actions"]], dtype=np.float32)})

    def memory_stats(self):
        """The statistics computed from the arrays in memory, as the trainer did before the
        streamed pass existed: the reference `Index.stats` is tested against (training
        uses `Index.stats` in both modes, so the two give the same run)."""
        px = np.concatenate([d["images"][:, ::STATS_FRAME_STRIDE].reshape(-1, 3)
                             for d in self.data]) / 255.0
        pr = np.concatenate([d["proprio"] for d in self.data])
        ac = np.concatenate([d["actions"] for d in self.data])
        return {"image_mean": px.mean(0), "image_std": np.maximum(px.std(0), 1e-3),
                "proprio_mean": pr.mean(0),
                "proprio_std": np.maximum(pr.std(0), model_mod.KPROPRIO_STD_FLOOR),
                "action_min": ac.min(0), "action_max": ac.max(0)}

    def __getitem__(self, i):
        cfg = self.index.cfg
        d, t = self.index.locate(i)
        demo = self.data[d]
        T = demo["actions"].shape[0]
        images = demo["images"][:, frame_steps(t, cfg.n_frames)]
        return self._finish(d, t, images.reshape(-1, cfg.image_size, cfg.image_size, 3),
                            demo["proprio"][t], demo["actions"][chunk_steps(t, T, cfg.horizon)])


class StreamDataset(_Base):
    """Reads each sample from its file when asked. Files are opened in the process that
    reads (h5py handles do not survive a fork), at most `max_open` at a time per process,
    each dataset with a `CHUNK_CACHE_BYTES` chunk cache."""

    def __init__(self, index, max_open=8):
        super().__init__(index)
        self.max_open = max_open
        self._open = {}  # file index -> h5py.File, in least-recently-used order
        self._pid = None

    def __getstate__(self):
        s = dict(self.__dict__)
        s["_open"], s["_pid"] = {}, None
        return s

    def _file(self, fi):
        if self._pid != os.getpid():  # a forked worker: the parent's handles are not ours
            self._open, self._pid = {}, os.getpid()
        f = self._open.pop(fi, None)
        if f is None:
            if len(self._open) >= self.max_open:
                oldest = next(iter(self._open))
                self._open.pop(oldest).close()
            f = open_h5(self.index.files[fi], rdcc_nbytes=CHUNK_CACHE_BYTES)
        self._open[fi] = f
        return f

    def __getitem__(self, i):
        ix = self.index
        cfg = ix.cfg
        d, t = ix.locate(i)
        fi, name, T, _ = ix.demos[d]
        lay = LAYOUTS[ix.layouts[fi]]
        g = demo_group(self._file(fi), ix.layouts[fi], name)
        fs = frame_steps(t, cfg.n_frames)
        views = []
        for v in ix.views[fi]:
            run = g[lay["images"]][v][fs[0]:t + 1]  # one contiguous read covers the history
            views.append(resize(run[np.array(fs) - fs[0]], cfg.image_size))
        proprio = np.concatenate([g[lay["obs"]][k][t] for k in lay["proprio"]]).astype(np.float32)
        a = np.asarray(g[lay["actions"]][t:min(t + cfg.horizon, T)], dtype=np.float32)
        if a.shape[0] != min(cfg.horizon, T - t):
            raise DataError(f"{ix.files[fi]}:{name}: actions shorter than indexed (file changed?)")
        actions = a[np.array(chunk_steps(t, T, cfg.horizon)) - t]
        return self._finish(d, t, np.stack(views).reshape(-1, cfg.image_size, cfg.image_size, 3),
                            proprio, actions)


def normalize_actions(a, stats):
    """Min-max to [-1, 1] per dimension (model.md); a constant dimension is centred."""
    lo = torch.from_numpy(np.asarray(stats["action_min"], dtype=np.float32))
    hi = torch.from_numpy(np.asarray(stats["action_max"], dtype=np.float32))
    rng = hi - lo
    return torch.where(rng < model_mod.KMIN_ACTION_RANGE, a - 0.5 * (lo + hi),
                       2 * (a - lo) / torch.where(rng > 0, rng, torch.ones_like(rng)) - 1)


# ---- sampling ----------------------------------------------------------------------------

class ShardedBatches(torch.utils.data.Sampler):
    """This rank's batches of sample indices, from micro-step `start` on.

    The global stream is a concatenation of per-epoch permutations of all n samples (epoch
    e's permutation a pure function of (seed, e)); micro-step u takes global positions
    u·B·W .. (u+1)·B·W - 1 and rank r the r-th block of B of them. So every epoch visits
    each sample once across the ranks, the sampler's state is the micro-step alone (a resumed
    run continues mid-epoch where it stopped), and for the same global batch B·W the order
    does not depend on the world size. Memory: one or two epoch permutations, 8 bytes per
    sample each."""

    def __init__(self, n, batch, world, rank, seed, start, count):
        self.n, self.batch, self.world, self.rank = n, batch, world, rank
        self.seed, self.start, self.count = seed, start, count
        self._perms = {}

    def perm(self, epoch):
        p = self._perms.get(epoch)
        if p is None:
            p = np.random.default_rng([self.seed, epoch]).permutation(self.n)
            self._perms = {k: v for k, v in self._perms.items() if k >= epoch - 1}
            self._perms[epoch] = p
        return p

    def indices(self, u):
        g0 = u * self.batch * self.world + self.rank * self.batch
        pos = np.arange(g0, g0 + self.batch, dtype=np.int64)
        return [int(self.perm(int(e))[o]) for e, o in zip(pos // self.n, pos % self.n)]

    def __iter__(self):
        for u in range(self.start, self.start + self.count):
            yield self.indices(u)

    def __len__(self):
        return self.count


def step_noise(cfg, seed, u, batch, world, rank):
    """ε [B, H, A] and diffusion steps t [B] of this rank's part of micro-step u, a slice of
    the global micro-batch's draw (a pure function of seed and u)."""
    g = torch.Generator().manual_seed((seed * 0x9E3779B1 + u) % (1 << 63))
    n = batch * world
    eps = torch.randn(n, cfg.horizon, cfg.action_dim, generator=g)
    t = torch.randint(0, cfg.train_steps, (n,), generator=g)
    s = slice(rank * batch, (rank + 1) * batch)
    return eps[s].contiguous(), t[s].contiguous()
