#!/usr/bin/python3
"""train_ddp.py with the streamed dataset, one gloo process (env://, in this process) on a
LIBERO-layout file written here: the same losses and exported weights as the in-memory
path for the same seed; a run stopped with --until and resumed from its training state
equals the uninterrupted one bit for bit; bf16 autocast (forced: on the CPU `auto` means
float32) trains with losses near float32's; gradient accumulation runs.

  train_stream_test.py
"""

import contextlib
import io
import json
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import stream_data_test  # noqa: E402
import train_ddp_test  # noqa: E402
from smodp_torch import checkpoint  # noqa: E402

sys.path.insert(0, common.TORCH_DIR)
import train_ddp  # noqa: E402


def run(tmp, name, *extra):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(train_ddp_test.free_port()),
                      RANK="0", WORLD_SIZE="1", LOCAL_RANK="0")
    out = os.path.join(tmp, name + ".safetensors")
    argv = ["--data", os.path.join(tmp, "demos"), "--config", "tiny", "--steps", "4",
            "--batch", "4", "--warmup", "2", "--seed", "3", "--log-every", "1", "--cpu",
            "--out", out, *extra]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        train_ddp.main(argv)
    lines = buf.getvalue().splitlines()
    logs = [json.loads(l) for l in lines if l.startswith('{"step"')]
    summary = [json.loads(l)["summary"] for l in lines if l.startswith('{"summary"')]
    print(f"{name}: " + " ".join(f"{l['step']}:{l['loss']}" for l in logs)
          + f"  {summary[0] if summary else ''}")
    return logs, out


def terms(logs):
    return [(l["step"], l["loss"], l["diff"], l["lb"], l["inter"], l["intra"]) for l in logs]


def same_tensors(a, b):
    ta, tb = checkpoint.read(a)[1], checkpoint.read(b)[1]
    return ta.keys() == tb.keys() and all(np.array_equal(ta[k], tb[k]) for k in ta)


def main():
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        os.makedirs(os.path.join(tmp, "demos"))
        stream_data_test.write_file(os.path.join(tmp, "demos", "a.hdf5"), [24, 17, 30], seed=4)
        stream_data_test.write_file(os.path.join(tmp, "demos", "b.hdf5"), [21], seed=5,
                                    instr="open the drawer")
        mem, mem_out = run(tmp, "memory", "--data-mode", "memory")
        st, st_out = run(tmp, "stream", "--workers", "2")
        assert [l["step"] for l in st] == [0, 1, 2, 3]
        assert terms(st) == terms(mem), "streamed and in-memory batches differ"
        assert same_tensors(st_out, mem_out), "exported weights differ"
        assert all(0 <= l["data_wait"] <= 1 and l["samples_per_s"] > 0 for l in st)

        first, _ = run(tmp, "until2", "--workers", "1", "--until", "2")
        assert [l["step"] for l in first] == [0, 1]
        assert not os.path.exists(os.path.join(tmp, "until2.safetensors")), "exported early"
        rest, res_out = run(tmp, "until2", "--workers", "1", "--resume")
        assert [l["step"] for l in rest] == [2, 3], rest
        assert terms(first + rest) == terms(st), "the resumed run differs"
        assert same_tensors(res_out, st_out), "the resumed run exported other weights"

        bf, _ = run(tmp, "bf16", "--precision", "bf16", "--steps", "2", "--workers", "0")
        for a, b in zip(bf, st):
            assert np.isfinite(a["loss"]) and abs(a["loss"] - b["loss"]) < 0.05 * b["loss"], (a, b)
        assert terms(bf) != terms(st[:2]), "bf16 autocast changed nothing"
        acc, acc_out = run(tmp, "accum", "--accum", "2", "--batch", "2", "--steps", "2")
        assert len(acc) == 2 and all(np.isfinite(l["loss"]) for l in acc)
        assert checkpoint.read(acc_out)[2]["smodp.precision"] == "float32"
    print("ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
