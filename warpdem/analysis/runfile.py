"""Reading run files and their reduced copies: what the tables and profiles share.

Files are opened with warpdem.io.output.open_output (a file that is not a warpdem output is a
ConfigError saying why); the scenario is the resolved one stored in the root attribute
`scenario`; the rotation rows are the time-series rows of stage `rotate`.
"""

from __future__ import annotations

import json

import numpy as np

from warpdem.engine import STANDARD_GRAVITY
from warpdem.io.output import open_output
from warpdem.stirring.protocol import ROW_STAGE

ROTATE_ROW_STAGE = ROW_STAGE["rotate"]  # the time series' `stage` value during the rotation
FIRST = "first_half_turn_rotating"  # analysis groups written by `warpdem analyze --window ...`
STATIONARY = "stationary_rotating"


def open_run(path):
    """The run or reduced file `path`, open for reading (an h5py.File)."""
    return open_output(str(path))


def attr(h, key, default=float("nan")):
    """Attribute `key` of an HDF5 object as a Python scalar (a one-value array too), else `default`."""
    v = h.attrs.get(key, default)
    return v.item() if isinstance(v, np.generic) or (isinstance(v, np.ndarray) and v.size == 1) else v


def scenario(h) -> dict:
    """The resolved scenario of an open run file."""
    return json.loads(h.attrs["scenario"])


def rotation(h) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(turns [turn], time [s], drag [N]) of the rotation rows of an open run file."""
    ts = h["timeseries"]
    if "stage" not in ts:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    rot = ts["stage"][:] == ROTATE_ROW_STAGE
    return ts["turns"][:][rot], ts["time"][:][rot], ts["drag_force"][:][rot]


def pressure_scale(scn) -> float:
    """rho_g g L [Pa], the pressure scale of a run's scenario (as stored in its file)."""
    return scn["beads"]["density"] * STANDARD_GRAVITY * scn["stirrer"]["length"]


def geometry(h) -> tuple[dict, float, float, float]:
    """(scenario, L [m], D [m], rho_g g L [Pa]: the pressure scale) of an open run file."""
    scn = scenario(h)
    return scn, scn["stirrer"]["length"], scn["stirrer"]["diameter"], pressure_scale(scn)


def analysis_groups(path) -> list[str]:
    """Names of the analysis groups of a run or reduced file (e.g. stationary_rotating)."""
    with open_run(path) as h:
        return sorted(h["analysis"].keys()) if "analysis" in h else []


def has_analysis(path, groups=(FIRST, STATIONARY)) -> bool:
    """Whether the file holds every analysis group of `groups`."""
    return set(groups) <= set(analysis_groups(path))
