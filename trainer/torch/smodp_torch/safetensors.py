"""safetensors read/write with the validation rules of models/src/safetensors.cc.

Layout: an 8-byte little-endian header length, a JSON header, raw little-endian data.
Every rule the C++ reader enforces is enforced here too, so a file one side accepts the
other accepts, and a bad file fails with a message naming the file and the tensor.
"""

import json
import os

import torch

KMAX_HEADER_BYTES = 100 << 20
KMAX_RANK = 8
KMAX_NUMEL = 1 << 40
CONFIG_KEY = "smodp.config"

DTYPES = {
    "F32": (torch.float32, 4),
    "F16": (torch.float16, 2),
    "BF16": (torch.bfloat16, 2),
    "I8": (torch.int8, 1),
}
_NAME_OF = {v[0]: k for k, v in DTYPES.items()}


class SafeTensorsError(ValueError):
    pass


def _is_uint(v):
    # JSON true/false parse as Python bools, which are ints; the C++ reader rejects them.
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _no_duplicates(what):
    def hook(pairs):
        seen = set()
        for k, _ in pairs:
            if k in seen:
                raise SafeTensorsError(f"{what}: tensor name '{k}' appears twice in the header")
            seen.add(k)
        return dict(pairs)

    return hook


def parse(data, what="buffer"):
    """Validates `data` (bytes) and returns (tensors: dict name -> torch.Tensor, metadata)."""
    data = memoryview(bytes(data)) if not isinstance(data, (bytes, bytearray)) else data
    if len(data) < 8:
        raise SafeTensorsError(f"{what}: file is shorter than the 8-byte header length (truncated?)")
    hlen = int.from_bytes(data[:8], "little")
    if hlen > KMAX_HEADER_BYTES:
        raise SafeTensorsError(f"{what}: header length {hlen} is implausible")
    if hlen > len(data) - 8:
        raise SafeTensorsError(
            f"{what}: header length {hlen} runs past the end of the file ({len(data)} bytes; truncated?)")
    try:
        text = bytes(data[8:8 + hlen]).decode("utf-8")
        # Only top-level duplicates matter (tensor names); nested objects use the same hook,
        # which is stricter but no valid header repeats a key anywhere.
        header = json.loads(text, object_pairs_hook=_no_duplicates(what))
    except SafeTensorsError:
        raise
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SafeTensorsError(f"{what}: header is not valid JSON: {e}") from None
    if not isinstance(header, dict):
        raise SafeTensorsError(f"{what}: header is not a JSON object")

    begin = 8 + hlen
    size = len(data) - begin
    tensors, metadata, ranges = {}, {}, []
    for name, e in header.items():
        if name == "__metadata__":
            if not isinstance(e, dict):
                raise SafeTensorsError(f"{what}: __metadata__ must be an object of strings")
            for k, v in e.items():
                if not isinstance(v, str):
                    raise SafeTensorsError(f"{what}: __metadata__['{k}'] is not a string")
                metadata[k] = v
            continue
        where = f"tensor '{name}'"
        if not isinstance(e, dict) or not all(k in e for k in ("dtype", "shape", "data_offsets")):
            raise SafeTensorsError(f"{what}: {where} needs dtype, shape and data_offsets")
        if not isinstance(e["dtype"], str) or e["dtype"] not in DTYPES:
            raise SafeTensorsError(
                f"{what}: {where} has an unsupported dtype (F32, F16, BF16, I8 are supported)")
        dtype, width = DTYPES[e["dtype"]]
        shape = e["shape"]
        if not isinstance(shape, list) or len(shape) > KMAX_RANK:
            raise SafeTensorsError(f"{what}: {where} has a bad shape")
        numel = 1
        for s in shape:
            if not _is_uint(s):
                raise SafeTensorsError(f"{what}: {where} has a negative or non-integer dimension")
            if s > KMAX_NUMEL or (s and numel > KMAX_NUMEL // s):
                raise SafeTensorsError(f"{what}: {where} is implausibly large")
            numel *= s
        off = e["data_offsets"]
        if not isinstance(off, list) or len(off) != 2 or not all(_is_uint(o) for o in off):
            raise SafeTensorsError(f"{what}: {where} has malformed data_offsets")
        o0, o1 = off
        if o0 > o1:
            raise SafeTensorsError(f"{what}: {where} has data_offsets out of order")
        if o1 > size:
            raise SafeTensorsError(
                f"{what}: {where} data ends at {o1} but the data section has {size} bytes (truncated?)")
        if o1 - o0 != numel * width:
            raise SafeTensorsError(
                f"{what}: {where} holds {o1 - o0} bytes but its shape and dtype need {numel * width}")
        raw = bytearray(data[begin + o0:begin + o1])
        t = torch.frombuffer(raw, dtype=dtype) if numel else torch.empty(0, dtype=dtype)
        tensors[name] = t.reshape(shape)
        ranges.append((o0, o1, name))
    ranges.sort()
    for (p0, p1, pn), (c0, c1, cn) in zip(ranges, ranges[1:]):
        if c0 < p1 and c0 != c1 and p0 != p1:
            raise SafeTensorsError(f"{what}: tensors '{pn}' and '{cn}' overlap")
    return tensors, metadata


def read(path):
    """Reads and validates a file: (tensors, metadata)."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise SafeTensorsError(f"{path}: cannot open file ({e.strerror})") from None
    return parse(data, path)


def serialize(tensors, metadata=None):
    """tensors: dict or list of (name, tensor) in file order; F32/F16/BF16/I8 only."""
    items = list(tensors.items()) if isinstance(tensors, dict) else list(tensors)
    header, blobs, off, seen = {}, [], 0, set()
    if metadata:
        for k, v in metadata.items():
            if not isinstance(v, str):
                raise SafeTensorsError(f"metadata '{k}' must be a string")
        header["__metadata__"] = dict(metadata)
    for name, t in items:
        if not name or name == "__metadata__":
            raise SafeTensorsError(f"invalid tensor name '{name}'")
        if name in seen:
            raise SafeTensorsError(f"tensor '{name}' added twice")
        seen.add(name)
        t = torch.as_tensor(t).detach().cpu().contiguous()
        if t.dtype not in _NAME_OF:
            raise SafeTensorsError(f"tensor '{name}': dtype {t.dtype} is not F32, F16, BF16 or I8")
        # A byte view of the storage (bfloat16 has no numpy dtype).
        raw = t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b""
        header[name] = {"dtype": _NAME_OF[t.dtype], "shape": list(t.shape),
                        "data_offsets": [off, off + len(raw)]}
        blobs.append(raw)
        off += len(raw)
    text = json.dumps(header, separators=(",", ":"))
    # Pad so the data section starts 8-byte aligned, as the C++ writer does.
    text += " " * ((8 - (8 + len(text.encode())) % 8) % 8)
    hb = text.encode()
    return len(hb).to_bytes(8, "little") + hb + b"".join(blobs)


def write(path, tensors, metadata=None):
    """Writes atomically (temporary file, fsync, rename), like models::write_file_atomic."""
    data = serialize(tensors, metadata)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
