"""Time-averaged fields of a run: the analysis of Section IV of Guillard et al. (2015).

    warpdem analyze run.h5 [--window first-half-turn|stationary|T0:T1] [--frame rotating|lab]
                           [--grid 10x10x40] [--radius 2d]

For each snapshot in the window (turns from the snapshot attributes), positions, forces and
branch vectors are rotated into the frame of the stirrer (x' = Q^T x, f' = Q^T f, with Q the
rotation by the stirrer angle about the vertical axis) or kept in the lab frame, coarse-grained
on the grid (warpdem.analysis.coarse) and averaged. Written to `analysis/<window>_<frame>/` in the same
file (never touching the simulation groups): stress [Pa], pressure [Pa], volume fraction,
validity mask, principal stresses and directions, the pressure and volume-fraction profiles
along the central vertical axis, z_drop (the pressure minimum above the stirrer), the pressure
just above the stirrer and the mean pressure at its level (`level_pressure`), and the fraction
of the weight of the beads above the stirrer axis that the container walls carry.
"""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np

from warpdem.analysis.coarse import Grid, coarse_grain, from_snapshot, principal_stresses, rotation_z
from warpdem.analysis.runfile import pressure_scale
from warpdem.engine import STANDARD_GRAVITY
from warpdem.errors import ConfigError
from warpdem.io.output import open_output
from warpdem.io.vtk import write_image_vti


def parse_window(text: str, turns_total: float, stationary_turns: float) -> tuple[float, float, str]:
    if text == "first-half-turn":
        return 0.0, 0.5, "first_half_turn"
    if text == "stationary":
        return turns_total - stationary_turns, turns_total + 1e-9, "stationary"
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*:\s*([0-9.eE+-]+)\s*", text or "")
    if not m or float(m.group(2)) <= float(m.group(1)):
        raise ConfigError([f"--window = {text!r}: allowed: first-half-turn, stationary, or T0:T1 in turns with T1 > T0"])
    t0, t1 = float(m.group(1)), float(m.group(2))
    return t0, t1, f"turns_{t0:g}_{t1:g}"


def parse_grid(text: str) -> tuple[int, int, int]:
    m = re.fullmatch(r"\s*(\d+)x(\d+)x(\d+)\s*", text or "")
    if not m or min(int(g) for g in m.groups()) < 1:
        raise ConfigError([f"--grid = {text!r}: must be NXxNYxNZ with positive integers, e.g. 10x10x40"])
    return tuple(int(g) for g in m.groups())


def parse_radius(text: str, d: float) -> float:
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*(d?)\s*", str(text))
    if not m:
        raise ConfigError([f"--radius = {text!r}: a length in metres or a multiple of d such as 2d"])
    v = float(m.group(1)) * (d if m.group(2) else 1.0)
    if not v > 0:
        raise ConfigError([f"--radius = {text!r}: must be > 0"])
    return v


# z_drop: a pressure minimum counts only this deep, as a fraction of the profile's maximum
Z_DROP_MIN_PROMINENCE = 0.1


def local_minimum_above(z, p, valid, z_lo, z_hi, min_prominence: float = Z_DROP_MIN_PROMINENCE) -> float:
    """Height [m] of the most prominent interior local minimum of the profile p(z) in
    (z_lo, z_hi), or NaN when it has none deeper than `min_prominence` times the profile's
    largest value there (e.g. pressure falling to the surface with the averaging's noise on
    it). A minimum's prominence is how far it lies below the lower of the highest values on
    either side of it."""
    sel = valid & (z > z_lo) & (z < z_hi)
    zz, pp = z[sel], p[sel]
    if len(pp) < 3:
        return float("nan")
    k = np.nonzero((pp[1:-1] < pp[:-2]) & (pp[1:-1] <= pp[2:]))[0] + 1
    if not len(k):
        return float("nan")
    prom = np.array([min(pp[: j + 1].max(), pp[j:].max()) - pp[j] for j in k])
    best = int(np.argmax(prom))
    return float(zz[k[best]]) if prom[best] >= min_prominence * pp.max() else float("nan")


def z_drop(z, p, valid, axis_height, D, surface, R) -> float:
    """z_drop [m]: the pressure minimum of the axis profile p(z) between the stirrer's top
    (axis_height + D / 2) and R below the free surface `surface` (NaN if none)."""
    return local_minimum_above(z, p, valid, axis_height + 0.5 * D, surface - R)


