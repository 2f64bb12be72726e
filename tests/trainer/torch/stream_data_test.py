#!/usr/bin/python3
"""The streamed dataset of trainer/torch on HDF5 files written here: the index and its cache,
streamed statistics against the in-memory computation, every streamed sample against the
in-memory one, the sharded sampler, clear errors for broken files, and a process whose
address space is capped below the data's size reading every sample (the in-memory loader
fails under the same cap).

  stream_data_test.py
"""

import json
import os
import resource
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from smodp_torch import config, data  # noqa: E402


def write_file(path, lengths, size=64, instr="put the bowl on the plate", seed=0,
               constant=False, drop=None, image_dtype=np.uint8, nan_at=None):
    """A LIBERO-layout file, images gzip-compressed one frame per chunk as `sim collect`
    writes them. `constant` frames compress to almost nothing (large data, small files)."""
    import h5py
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        d = f.create_group("data")
        d.attrs["problem_info"] = json.dumps({"language_instruction": instr})
        for i, T in enumerate(lengths):
            g = d.create_group(f"demo_{i}")
            obs = g.create_group("obs")
            for v in data.VIEWS:
                if constant:
                    im = np.broadcast_to((np.arange(T, dtype=np.uint8) * 7 + i)[:, None, None, None],
                                         (T, size, size, 3)).astype(image_dtype)
                else:
                    im = rng.integers(0, 256, (T, size, size, 3)).astype(image_dtype)
                obs.create_dataset(v, data=im, chunks=(1, size, size, 3), compression="gzip",
                                   compression_opts=1)
            obs["joint_states"] = rng.normal(size=(T, 7))  # float64, as LIBERO stores it
            obs["gripper_states"] = rng.normal(size=(T, 2)).astype(np.float32)
            a = rng.uniform(-1, 1, (T, 7)).astype(np.float32)
            a[:, 3] = 0.25  # a dimension the demos never vary
            if nan_at is not None and i == 0:
                a[nan_at] = np.nan
            g["actions"] = a
        if drop:
            del f[drop]


def write_aloha(path, T, size=32, instr="hand over the red cube", seed=0, drop=None):
    """One episode in ALOHA's layout: float32 qpos/qvel/action [T, 14], four cameras."""
    import h5py
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        f.attrs["language_instruction"] = instr
        f.attrs["sim"] = True
        for v in data.ALOHA_VIEWS:
            f.create_dataset(f"observations/images/{v}",
                             data=rng.integers(0, 256, (T, size, size, 3)).astype(np.uint8),
                             chunks=(1, size, size, 3), compression="gzip", compression_opts=1)
        f["observations/qpos"] = rng.normal(size=(T, 14)).astype(np.float32)
        f["observations/qvel"] = rng.normal(size=(T, 14)).astype(np.float32)
        f["action"] = rng.uniform(-1, 1, (T, 14)).astype(np.float32)
        if drop:
            del f[drop]


