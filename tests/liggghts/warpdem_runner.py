"""Build a stored cross-check case in warpdem (top-level `warpdem` names only), run it step by
step and take the same measurements as on the LIGGGHTS run (`cases.measure`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

import warpdem as wd

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "reference"
sys.path.insert(0, str(HERE))
import cases as C  # noqa: E402


def load_references(prefix=""):
    """The stored references {name: dict} whose case name starts with `prefix`, sorted by name."""
    out = {}
    for p in sorted(REFERENCE.glob("*.json")):
        ref = json.loads(p.read_text())
        if ref["case"]["name"].startswith(prefix):
            out[ref["case"]["name"]] = ref
    return out


def build(case, device="cpu"):
    mats = wd.MaterialTable()
    bead = mats.add(wd.Material("bead", case["E"], case["nu"], case["density"]))
    mats.set_pair(bead, bead, e=case["e"], mu=case["mu"])
    wall = None
    if case["kind"] != "pair":
        # walls and meshes of the bead's material, as in the LIGGGHTS input (one atom type)
        wall = mats.add(wd.Material("wall", case["E"], case["nu"]))
        mats.set_pair(bead, wall, e=case["e"], mu=case["mu"])
    b = wd.ModelBuilder(mats, gravity=tuple(case["gravity"]))
    for x, v in zip(case["x"], case["v"]):
        b.add_particle(tuple(x), case["radius"], bead, v=tuple(v))
    if case["kind"] == "plane":
        b.add_plane(tuple(case["plane"]["point"]), tuple(case["plane"]["normal"]), wall)
    elif case["kind"] == "mesh":
        verts = np.asarray(case["mesh"]["vertices"], dtype=np.float64)
        mesh = wd.TriMesh(verts, np.asarray(case["mesh"]["triangles"]), case["name"])
        b.add_mesh(mesh, wall, velocity=tuple(case["mesh_velocity"]))
    return wd.Simulation(b.finalize(device), case["dt"], config=wd.SimulationConfig())


def run(case, device="cpu"):
    """Trajectory arrays (steps + 1, N, 3) x, v, w, f of bead(s), step 0 included, as the LIGGGHTS dump."""
    sim = build(case, device)
    xs, vs, ws, fs = [sim.positions()], [sim.velocities()], [sim.angular_velocities()], [sim.forces()]
    for _ in range(case["steps"]):
        sim.run(1)
        xs.append(sim.positions())
        vs.append(sim.velocities())
        ws.append(sim.angular_velocities())
        fs.append(sim.forces())
    return tuple(np.asarray(a, dtype=np.float64) for a in (xs, vs, ws, fs))


def measure(case, device="cpu"):
    x, v, w, f = run(case, device)
    return C.measure(case, x, v, w, f)
