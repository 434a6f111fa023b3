"""A checkpoint packed to travel between machines: smaller, in parts of a set size, verified on
arrival.

A paper-size run's checkpoint holds about 1.2 kB a bead (400 MB at 302,043 beads), most of it
neighbour, spring and candidate slots that hold their empty value. `pack` stores every array
as a bit mask of the elements that differ from its most common value plus those elements
(only where that is smaller), compresses the lot and cuts it into parts; `unpack` joins the
parts, checks their SHA-256 and writes the checkpoint back with every array bitwise the
original, so that `--resume` continues exactly as it would have on the first machine. The
output file (its snapshots) does not travel: a resume without it rebuilds it from the
checkpoint (docs/reliability.md).

    warpdem checkpoint pack RUN.h5.ckpt DIR [--part-mib 15]    # DIR/RUN.h5.ckpt.part-000, ... and DIR/RUN.h5.ckpt.travel.json
    warpdem checkpoint unpack DIR/RUN.h5.ckpt.travel.json RUN.h5.ckpt
"""

from __future__ import annotations

import glob
import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from warpdem.errors import ConfigError
from warpdem.io.checkpoint import read_checkpoint, write_checkpoint

MANIFEST = ".travel.json"
PART = ".part-"


def _encode(a: np.ndarray) -> dict[str, np.ndarray]:
    """The array as itself, or as (shape, most common bit pattern, bit mask of the other
    elements, the others) where that is smaller. Bit patterns, not values: -0.0 and NaN
    payloads come back as they were."""
    if a.size < 64 or a.dtype.kind not in "biuf" or a.itemsize not in (1, 2, 4, 8):
        return {"a": a}
    bits = np.ascontiguousarray(a).view(f"u{a.itemsize}")
    patterns, counts = np.unique(bits.reshape(-1), return_counts=True)
    fill = patterns[np.argmax(counts)]
    other = bits != fill
    if other.sum() * a.itemsize + a.size / 8 >= 0.8 * a.nbytes:
        return {"a": a}
    return {
        "shape": np.array(a.shape, dtype=np.int64),
        "fill": np.array(fill),
        "mask": np.packbits(other.reshape(-1)),
        "values": a[other],
    }


def _decode(parts: dict[str, np.ndarray]) -> np.ndarray:
    if "a" in parts:
        return parts["a"]
    shape = tuple(int(s) for s in parts["shape"])
    values = parts["values"]
    other = np.unpackbits(parts["mask"], count=int(np.prod(shape))).astype(bool).reshape(shape)
    bits = np.full(shape, parts["fill"], dtype=parts["fill"].dtype)
    bits[other] = values.view(bits.dtype)
    return bits.view(values.dtype)


def pack(ckpt: str, out_dir: str, part_bytes: int = 15 * 2**20) -> list[str]:
    """Pack checkpoint `ckpt` into `out_dir` as parts of at most `part_bytes` and a manifest;
    returns the paths written (the manifest last). Refuses to replace an earlier packing."""
    if part_bytes < 2**20:
        raise ConfigError([f"part size = {part_bytes} B: allowed range is at least 1 MiB"])
    meta, arrays = read_checkpoint(ckpt)
    base = os.path.basename(ckpt)
    os.makedirs(out_dir, exist_ok=True)
    manifest = os.path.join(out_dir, base + MANIFEST)
    earlier = sorted(glob.glob(os.path.join(out_dir, glob.escape(base) + PART + "*")))
    if os.path.exists(manifest) or earlier:
        raise ConfigError([f"{out_dir!r} already holds a packing of {base}: remove {base}{MANIFEST} and its parts first"])
    flat = {}
    for name, a in arrays.items():
        for k, v in _encode(a).items():
            flat[f"{name}|{k}"] = v
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(meta)), **flat)
    data = buf.getvalue()
    paths = []
    for k, start in enumerate(range(0, len(data), part_bytes)):
        path = os.path.join(out_dir, f"{base}{PART}{k:03d}")
        with open(path, "wb") as fh:
            fh.write(data[start : start + part_bytes])
        paths.append(path)
    record = {
        "checkpoint": base,
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "parts": [os.path.basename(p) for p in paths],
        "checkpoint_bytes": os.path.getsize(ckpt),
    }
    with open(manifest, "w") as fh:
        json.dump(record, fh, indent=1)
    return paths + [manifest]


def unpack(manifest: str, ckpt: str) -> dict:
    """Join the parts listed by `manifest` (in its folder), check them, and write the checkpoint
    to `ckpt` (never over an existing file). Returns the manifest's record."""
    if os.path.exists(ckpt):
        raise ConfigError([f"{ckpt!r} exists: unpack writes a new checkpoint only (move the old one away)"])
    try:
        with open(manifest) as fh:
            record = json.load(fh)
        parts = [os.path.join(os.path.dirname(manifest), p) for p in record["parts"]]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError([f"{manifest!r} is not a checkpoint packing's manifest ({type(exc).__name__}: {exc})"]) from None
    missing = [p for p in parts if not os.path.exists(p)]
    if missing:
        raise ConfigError([f"the packing of {record['checkpoint']} lacks {', '.join(map(os.path.basename, missing))}"])
    data = b"".join(Path(p).read_bytes() for p in parts)
    if len(data) != record["bytes"] or hashlib.sha256(data).hexdigest() != record["sha256"]:
        raise ConfigError(
            [
                f"the parts of {record['checkpoint']} do not add up to what was packed ({len(data)} of {record['bytes']} B, "
                "or a changed byte): copy them again"
            ]
        )
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        grouped: dict[str, dict[str, np.ndarray]] = {}
        for key in z.files:
            if key != "meta":
                name, part = key.rsplit("|", 1)
                grouped.setdefault(name, {})[part] = z[key]
    write_checkpoint(ckpt, meta, {name: _decode(p) for name, p in grouped.items()})
    return record