def check_aloha(tmp):
    """ALOHA episodes: one demo per file, four cameras, qpos as proprio, annotations at 50 Hz;
    in memory and streamed alike."""
    d = os.path.join(tmp, "aloha")
    os.makedirs(os.path.join(d, "hand_over"))
    for e, T in enumerate((12, 9)):
        write_aloha(os.path.join(d, "hand_over", f"episode_{e}.hdf5"), T, seed=e)
    cfg = config.from_dict(dict(common.variant("tiny", "block", "skill", n_frames=2),
                                n_views=4, proprio_dim=14, action_dim=14, image_size=32))
    ann = {"hand_over/episode_1": {"task_skill_count": 2, "skill_details": [
        {"skill_number": 1, "temporal_boundary": [0.0, 0.1], "description": "pick up red cube"},
        {"skill_number": 2, "temporal_boundary": [0.1, 0.18], "description": "hand over red cube"}]}}
    ix = data.Index(cfg, data.data_files([d]), ann)
    assert ix.layouts == ["aloha", "aloha"] and [x[1] for x in ix.demos] == ["episode_0", "episode_1"]
    assert len(ix) == 21 and ix.views[0] == data.ALOHA_VIEWS
    lab = [ix.labels[s] for s in ix.step_skill[12:21]]
    # 50 Hz: steps 0-5 are within [0, 0.1] s, steps 6-8 in the second skill.
    assert lab[:6] == ["pick up red cube"] * 6 and lab[6:] == ["hand over red cube"] * 3, lab
    mem, stream = data.MemoryDataset(ix), data.StreamDataset(ix)
    for i in range(len(ix)):
        s, m = stream[i], mem[i]
        assert m["images"].shape == (4 * 2, 32, 32, 3) and m["proprio"].shape == (14,)
        for k in m:
            assert np.array_equal(s[k], m[k]), (i, k)
    bad = os.path.join(d, "hand_over", "episode_2.hdf5")
    write_aloha(bad, 5, drop="observations/images/cam_low")
    expect_error(lambda: data.Index(cfg, data.data_files([d]), ann), "episode_2.hdf5:episode_2",
                 "observations/images", "cam_low")
    write_aloha(bad, 5, drop="action")
    expect_error(lambda: data.Index(cfg, data.data_files([d]), ann), "episode_2.hdf5",
                 "nor ALOHA's")
    print(f"aloha: {len(ix)} samples in {len(ix.demos)} episodes, in memory = streamed")


def expect_error(fn, *needles):
    try:
        fn()
    except data.DataError as e:
        msg = str(e)
        for n in needles:
            assert n in msg, f"{n!r} not in {msg!r}"
        print(f"  rejected: {msg}")
        return
    raise AssertionError(f"no error; expected one naming {needles}")


def check_index_and_cache(tmp, cfg):
    a = os.path.join(tmp, "a.hdf5")
    b = os.path.join(tmp, "b.hdf5")
    write_file(a, [13, 9, 20], seed=1)
    write_file(b, [11, 7], size=80, instr="open the drawer", seed=2)  # resized to 64
    ann = {"a/demo_0": {"task_skill_count": 2, "skill_details": [
        {"skill_number": 1, "temporal_boundary": [0.0, 0.3], "description": "pick up the bowl"},
        {"skill_number": 2, "temporal_boundary": [0.3, 0.65], "description": "place the bowl"}]}}
    logged = []
    ix = data.Index(cfg, data.data_files([tmp]), ann, 20.0, logged.append)
    assert len(ix) == 13 + 9 + 20 + 11 + 7 and len(ix.demos) == 5
    assert [d[1] for d in ix.demos] == ["demo_0", "demo_1", "demo_2", "demo_0", "demo_1"]
    assert ix.locate(0) == (0, 0) and ix.locate(13) == (1, 0) and ix.locate(len(ix) - 1) == (4, 6)
    lab = [ix.labels[s] for s in ix.step_skill[:13]]
    assert lab[:6] == ["pick up the bowl"] * 6 and lab[7:] == ["place the bowl"] * 6, lab
    assert ix.labels[ix.step_skill[13]] == "put the bowl on the plate"  # unannotated: instruction
    assert len(logged) == 2 and all(os.path.exists(p + data.INDEX_SUFFIX) for p in (a, b))

    logged.clear()
    again = data.Index(cfg, data.data_files([tmp]), ann, 20.0, logged.append)
    assert not logged, f"a valid cache was rescanned: {logged}"
    for k in ix.stats:
        assert np.array_equal(ix.stats[k], again.stats[k]), k

    # The file changes (a demo more): the cache no longer matches and the file is rescanned.
    write_file(b, [11, 7, 5], size=80, instr="open the drawer", seed=2)
    logged.clear()
    grown = data.Index(cfg, data.data_files([tmp]), ann, 20.0, logged.append)
    assert logged == [f"indexing {b}"], logged
    assert len(grown) == len(ix) + 5
    # Another resolution is added to the same cache without losing the first.
    small = data.Index(cfg.replace(image_size=32), data.data_files([a]), ann, 20.0)
    with open(a + data.INDEX_SUFFIX) as f:
        assert len(json.load(f)["images"]) == 2
    assert not np.array_equal(small.stats["image_mean"], ix.stats["image_mean"])
    print(f"index: {len(grown)} samples in {len(grown.demos)} demos, cache valid/invalidated")
    return grown