def first_above_stirrer(z, valid, axis_height, D) -> int:
    """The index of the first valid point of an axis profile above the stirrer's top
    (axis_height + D / 2), where `pressure_above_stirrer` is read; -1 if none."""
    above = np.nonzero(valid & (z > axis_height + 0.5 * D))[0]
    return int(above[0]) if len(above) else -1


def level_pressure(points, pressure, valid, axis_height, L, D, R) -> float:
    """The mean pressure [Pa] at the stirrer's level: over the valid grid `points` [m] within
    the coarse-graining radius R [m] of the disc the stirrer sweeps (radius L/2 about the
    vertical axis, thickness D, centred at axis_height [m]): r <= L/2 + R and
    |z - axis_height| <= D/2 + R. The points inside the stirrer are not valid (the
    coarse-graining's coverage); NaN if no point is left."""
    r = np.hypot(points[:, 0], points[:, 1])
    near = valid & (r <= 0.5 * L + R) & (np.abs(points[:, 2] - axis_height) <= 0.5 * D + R)
    return float(np.mean(pressure[near])) if near.any() else float("nan")


def _frame(x, contacts, stirrer_vertices, angle, rotating):
    if not rotating:
        return x, contacts, stirrer_vertices
    qt = rotation_z(angle).T
    c = dict(contacts)
    c["force"] = contacts["force"] @ qt.T
    c["branch"] = contacts["branch"] @ qt.T
    sv = None if stirrer_vertices is None else stirrer_vertices @ qt.T
    return x @ qt.T, c, sv


