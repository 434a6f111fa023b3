"""The HDF5 layout of a stirring run: header attributes, the time series, snapshots, status.

    /                  attributes: scenario (resolved, JSON), versions, device, dt, status,
                       stage and the summary numbers
    /timeseries/<col>  one resizable, chunked float64 or int64 dataset per column, appended in
                       place; each carries its `unit` (H5MD style) and the group `unit_<col>`
    /snapshots/<n>/    positions, velocities, angular velocities, radius, the stirrer mesh
                       and the contact list of one step

Writer and readers open the file without HDF5's file locks (locking=False): a reader holding
the file open (`warpdem info`, analyze, a notebook) never makes the running simulation fail at
its next flush. The writer opens the file for each flush and closes it, so between flushes the
file on disk is complete; a reader that holds it open across a flush sees the rows of the
moment it opened it, and reopening shows the new ones.

Files written with fixed-size time-series datasets read the same way (`h["timeseries"][col]`);
a resumed run converts such a dataset to a resizable one the first time it appends to it.
"""

from __future__ import annotations

import json
import os

import h5py
import numpy as np

from warpdem.errors import ConfigError
from warpdem.io.provenance import SOURCE_KEYS, describe, resumed_with
from warpdem.io.signals import uninterrupted

TIMESERIES_UNITS = {
    "step": "-",
    "stage": "0 pour_below, 1 place_cylinder, 2 pour_above, 3 settle (and stiffen, settle_wall), 4 rotate",
    "time": "s",
    "turns": "turn",
    "torque_z": "N m",
    "drag_force": "N",
    "force_x": "N",
    "force_y": "N",
    "force_z": "N",
    "kinetic_energy": "J",
    "contacts": "-",
    "contacts_particle": "-",
    "contacts_wall": "-",
    "contacts_mesh": "-",
    "floor_load": "N",
    "wall_load": "N",
    "wall_torque_z": "N m",
    "angular_momentum_z": "kg m2/s",
}
TIMESERIES = list(TIMESERIES_UNITS)
INTEGER_COLUMNS = ("step", "stage", "contacts", "contacts_particle", "contacts_wall", "contacts_mesh")
CHUNK_ROWS = 1024
CONTACT_ATTRS = {
    "kind": "0 particle-particle (id_j particle id), 1 wall (id_j 0 floor, 1 side wall), 2 stirrer",
    "force": "force on id_i from id_j [N]",
    "branch": "from the partner's centre (particle) or the contact point (wall, stirrer) to the centre of id_i [m]",
}
SUMMARY_KEYS = (
    "bead_count",
    "packing_fraction",
    "free_surface_height",
    "depth",
    "depth_over_L",
    "beads_removed_at_placement",
    "drag_first_half_turn",
    "drag_first_half_turn_dimensionless",
    "drag_stationary",
    "drag_stationary_dimensionless",
    "settled",
    "side_wall_friction_from_step",
    "settled_with_side_wall_friction",
)


def open_output(path: str, mode: str = "r"):
    """Open a warpdem output file (h5py.File), or raise ConfigError saying why it is not one
    (a missing file is never created, whatever the mode)."""
    if not os.path.isfile(path):
        raise ConfigError([f"{path!r}: " + ("is a directory" if os.path.isdir(path) else "does not exist")])
    try:
        h = h5py.File(path, mode, locking=False)
    except OSError as exc:
        raise ConfigError([f"{path!r}: not a readable warpdem HDF5 file ({exc})"]) from None
    if "scenario" not in h.attrs:
        h.close()
        raise ConfigError([f"{path!r}: not a warpdem output (no 'scenario' attribute)"])
    return h