def check_stats_and_samples(ix):
    mem = data.MemoryDataset(ix)
    stream = data.StreamDataset(ix)
    worst = 0.0
    for k, v in mem.memory_stats().items():
        # The in-memory path sums proprio in float32 (numpy's pairwise sum of a float32
        # array), the streamed one in double: they agree to float32 rounding.
        ref, got = np.asarray(v, np.float64), np.asarray(ix.stats[k], np.float64)
        err = float(np.max(np.abs(ref - got) / np.maximum(np.abs(ref), 1.0)))
        worst = max(worst, err)
        assert err < 1e-6, f"{k}: streamed {got} vs in-memory {ref}"
    assert float(ix.stats["image_std"][0]) > 0.2  # real pixel moments, not the floor
    for i in range(len(ix)):
        s, m = stream[i], mem[i]
        for k in m:
            assert s[k].dtype == m[k].dtype and np.array_equal(s[k], m[k]), (i, k)
    # Through worker processes, batched by the sampler: the same tensors as in memory.
    sampler = data.ShardedBatches(len(ix), 4, 1, 0, 5, 0, 6)
    it_s = torch.utils.data.DataLoader(stream, batch_sampler=sampler, num_workers=2)
    it_m = torch.utils.data.DataLoader(mem, batch_sampler=sampler, num_workers=0)
    for bs, bm in zip(it_s, it_m):
        for k in bm:
            assert torch.equal(bs[k], bm[k]), k
    print(f"stats: streamed vs in-memory worst relative difference {worst:.1e}; "
          f"{len(ix)} samples identical (n_frames {ix.cfg.n_frames})")


