"""A small stirring run that exercises the whole engine in a few minutes on a 2-core CPU.

Beads settle in a cylindrical container (analytic floor and side wall) around a capped
horizontal cylinder (an 832-triangle mesh); the cylinder then turns about the vertical axis
and the drag F = 4 M_z / L is printed every eighth of a turn. It uses the engine alone (warp
and numpy: no scenario file, no output file); warpdem.stirring runs the full experiment.

    python -m warpdem.examples demo [--device cpu] [--beads 4000] [--turns 1]
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from warpdem.engine.materials import Material, MaterialTable, rayleigh_time
from warpdem.engine.mesh import capped_cylinder, segment_distance
from warpdem.engine.model import ModelBuilder
from warpdem.engine.simulation import Simulation, SimulationConfig


def build(device=None, beads=4000, d=2e-3, E=5e6, seed=0):
    """Container of diameter 2.5 L, stirrer of length L = 8 d, diameter L/6, axis 0.8 L above
    the floor; beads on a jittered lattice filling the rest up to `beads`."""
    L = 8 * d
    D = L / 6
    Rc = 1.25 * L
    z_axis = 0.8 * L
    mats = MaterialTable()
    bead = mats.add(Material("glass", E, 0.3, 2500.0))
    wall = mats.add(Material("wall", E, 0.3))
    mats.set_pair(bead, bead, e=0.6, mu=0.5)
    mats.set_pair(bead, wall, e=0.6, mu=0.5)
    b = ModelBuilder(mats)
    b.add_plane((0, 0, 0), (0, 0, 1), wall)
    b.add_cylinder_wall((0, 0, 0), (0, 0, 1), Rc, wall, inside=True)
    stirrer = capped_cylinder(0.5 * D, L, 32, 12, center=(0, 0, z_axis), axis=(1, 0, 0), name="stirrer")
    b.add_mesh(stirrer, wall, pivot=(0, 0, z_axis), axis=(0, 0, 1), omega=0.0)
    s = 1.1 * d
    rng = np.random.default_rng(seed)
    n_xy = int(2 * Rc / s)
    pts = []
    k = 0
    while sum(len(p) for p in pts) < beads:
        z = 0.5 * d + 0.02 * d + k * s
        g = (np.stack(np.meshgrid(np.arange(n_xy), np.arange(n_xy), indexing="ij"), -1).reshape(-1, 2) + 0.5) * s - Rc
        xyz = np.column_stack([g, np.full(len(g), z)])
        xyz[:, :2] += rng.uniform(-0.03, 0.03, (len(g), 2)) * d
        keep = np.hypot(xyz[:, 0], xyz[:, 1]) < Rc - 0.55 * d
        keep &= segment_distance(xyz, np.array([-L / 2, 0, z_axis]), np.array([L / 2, 0, z_axis])) > 0.5 * D + 0.55 * d
        pts.append(xyz[keep])
        k += 1
    x = np.vstack(pts)[:beads]
    b.add_particles(x, 0.5 * d, bead)
    dt = 0.15 * rayleigh_time(0.5 * d, 2500.0, E, 0.3)
    top = float(x[:, 2].max()) + d
    cfg = SimulationConfig(domain=((-Rc - d, -Rc - d, -d), (Rc + d, Rc + d, top + 10 * d)), check_every=200)
    sim = Simulation(b.finalize(device), dt=dt, config=cfg)
    return sim, {"L": L, "D": D, "d": d, "container_radius": Rc, "axis_height": z_axis, "dt": dt}


def run_demo(device=None, beads=4000, turns=1.0, rate=1.0, settle=0.15, out=sys.stdout):
    """Settle for `settle` seconds, then turn the stirrer `turns` times at `rate` turns/s."""
    t_wall = time.perf_counter()
    sim, geo = build(device, beads)
    n = sim.model.particle_count
    dt = geo["dt"]
    print(
        f"warpdem demo on {sim.device}: {n} beads d = {geo['d'] * 1e3:.1f} mm, stirrer L = {geo['L'] * 1e3:.1f} mm "
        f"(832 triangles), dt = {dt:.3g} s",
        file=out,
    )
    sim.run(int(settle / dt))
    ke = sim.kinetic_energy() / n
    print(f"settled for {settle} s: kinetic energy per bead {ke:.2e} J, {sim.rebuilds} list builds", file=out)
    omega = 2 * math.pi * rate
    sim.set_mesh_motion(0, omega=omega)
    eighth = int(round(1.0 / (8 * rate) / dt))
    t0 = time.perf_counter()
    steps0 = sim.step_count
    drags = []
    print(" turns    drag F = 4 M_z / L [N]   particle-steps/s", file=out)
    for k in range(int(round(8 * turns))):
        m_acc = 0.0
        for _ in range(10):
            sim.run(eighth // 10)
            m_acc += sim.mesh_force_torque(0)[1][2]
        drag = -4 * (m_acc / 10) / geo["L"]  # the beads resist the rotation: torque on the mesh opposes omega
        drags.append(drag)
        rate_ps = n * (sim.step_count - steps0) / (time.perf_counter() - t0)
        print(f" {(k + 1) / 8:5.3f}    {drag:12.4e}             {rate_ps:.3e}", file=out, flush=True)
    print(f"done in {time.perf_counter() - t_wall:.1f} s wall time", file=out)
    return np.array(drags), sim