def info(path: str) -> str:
    """A human summary of an output file: scenario, progress, summary numbers; ConfigError when
    the file is not a readable warpdem output."""
    try:
        return _info(path)
    except (OSError, KeyError, ValueError, TypeError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError([f"{path!r}: not a readable warpdem output ({type(exc).__name__}: {exc})"]) from None


def _info(path: str) -> str:
    with open_output(path) as h:
        scn = json.loads(h.attrs["scenario"])
        ts = h["timeseries"]
        lines = [
            f"{path}: {scn.get('name')}  status: {h.attrs.get('status')}  stage: {h.attrs.get('stage')}",
            f"  warpdem {h.attrs.get('warpdem_version')}, warp {h.attrs.get('warp_version')}, device {h.attrs.get('device')}, "
            f"dt = {h.attrs.get('dt'):.4g} s",
        ]
        source = describe(h.attrs)
        if source:
            lines.append(source)
        if "resumed_with_source" in h.attrs:
            lines.append(f"  resumed with other sources: {', '.join(json.loads(h.attrs['resumed_with_source']))}")
        if "time" in ts and len(ts["time"]):
            lines.append(
                f"  {len(ts['time'])} time-series rows, t = {ts['time'][-1]:.4g} s, "
                f"turns = {ts['turns'][-1]:.3f} of {scn['stirrer']['turns']:g}"
            )
        dropped = h["snapshots"].attrs.get("dropped")
        lines.append(
            f"  snapshots: {len(h['snapshots'])}" + (f" ({dropped} dropped by warpdem reduce)" if dropped is not None else "")
        )
        for k in ("rebuilt_from_checkpoint", "resume_changes"):
            if k in h.attrs:
                lines.append(f"  {k}: {h.attrs[k]}")
        for k in SUMMARY_KEYS:
            if k in h.attrs:
                v = h.attrs[k]
                lines.append(f"  {k} = {v:.5g}" if isinstance(v, (float, np.floating)) else f"  {k} = {v}")
        return "\n".join(lines)


def _dtype(column: str):
    return np.int64 if column in INTEGER_COLUMNS else np.float64


class Output:
    """Writer of one run's HDF5 file. Every call opens and closes the file, so a killed run
    leaves a readable file with the rows of its last flush; a Ctrl-C during a call takes
    effect when it has finished (`uninterrupted`)."""

    def __init__(self, path: str):
        self.path = path
        self.rows_written = 0  # rows of the time series already in the file

    def _open(self, mode="a"):
        return h5py.File(self.path, mode, locking=False)

    @uninterrupted()
    def create(self, header: dict) -> None:
        """A new file: the header attributes, an empty time series, no snapshots."""
        with self._open("w") as h:
            h.attrs.update(header)
            h.attrs["status"] = "running"
            g = h.create_group("timeseries")
            for k, unit in TIMESERIES_UNITS.items():
                g.attrs[f"unit_{k}"] = unit
                ds = g.create_dataset(k, shape=(0,), maxshape=(None,), chunks=(CHUNK_ROWS,), dtype=_dtype(k))
                ds.attrs["unit"] = unit
            h.create_group("snapshots")
        self.rows_written = 0

    @uninterrupted()
    def write(self, rows: dict, attrs: dict, status: str | None = None) -> None:
        """Append the time-series rows not yet in the file (rows[k][rows_written:]), truncating
        rows the file holds beyond them, and set the root attributes (and the status)."""
        n = len(rows[TIMESERIES[0]])
        start = min(self.rows_written, n)
        with self._open() as h:
            g = h["timeseries"]
            for k in TIMESERIES:
                ds = g.get(k)
                if ds is None or ds.maxshape[0] is not None:  # missing, or a fixed-size dataset
                    old = ds[:start] if ds is not None else np.zeros(0, dtype=_dtype(k))
                    if ds is not None:
                        del g[k]
                    ds = g.create_dataset(k, data=old, maxshape=(None,), chunks=(CHUNK_ROWS,), dtype=_dtype(k))
                    ds.attrs["unit"] = TIMESERIES_UNITS[k]
                if ds.shape[0] != n:
                    ds.resize((n,))
                if n > start:
                    ds[start:n] = np.asarray(rows[k][start:n], dtype=_dtype(k))
            h.attrs.update(attrs)
            if status is not None:
                h.attrs["status"] = status
        self.rows_written = n

    @uninterrupted()
    def set_attrs(self, attrs: dict) -> None:
        """Root attributes of the file."""
        with self._open() as h:
            h.attrs.update(attrs)

    @uninterrupted()
    def write_snapshot(self, index: int, attrs: dict, arrays: dict, contacts: dict) -> None:
        """snapshots/<index>: attributes, datasets and the contacts group."""
        with self._open() as h:
            g = h["snapshots"].create_group(str(index))
            g.attrs.update(attrs)
            for k, v in arrays.items():
                g.create_dataset(k, data=v)
            c = g.create_group("contacts")
            c.attrs.update(CONTACT_ATTRS)
            for key in ("kind", "id_i", "id_j", "force", "branch"):
                c.create_dataset(key, data=contacts[key])

    def reopen_for_resume(
        self, keep_snapshots: int, device: str, step: int, scenario_text: str, changes: list[str], source: dict | None = None
    ) -> dict:
        """Prepare an existing file for a resumed run: drop the snapshots from `keep_snapshots`
        on, record a change of device or of source (`source`: warpdem.io.provenance's attributes)
        and the scenario keys the resume changed; the time series is rewritten from the
        checkpoint's rows at the next write. Returns the file's source attributes (SOURCE_KEYS)."""
        with self._open() as h:
            parts = resumed_with(h.attrs, source, step) if source else None
            if parts is not None:  # each part's code
                h.attrs["resumed_with_source"] = parts
                h.attrs.update(source)
            for name in list(h["snapshots"].keys()):
                if int(name) >= keep_snapshots:
                    del h["snapshots"][name]
            if h.attrs.get("device") != device:  # resumed elsewhere: say where each part ran
                h.attrs["resumed_on"] = json.dumps(json.loads(h.attrs.get("resumed_on", "[]")) + [f"step {step}: {device}"])
                h.attrs["device"] = device
            if changes:  # the output records the settings it now runs with, and what changed
                h.attrs["scenario"] = scenario_text
                h.attrs["resume_changes"] = json.dumps(json.loads(h.attrs.get("resume_changes", "[]")) + changes)
            kept = {k: str(h.attrs[k]) for k in SOURCE_KEYS if k in h.attrs}
        self.rows_written = 0
        return kept
