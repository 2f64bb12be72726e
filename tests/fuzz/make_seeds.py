#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets (tests/fuzz/corpus/<target>/). The files are
committed; this script says how they were made and makes them again. Run from anywhere."""
import json
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def put(target, name, data):
    d = os.path.join(HERE, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def safetensors(tensors, metadata=None):
    header, blob = {}, b""
    for name, dtype, shape, data in tensors:
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [len(blob), len(blob) + len(data)]}
        blob += data
    if metadata is not None:
        header["__metadata__"] = metadata
    h = json.dumps(header).encode()
    return struct.pack("<Q", len(h)) + h + blob


put("fuzz_safetensors", "f32", safetensors([("w", "F32", [2, 2], struct.pack("<4f", 1, -2, 3.5, 0))]))
put("fuzz_safetensors", "mixed", safetensors(
    [("a", "F16", [3], struct.pack("<3H", 0x3C00, 0x7C00, 0x8001)),
     ("b", "BF16", [1, 2], struct.pack("<2H", 0x3F80, 0xFF80)),
     ("c", "I8", [4], bytes([0, 127, 128, 255])),
     ("e", "F32", [0], b"")],
    {"smodp.config": open(os.path.join(ROOT, "models/configs/tiny.json")).read()}))
put("fuzz_safetensors", "empty", safetensors([]))

for name in ("tiny", "edge", "paper", "aloha"):
    put("fuzz_config", name, open(os.path.join(ROOT, "models/configs", name + ".json")).read())
put("fuzz_config", "partial", '{"d_model": 64, "n_layers": 1, "routing": "dense"}')

ann = {"f/demo_0": {"task_skill_count": 2, "skill_details": [
    {"skill_number": 1, "temporal_boundary": [0, 3.5], "description": "approach stove knob"},
    {"skill_number": 2, "temporal_boundary": [3.5, 7.5], "description": "turn stove knob"}]}}
put("fuzz_annotations", "two_skills", bytes([150, 19]) + json.dumps(ann).encode())
put("fuzz_annotations", "empty", bytes([10, 20]) + b"{}")

answer = ("<think>the arm reaches, then turns</think>\nSome prose.\n<ANSWER>\n```json\n"
          + json.dumps(ann["f/demo_0"]) + "\n```")
put("fuzz_answer", "marked", bytes([14]) + answer.encode())
put("fuzz_answer", "bare", bytes([14]) + json.dumps(ann["f/demo_0"]).encode())
put("fuzz_answer", "two_objects", bytes([3]) + b'{"a": 1} then {"skill_details": [], "task_skill_count": 0}')

w = struct.pack("<III", 4, 3, 12)
put("fuzz_node_checks", "image_rgb", bytes([0]) + w + bytes([0, 0]) + bytes(range(36)))
put("fuzz_node_checks", "image_mono", bytes([0]) + struct.pack("<III", 5, 2, 5) + bytes([0, 2]) + bytes(10))
put("fuzz_node_checks", "joints_count", bytes([1, 3]) + struct.pack("<II", 3, 0) + struct.pack(">6I", *([0x3FF00000, 0] * 3)))
put("fuzz_node_checks", "joints_named", bytes([1, 2]) + struct.pack("<II", 2, 2) + b"\x01a\x01b" + struct.pack(">4I", 0x3FF00000, 0, 0x40000000, 0) + b"\x01\x01a\x01b")
put("fuzz_node_checks", "task", bytes([2]) + "put the red cube on the blue plate \xe9".encode())

# fuzz_hdf5_demos: the bytes choose the file's layout (see the target); a complete demo, one
# with every optional part and one with an empty data group.
put("fuzz_hdf5_demos", "complete", bytes([0, 0x31, 0, 1, 2, 0x1F, 3]) + bytes(range(256)) * 4)
put("fuzz_hdf5_demos", "config", bytes([1, 0x71, 1, 1, 3, 0xFF, 2]) + bytes(range(255, 0, -1)) * 4)
put("fuzz_hdf5_demos", "empty_data", bytes([0, 0x11, 0, 0]))
# An ALOHA episode read without a config: file flags 0x10, every part present (0x1F), T = 3, a
# control_freq, 14-D action, qpos and qvel, four 8 px uint8 cameras (camera byte 0x3C).
_t = 3
_floats = lambda n: bytes((i * 7) % 256 for i in range(4 * n))
put("fuzz_hdf5_demos", "aloha",
    bytes([0, 0x10, 0x1F, _t]) + bytes([0x3F, 0, 0, 0]) + bytes([1, 13]) + _floats(_t * 14) +
    bytes([1, 13]) + _floats(_t * 14) + _floats(_t * 14) +
    b"".join(bytes([0x3C]) + bytes((i * 3) % 256 for i in range(_t * 8 * 8 * 3)) for _ in range(4)))
