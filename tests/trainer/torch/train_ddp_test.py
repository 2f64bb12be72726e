#!/usr/bin/python3
"""train_ddp.py end to end: two gloo processes train a few steps on a small LIBERO-layout
HDF5 file written here, the exported checkpoint (EMA weights, config inside) loads in the
reference and converts with `smodp convert` (skipped if this build has no convert command).

  train_ddp_test.py [--smodp path/to/smodp]
"""

import json
import os
import random
import socket
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
import numpy as np  # noqa: E402

from smodp_torch import checkpoint, config  # noqa: E402


def write_demo_file(path, demos=2, T=24, size=64):
    import h5py
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["problem_info"] = json.dumps({"language_instruction": "put the bowl on the plate"})
        for i in range(demos):
            g = data.create_group(f"demo_{i}")
            obs = g.create_group("obs")
            for v in ("agentview_rgb", "eye_in_hand_rgb"):
                obs[v] = rng.integers(0, 256, (T, size, size, 3), dtype=np.uint8)
            obs["joint_states"] = rng.normal(size=(T, 7)).astype(np.float32)
            obs["gripper_states"] = rng.normal(size=(T, 2)).astype(np.float32)
            obs["ee_states"] = rng.normal(size=(T, 6)).astype(np.float32)
            g["actions"] = rng.uniform(-1, 1, (T, 7)).astype(np.float32)
            g["dones"] = np.eye(1, T, T - 1, dtype=np.uint8)[0]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    smodp = common.arg("--smodp")
    with tempfile.TemporaryDirectory() as tmp:
        h5 = os.path.join(tmp, "kitchen_scene1.hdf5")
        write_demo_file(h5)
        ann = {f"kitchen_scene1/demo_{i}": {"task_skill_count": 2, "skill_details": [
            {"skill_number": 1, "temporal_boundary": [0.0, 0.6], "description": "pick up the bowl"},
            {"skill_number": 2, "temporal_boundary": [0.6, 1.2], "description": "place the bowl on the plate"}]}
            for i in range(2)}
        ann_path = os.path.join(tmp, "annotations.json")
        with open(ann_path, "w") as f:
            json.dump(ann, f)
        out = os.path.join(tmp, "policy.safetensors")
        cmd = [sys.executable, os.path.join(common.TORCH_DIR, "train_ddp.py"), "--spawn", "2",
               "--port", str(free_port()), "--data", h5, "--annotations", ann_path,
               "--config", "tiny", "--steps", "4", "--batch", "6", "--warmup", "2",
               "--log-every", "1", "--out", out]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
        print(r.stdout)
        if r.returncode != 0:
            print(r.stderr)
            return 1
        logs = [json.loads(l) for l in r.stdout.splitlines() if l.startswith("{\"step")]
        assert [l["step"] for l in logs] == [0, 1, 2, 3], logs
        assert all(np.isfinite(l["loss"]) and l["loss"] > 0 for l in logs), logs
        assert all(l["inter"] > 0 and l["intra"] > 0 for l in logs), "contrastive terms inactive"
        m, meta = checkpoint.load_model(out)
        assert m.cfg == config.load("tiny")
        assert meta["smodp.world_size"] == "2" and meta["smodp.steps"] == "4"
        # The data set's statistics were exported, not the neutral ones of init.
        assert abs(float(m.norm.image_mean[0]) - 0.5) < 0.05 and float(m.norm.action_min.max()) > -1.0
        init = checkpoint.init_tensors(m.cfg, 0)
        moved = sum(float(np.abs(init[n] - p.detach().numpy()).max()) > 0 for n, p in m.trainable())
        assert moved > len(m.trainable()) // 2, f"only {moved} tensors changed"
        # The rank-0 training state of the 2-process run resumes in one process (env://,
        # as torchrun starts it) and continues the schedule at step 4.
        env = dict(os.environ, MASTER_ADDR="127.0.0.1", MASTER_PORT=str(free_port()),
                   RANK="0", WORLD_SIZE="1", LOCAL_RANK="0")
        i = cmd.index("--steps")
        more = cmd[:2] + cmd[6:i] + ["--steps", "6", "--batch", "12"] + cmd[i + 4:] + ["--resume", "--cpu"]
        r = subprocess.run(more, capture_output=True, text=True, timeout=240, env=env)
        print(r.stdout)
        if r.returncode != 0:
            print(r.stderr)
            return 1
        assert "resuming at step 4 (saved by 2 processes)" in r.stdout, r.stdout
        steps = [json.loads(l)["step"] for l in r.stdout.splitlines() if l.startswith('{"step')]
        assert steps == [4, 5], steps
        assert checkpoint.load_model(out)[1]["smodp.world_size"] == "1"
        if not smodp or not os.path.exists(smodp):
            print("SKIP (convert part): no smodp binary given")
            return 0
        cmds = subprocess.run([smodp, "--help"], capture_output=True, text=True).stdout
        if " convert " not in cmds:
            print("SKIP (convert part): this smodp has no convert command yet")
            return 0
        model = os.path.join(tmp, "policy.smodp")
        c = subprocess.run([smodp, "convert", out, "-o", model], capture_output=True, text=True)
        print(c.stdout, c.stderr)
        if c.returncode != 0 or not os.path.getsize(model):
            return 1
        print(f"converted: {os.path.getsize(model)} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