def analyze(
    path: str,
    window="stationary",
    frame="rotating",
    grid_shape=(10, 10, 40),
    radius="2d",
    device="cpu",
    log=print,
    vti: bool = True,
) -> dict:
    """Average the snapshots of `path` in `window` and write analysis/<window>_<frame>/, and
    (vti) the fields as `<path without .h5>_<window>_<frame>.vti` for ParaView."""
    if frame not in ("rotating", "lab"):
        raise ConfigError([f"--frame = {frame!r}: allowed: rotating, lab"])
    with open_output(path, "a") as h:
        if "snapshots" not in h or len(h["snapshots"]) == 0:
            raise ConfigError([f"{path!r} has no snapshots: run the scenario with output.snapshot_every_turns > 0"])
        scn = json.loads(h.attrs["scenario"])
        der = scn["derived"]
        d = scn["beads"]["d"]
        L, D = scn["stirrer"]["length"], scn["stirrer"]["diameter"]
        R = parse_radius(radius, d)
        t0, t1, wname = parse_window(window, scn["stirrer"]["turns"], der["stationary_turns"])
        snaps = sorted(h["snapshots"].keys(), key=int)
        # a snapshot is taken at the first time-series row at or past its scheduled turn, so it
        # may land up to one row late: allow one row's worth of turns (+1 %) past the window's end
        row_turns = h.attrs["dt"] * scn["output"]["timeseries_every"] * scn["stirrer"]["rate"]
        chosen = [s for s in snaps if t0 <= h["snapshots"][s].attrs["turns"] <= t1 + 1.01 * row_turns]
        if not chosen:
            have = [round(float(h["snapshots"][s].attrs["turns"]), 3) for s in snaps]
            raise ConfigError([f"--window {window!r} ({t0:g} to {t1:g} turns) holds no snapshot; snapshots are at turns {have}"])
        Rc = der["container_radius"]
        zs = float(h.attrs.get("free_surface_height", scn["container"]["height"]))
        za = der["axis_height"]
        grid = Grid((-Rc, -Rc, 0.0), (Rc, Rc, zs), grid_shape)
        line = np.column_stack([np.zeros(200), np.zeros(200), np.linspace(0.0, zs, 200)])
        pts = np.vstack([grid.points, line])
        acc = {}
        wall_fraction = []
        for s in chosen:
            x, r, c, meta = from_snapshot(h["snapshots"][s])
            xr, cr, sv = _frame(x, c, meta.get("stirrer_vertices"), float(meta.get("mesh_angle", 0.0)), frame == "rotating")
            stir = None if sv is None else dict(vertices=sv, triangles=meta["stirrer_triangles"])
            f = coarse_grain(xr, r, cr, pts, R, device=device, container=dict(radius=Rc, floor=0.0, top=zs), stirrer=stir)
            for k in ("stress", "volume_fraction", "pressure"):
                acc[k] = acc.get(k, 0.0) + f[k]
            acc["valid"] = f["valid"] if "valid" not in acc else (acc["valid"] & f["valid"])
            # weight of the beads above the axis carried by the walls: vertical force of the side
            # wall on those beads over their weight (m from the density)
            m = scn["beads"]["density"] * math.pi * d**3 / 6
            above = x[:, 2] > za
            wall = (c["kind"] == 1) & (c["id_j"] == 1) & above[c["id_i"]]
            wall_fraction.append(
                float(c["force"][wall, 2].sum() / (m * STANDARD_GRAVITY * above.sum())) if above.any() else float("nan")
            )
        n = len(chosen)
        stress = acc["stress"] / n
        P = acc["pressure"] / n
        phi = acc["volume_fraction"] / n
        valid = acc["valid"]
        ng = grid.size
        lam, vec = principal_stresses(stress[:ng])
        zline = line[:, 2]
        Pl, phil, vl = P[ng:], phi[ng:], valid[ng:]
        zd = z_drop(zline, Pl, vl, za, D, zs, R)
        k = first_above_stirrer(zline, vl, za, D)
        p_cyl = float(Pl[k]) if k >= 0 else float("nan")
        p_level = level_pressure(grid.points, P[:ng], valid[:ng], za, L, D, R)
        out = {
            "window": wname,
            "frame": frame,
            "snapshots": n,
            "turns_from": t0,
            "turns_to": t1,
            "radius": R,
            "z_drop": zd,
            "bubble_size": zd - za,
            "bubble_size_over_L": (zd - za) / L,
            "pressure_above_stirrer": p_cyl,
            "pressure_at_stirrer_level": p_level,
            "pressure_scale_rho_g_L": pressure_scale(scn),
            "wall_weight_fraction": float(np.nanmean(wall_fraction)),
        }
        gname = f"analysis/{wname}_{frame}"
        if gname in h:
            del h[gname]
        g = h.create_group(gname)
        for k, v in out.items():
            g.attrs[k] = v
        g.attrs["grid_shape"] = np.array(grid.shape)
        g.attrs["units"] = "stress, pressure [Pa]; points, z [m]; volume_fraction [-]"
        g.create_dataset("points", data=grid.points)
        g.create_dataset("stress", data=stress[:ng])
        g.create_dataset("pressure", data=P[:ng])
        g.create_dataset("volume_fraction", data=phi[:ng])
        g.create_dataset("valid", data=valid[:ng])
        g.create_dataset("principal_stresses", data=lam)
        g.create_dataset("principal_directions", data=vec)
        a = g.create_group("axis_profile")
        a.create_dataset("z", data=zline)
        a.create_dataset("pressure", data=Pl)
        a.create_dataset("volume_fraction", data=phil)
        a.create_dataset("valid", data=vl)
    if vti:
        vti_path = f"{os.path.splitext(path)[0]}_{wname}_{frame}.vti"
        write_image_vti(
            vti_path,
            grid.points[0],
            grid.cell,
            grid.shape,
            {
                "pressure": grid.reshape(P[:ng]),
                "volume_fraction": grid.reshape(phi[:ng]),
                "valid": grid.reshape(valid[:ng]),
                "stress": grid.reshape(stress[:ng]),
                "major_direction": grid.reshape(vec[:, :, 0]),
            },
        )
        out["vti"] = vti_path
    drop = (
        f"z_drop - h_axis = {out['bubble_size']:.4g} m ({out['bubble_size_over_L']:.2f} L)"
        if math.isfinite(out["bubble_size"])
        else f"no pressure minimum above the stirrer (none deeper than {Z_DROP_MIN_PROMINENCE:.0%} of the axis profile's maximum)"
    )
    log(
        f"{path}: analysis/{wname}_{frame} from {n} snapshots ({t0:g}-{t1:g} turns), R = {R:.4g} m: "
        f"{drop}, pressure above the stirrer "
        f"{p_cyl:.4g} Pa ({p_cyl / out['pressure_scale_rho_g_L']:.3g} rho_g g L), at its level "
        f"{p_level:.4g} Pa ({p_level / out['pressure_scale_rho_g_L']:.3g} rho_g g L), "
        f"walls carry {out['wall_weight_fraction']:.1%} of the weight above the axis"
    )
    return out
