"""Checkpoints: a JSON metadata record and named arrays in one .npz file, written atomically.

The file is written to `<path>.tmp`, flushed to disk and renamed over `path`, so a run killed
at any moment leaves either the previous checkpoint or the new one, never a partial file.
"""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np

from warpdem.errors import ConfigError


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def write_checkpoint(path: str, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write `meta` (JSON-serialisable, numpy scalars allowed) and `arrays` to `path` atomically."""
    tmp = path + ".tmp"
    with open(tmp, "wb") as fh:
        np.savez(fh, meta=np.array(json.dumps(meta, default=_json_default)), **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_checkpoint(path: str) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a checkpoint written by write_checkpoint; ConfigError when the file is
    not one (truncated, corrupt: the zip checksums catch a changed byte)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigError(
            [f"checkpoint {path!r} is unreadable ({type(exc).__name__}: {exc}); start anew with --overwrite"]
        ) from None
    if not isinstance(meta, dict):
        raise ConfigError([f"checkpoint {path!r} is not a warpdem checkpoint; start anew with --overwrite"])
    return meta, arrays
