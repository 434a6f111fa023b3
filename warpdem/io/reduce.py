"""Reduced copies of run files, for results/: everything but the raw snapshots.

reduce("run.h5", "results/fig2_E5MPa_h3L.h5")        # attributes, timeseries, analysis; no snapshots
reduce("run.h5", "copy.h5", fields="float64")        # the same, every value bitwise
"""

from __future__ import annotations

import os

import h5py
import numpy as np

from warpdem.errors import ConfigError
from warpdem.io.output import open_output

__all__ = ["DERIVED_FIELDS", "reduce"]

# analysis datasets `reduce(fields="float32")` leaves out: the eigen-decomposition of `stress`,
# which warpdem.analysis.profiles.principal_fields recomputes
DERIVED_FIELDS = ("principal_stresses", "principal_directions")


def _copy_attrs(src, dst):
    for k, v in src.attrs.items():
        dst.attrs[k] = v


def _copy(obj, dst, name, level, fields="float64", in_analysis=False):
    if isinstance(obj, h5py.Group):
        g = dst.create_group(name)
        _copy_attrs(obj, g)
        for k in obj:
            if fields == "float32" and in_analysis and k in DERIVED_FIELDS and isinstance(obj[k], h5py.Dataset):
                continue
            _copy(obj[k], g, k, level, fields, in_analysis or name == "analysis")
        return
    data = obj[()]
    dtype = obj.dtype
    # the coarse-grained fields carry a statistical uncertainty of percents: float32's rounding
    # (2^-24 relative) is far below it and halves them; the time series stay bitwise
    if fields == "float32" and in_analysis and dtype == np.float64 and obj.shape and obj.size >= 64:
        data, dtype = data.astype(np.float32), np.dtype(np.float32)
    # gzip + shuffle is lossless
    big = level and obj.shape and obj.size >= 64
    kw = dict(compression="gzip", compression_opts=level, shuffle=True) if big else {}
    ds = dst.create_dataset(name, data=data, dtype=dtype, **kw)
    _copy_attrs(obj, ds)


def _snapshot_order(keys):
    return sorted(keys, key=lambda k: (0, int(k)) if k.isdigit() else (1, k))


def reduce(run_path: str, out_path: str, level: int = 4, fields: str = "float32") -> dict:
    """Write `out_path`, a copy of the run file `run_path` without the raw snapshots: every root
    attribute, `timeseries/`, `analysis/` (and any other group) with their attributes, and an
    empty `snapshots/` group whose attributes list what was dropped (`dropped`, `dropped_turns`
    [turn], `dropped_time` [s], `dropped_step`), so that open_output, info and the plots read it.
    Datasets are gzip-compressed (level 0: none). fields = "float32" (the default, for results/):
    the analysis fields (float64 arrays of >= 64 values) are rounded to float32 (relative
    error <= 2^-24) and their principal stresses and directions left out (`principal_fields`
    recomputes them from the stress), a third of the size; everything else is bitwise that of
    the run. fields = "float64": every value bitwise. A reduced file may be reduced again (its
    record of the dropped snapshots is kept). Written to a temporary file and renamed.
    Returns {"snapshots_dropped", "bytes_in", "bytes_out"}."""
    if fields not in ("float32", "float64"):
        raise ConfigError([f"reduce: fields = {fields!r}: allowed: float32, float64"])
    if os.path.exists(out_path) and os.path.samefile(run_path, out_path):
        raise ConfigError([f"reduce: the output {out_path!r} is the run file itself; give another path"])
    tmp = out_path + ".tmp"
    with open_output(run_path) as src, h5py.File(tmp, "w") as dst:
        _copy_attrs(src, dst)
        for name in src:
            if name != "snapshots":
                _copy(src[name], dst, name, level, fields)
        snaps = dst.create_group("snapshots")
        keys = _snapshot_order(src["snapshots"].keys()) if "snapshots" in src else []
        if "snapshots" in src:
            _copy_attrs(src["snapshots"], snaps)
        if keys or "dropped" not in snaps.attrs:  # else a reduced file: keep what its reduction dropped
            snaps.attrs["dropped"] = len(keys)
            for a, dtype in (("turns", np.float64), ("time", np.float64), ("step", np.int64)):
                snaps.attrs[f"dropped_{a}"] = np.array([src["snapshots"][k].attrs.get(a, -1) for k in keys], dtype=dtype)
        if "reduced_from" not in src.attrs:
            dst.attrs["reduced_from"] = os.path.basename(run_path)
        # once rounded, always: a float32 file reduced again with fields="float64" stays float32
        rounded = fields == "float32" or src.attrs.get("reduced_fields") == "float32"
        dst.attrs["reduced_fields"] = "float32" if rounded else "float64"
    os.replace(tmp, out_path)
    return {"snapshots_dropped": len(keys), "bytes_in": os.path.getsize(run_path), "bytes_out": os.path.getsize(out_path)}
