"""float64 positions: nanometre overlaps far from the origin (physics.md section 4)."""

import math

import numpy as np
import pytest

import warpdem as wd


def test_hertz_overlap_of_stiff_beads_at_0p2_m(device):
    # Two glass beads (E = 70 GPa, nu = 0.25, d = 1.5 mm) 0.2 m from the origin, pressed together
    # by F = 1 N: static Hertz overlap delta = (3 F / (4 Y* sqrt(R*)))^(2/3) = 1.03 um, to 1e-3.
    # A float32 position there has an ulp of 15 nm (1.5e-2 of delta): this needs float64.
    E, nu, rho, d, F = 70e9, 0.25, 2500.0, 1.5e-3, 1.0
    r = d / 2
    mats = wd.MaterialTable()
    glass = mats.add(wd.Material("glass", E, nu, rho))
    mats.set_pair(glass, glass, e=0.1, mu=0.3)
    b = wd.ModelBuilder(mats, gravity=(0, 0, 0))
    x0 = np.array([0.2, 0.0, 0.0])
    b.add_particle(x0 - [r, 0, 0], r, glass)
    b.add_particle(x0 + [r, 0, 0], r, glass)
    dt = 0.1 * wd.rayleigh_time(r, rho, E, nu)
    sim = wd.Simulation(b.finalize(device), dt=dt, config=wd.SimulationConfig(damping=2e4))
    sim.set_external_forces([[F, 0, 0], [-F, 0, 0]])
    sim.run(4000)  # ~40 contact oscillation periods, over-damped by e = 0.1 and the global damping
    y_eff = mats.effective(glass, glass)["y_eff"]
    delta_ref = (3 * F / (4 * y_eff * math.sqrt(r / 2))) ** (2 / 3)
    x = sim.positions()
    delta = d - np.linalg.norm(x[1] - x[0])
    assert delta == pytest.approx(delta_ref, rel=1e-3)
    assert np.linalg.norm(sim.velocities()) < 1e-6  # at rest
