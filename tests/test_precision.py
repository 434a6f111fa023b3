"""float64 positions, velocities and radii (docs/physics.md section 4): nanometre overlaps far from
the origin, velocity increments of a few float32 ulps at glass stiffness, a bead at rest under
its weight at 70 GPa."""

import math

import numpy as np
import pytest
from util import one_material

import warpdem as wd
from warpdem.engine import STANDARD_GRAVITY as G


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


def test_free_fall_adds_every_increment(device):
    # 1e5 steps of 5e-8 s from rest, no contact: v = g t to 1e-6 (float64 velocities; the
    # increment g dt/2 = 2.5e-7 m/s is ~60 float32 ulps of the final 0.049 m/s, and adding it
    # in float32 ends 1.6e-3 fast). Measured: 3e-12.
    mats, p, _ = one_material(70e9, 0.3, 2500.0, 0.5, 0.5)
    b = wd.ModelBuilder(mats)
    b.add_particle((0.0, 0.0, 0.0), 1e-3, p)
    sim = wd.Simulation(b.finalize(device), dt=5e-8, config=wd.SimulationConfig(check_every=1000))
    sim.run(100_000)
    t = sim.time
    assert t == pytest.approx(5e-3, rel=1e-12)
    v = sim.velocities()[0]
    assert v[2] == pytest.approx(-G * t, rel=1e-6)
    assert sim.positions()[0, 2] == pytest.approx(-0.5 * G * t * t, rel=1e-6)
    assert v[0] == v[1] == 0.0


def _hertz(y_eff, r_eff, delta):
    return 4.0 / 3.0 * y_eff * math.sqrt(r_eff) * delta**1.5


@pytest.mark.parametrize("support", ["plane", "mesh", "bead"])
def test_resting_bead_force_is_hertz_of_its_position_at_70GPa(device, support):
    # A bead of R = 1 mm exactly at rest on a plane, a mesh face, or a fixed bead below it, at
    # E = 70 GPa: overlap delta = R (+ R) - distance from the float64 position and radii on the
    # host, and the engine's normal force equals Hertz's for that overlap,
    # (4/3) Y* sqrt(R*) delta^1.5, and the weight, to 1e-4. The overlap at rest is 1.6 nm; a
    # float32 radius (1 mm + 4.75e-11 m) would make the force 4.5 % (plane) too large.
    R, E, nu, rho = 1e-3, 70e9, 0.3, 2500.0
    mats, p, w = one_material(E, nu, rho, 0.5, 0.5, wall_E=E)
    m = rho * 4.0 / 3.0 * math.pi * R**3
    if support == "bead":
        y_eff, r_eff = mats.effective(p, p)["y_eff"], R / 2
    else:
        y_eff, r_eff = mats.effective(p, w)["y_eff"], R
    d_h = (3.0 * m * G / (4.0 * y_eff * math.sqrt(r_eff))) ** (2.0 / 3.0)
    b = wd.ModelBuilder(mats)
    z0 = R  # the height of the centre at zero overlap
    if support == "bead":
        b.add_particle((0.3e-3, 0.1e-3, R), R, p, fixed=True)
        z0 = 3.0 * R
    elif support == "plane":
        b.add_plane((0, 0, 0), (0, 0, 1), w)
    else:
        b.add_mesh(wd.rectangle((0, 0, 0), (3e-3, 0, 0), (0, 3e-3, 0), 3, 3), w)
    top = b.add_particle((0.3e-3, 0.1e-3, z0 - 0.9 * d_h), R, p)  # released near rest
    dt = 0.1 * wd.rayleigh_time(R, rho, E, nu)
    sim = wd.Simulation(b.finalize(device), dt=dt, config=wd.SimulationConfig(damping=2e4))
    sim.run(20_000)  # 2 ms: > 30 damping times of the contact (e = 0.5) and of the global damping
    fz = sim.forces()[top, 2]
    delta = z0 - sim.positions()[top, 2]
    assert delta == pytest.approx(d_h, rel=1e-4)  # resting at the overlap of m g (measured 5e-8)
    assert fz == pytest.approx(_hertz(y_eff, r_eff, delta), rel=1e-4)
    assert fz == pytest.approx(m * G, rel=1e-4)
    assert abs(sim.velocities()[top, 2]) < 1e-9