def check_sampler():
    n, B = 37, 4
    one = [data.ShardedBatches(n, B, 2, r, 9, 0, 30) for r in (0, 1)]
    seen = [i for u in range(30) for r in (0, 1) for i in one[r].indices(u)]
    for e in range(len(seen) // n):  # every epoch visits each sample once across the ranks
        assert sorted(seen[e * n:(e + 1) * n]) == list(range(n)), e
    assert set(one[0].indices(0)).isdisjoint(one[1].indices(0))
    assert list(one[0]) == list(data.ShardedBatches(n, B, 2, 0, 9, 0, 30))  # deterministic
    assert list(data.ShardedBatches(n, B, 2, 0, 10, 0, 30)) != list(one[0])  # seeded
    resumed = list(data.ShardedBatches(n, B, 2, 1, 9, 17, 13))
    assert resumed == list(one[1])[17:], "a resumed sampler differs from the uninterrupted one"
    single = data.ShardedBatches(n, 2 * B, 1, 0, 9, 0, 30)
    assert [i for u in range(30) for i in single.indices(u)] == seen  # same global order
    cfg = config.load("tiny")
    e0, t0 = data.step_noise(cfg, 9, 3, 2, 2, 1)
    e1, t1 = data.step_noise(cfg, 9, 3, 4, 1, 0)
    assert torch.equal(e0, e1[2:]) and torch.equal(t0, t1[2:])
    print("sampler: epochs cover the data once across ranks, resumable, world-independent order")


def check_errors(tmp, cfg):
    def index(path):
        return lambda: data.Index(cfg, [path], {}, 20.0)
    p = os.path.join(tmp, "trunc.hdf5")
    write_file(p, [30], seed=3)
    with open(p, "r+b") as f:
        f.truncate(os.path.getsize(p) // 2)
    expect_error(index(p), p, "not a readable HDF5 file")
    p = os.path.join(tmp, "nojoint.hdf5")
    write_file(p, [5, 6], drop="data/demo_1/obs/joint_states")
    expect_error(index(p), f"{p}:demo_1", "missing dataset obs/joint_states")
    p = os.path.join(tmp, "noactions.hdf5")
    write_file(p, [5], drop="data/demo_0/actions")
    expect_error(index(p), f"{p}:demo_0", "missing dataset actions")
    p = os.path.join(tmp, "float.hdf5")
    write_file(p, [5], image_dtype=np.float32)
    expect_error(index(p), f"{p}:demo_0", "obs/agentview_rgb", "expected uint8")
    p = os.path.join(tmp, "nan.hdf5")
    write_file(p, [8], nan_at=(4, 2))
    expect_error(index(p), f"{p}:demo_0", "actions is not finite at step 4, column 2")
    p = os.path.join(tmp, "nodemos.hdf5")
    write_file(p, [4], drop="data/demo_0")
    expect_error(index(p), p, "no demo_<i> groups")
    expect_error(lambda: data.data_files([os.path.join(tmp, "absent.hdf5")]), "absent.hdf5")
    expect_error(lambda: data.Index(cfg.replace(proprio_dim=8), [os.path.join(tmp, "demos", "a.hdf5")],
                                    {}, 20.0), "proprio has 9 values", "needs 8")


CAP_MB = 160  # address space the capped reader may add to what it has after start-up


def capped_child(path):
    """Runs in a child process: caps the address space at its current size + CAP_MB and
    reads every sample through a DataLoader worker, then tries the in-memory loader."""
    cfg = config.load("tiny")
    ix = data.Index(cfg, [path], {}, 20.0)
    with open("/proc/self/status") as f:
        vm = next(int(l.split()[1]) for l in f if l.startswith("VmSize:")) * 1024
    cap = vm + CAP_MB * (1 << 20)
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    n = 0
    # A quarter of an epoch: samples from every demo, in the order training reads them.
    loader = torch.utils.data.DataLoader(
        data.StreamDataset(ix), batch_sampler=data.ShardedBatches(len(ix), 50, 1, 0, 1, 0,
                                                                  len(ix) // 200),
        num_workers=1)
    for b in loader:
        n += b["images"].shape[0]
    del loader
    try:
        data.MemoryDataset(ix)
        memory = "loaded"
    except MemoryError:
        memory = "MemoryError"
    print(json.dumps({"streamed": n, "samples": len(ix), "memory": memory,
                      "frame_bytes": len(ix) * 2 * 64 * 64 * 3}))


def check_capped(tmp):
    d = os.path.join(tmp, "big")
    os.makedirs(d)
    path = os.path.join(d, "big.hdf5")
    write_file(path, [400] * 20, constant=True)  # 8000 steps x 2 views: 197 MB of frames
    data.Index(config.load("tiny"), [path], {}, 20.0)  # the scan runs uncapped, once
    # Two malloc arenas: each further thread's arena reserves 64 MB of address space it
    # never touches, which an address-space cap would count against the data.
    env = dict(os.environ, MALLOC_ARENA_MAX="2")
    r = subprocess.run([sys.executable, os.path.abspath(__file__), "--capped-child", path],
                       capture_output=True, text=True, timeout=200, env=env)
    if r.returncode != 0:
        print(r.stdout, r.stderr)
        raise AssertionError("capped child failed")
    res = json.loads(r.stdout.strip().splitlines()[-1])
    print(f"capped at start-up + {CAP_MB} MB: {res} (file {os.path.getsize(path) >> 20} MB)")
    assert res["frame_bytes"] > CAP_MB * (1 << 20), "the data must exceed the cap"
    assert res["streamed"] == res["samples"] // 200 * 50, res
    assert res["memory"] == "MemoryError", "the cap would not catch a loader that holds the data"


def main():
    if "--capped-child" in sys.argv:
        capped_child(sys.argv[sys.argv.index("--capped-child") + 1])
        return 0
    torch.set_num_threads(1)
    cfg = config.from_dict(common.variant("tiny", "block", "skill", n_frames=2))
    with tempfile.TemporaryDirectory() as tmp:
        d = os.path.join(tmp, "demos")
        os.makedirs(d)
        ix = check_index_and_cache(d, cfg)
        check_stats_and_samples(ix)
        check_sampler()
        check_errors(tmp, cfg)
        check_capped(tmp)
        check_aloha(tmp)
    print("ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
