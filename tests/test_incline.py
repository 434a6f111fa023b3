"""Spheres on an analytic incline (docs/physics.md 6): rolling without slip, or sliding.

The incline is the plane z = 0 with gravity tilted by theta, so the geometry stays exact."""

import math

import numpy as np
import pytest
from util import one_material

import warpdem as wd
from warpdem.engine import STANDARD_GRAVITY as G


def _incline(device, theta_deg, mu, n_spheres=1, config=None):
    R, E, rho, g = 1e-3, 1e7, 2500.0, G
    th = math.radians(theta_deg)
    mats, p, w = one_material(E, 0.3, rho, 0.5, mu)
    b = wd.ModelBuilder(mats, gravity=(g * math.sin(th), 0.0, -g * math.cos(th)))
    # spheres of different radii (so their springs differ) side by side across the slope,
    # several cells apart, so that a re-sort permutes them
    for k in range(n_spheres):
        r = R * (1 + 0.15 * k)
        b.add_particle((0.0, 10 * R * k, r), r, p)
    b.add_plane((0, 0, 0), (0, 0, 1), w)
    dt = 0.1 * wd.rayleigh_time(R, rho, E, 0.3)
    return wd.Simulation(b.finalize(device), dt=dt, config=config), dt


def _acceleration(sim, t_settle=0.02, t_fit=0.08, samples=40):
    sim.run(int(round(t_settle / sim.control.dt_host)))
    t, v = [], []
    chunk = int(round(t_fit / samples / sim.control.dt_host))
    for _ in range(samples):
        sim.run(chunk)
        t.append(sim.time)
        v.append(sim.velocities()[:, 0])
    v = np.array(v)
    return np.array([np.polyfit(t, v[:, k], 1)[0] for k in range(v.shape[1])])


def test_rolls_without_slip_below_friction_angle(device):
    # tan(theta) = 0.36 < (7/2) mu = 1.75: rolls without slipping, a = (5/7) g sin(theta), 1 %.
    # (The tangential spring's stick oscillation averages out over the 0.08 s fit.)
    sim, _ = _incline(device, 20.0, 0.5)
    a = _acceleration(sim)[0]
    assert a == pytest.approx(5 / 7 * G * math.sin(math.radians(20)), rel=0.01)
    v = sim.velocities()[0, 0]
    w = sim.angular_velocities()[0, 1]
    assert w * 1e-3 == pytest.approx(v, rel=0.01)  # v = omega R (R - delta ~ R to 1e-4)


def test_slides_above_friction_angle(device):
    # tan(theta) = 1 > (7/2) mu = 0.7: slides, a = g (sin(theta) - mu cos(theta)), 1 %.
    sim, _ = _incline(device, 45.0, 0.2)
    a = _acceleration(sim)[0]
    th = math.radians(45)
    assert a == pytest.approx(G * (math.sin(th) - 0.2 * math.cos(th)), rel=0.01)


def test_rebuilds_and_resorting_keep_wall_history(device):
    # Same rolling incline, four spheres, the neighbour list rebuilt and the storage order
    # reversed every 3 steps: wall springs must follow their particle, so every sphere rolls
    # with a = (5/7) g sin(theta) (1 %) and the trajectories equal the plain run exactly
    # (each particle's arithmetic does not depend on its storage slot).
    plain, _ = _incline(device, 20.0, 0.5, n_spheres=4)
    shuffled, _ = _incline(device, 20.0, 0.5, n_spheres=4, config=wd.SimulationConfig(force_rebuild_every=3, alternate_sort=True))
    a_plain = _acceleration(plain)
    a_shuf = _acceleration(shuffled)
    assert shuffled.rebuilds > 1000
    ref = 5 / 7 * G * math.sin(math.radians(20))
    np.testing.assert_allclose(a_shuf, ref, rtol=0.01)
    np.testing.assert_array_equal(shuffled.positions(), plain.positions())
    np.testing.assert_array_equal(a_shuf, a_plain)


def test_rolls_at_glass_stiffness(device):
    # E = 70 GPa (dt = 0.1 T_R = 0.1 us): rolls without slip, a = (5/7) g sin(theta) to 1e-4.
    # A half kick a dt/2 is ~500 float32 ulps of v here, and adding it in float32 rounds with
    # a bias of ~1e-3 of a; float64 velocities add it exactly. Released at the Hertz overlap of
    # its weight, without spin; after 1 ms, the acceleration is the velocity gain over the next
    # 1 ms: measured 4.5e-7 low, of which 4.4e-7 is the lever arm r - delta/2 instead of r.
    R, E, nu, rho, theta = 1e-3, 70e9, 0.3, 2500.0, math.radians(20.0)
    mats, p, w = one_material(E, nu, rho, 0.5, 0.5, wall_E=E)
    m = rho * 4.0 / 3.0 * math.pi * R**3
    d_h = (3.0 * m * G * math.cos(theta) / (4.0 * mats.effective(p, w)["y_eff"] * math.sqrt(R))) ** (2.0 / 3.0)
    b = wd.ModelBuilder(mats, gravity=(G * math.sin(theta), 0.0, -G * math.cos(theta)))
    b.add_particle((0.0, 0.0, R - d_h), R, p)
    b.add_plane((0, 0, 0), (0, 0, 1), w)
    dt = 0.1 * wd.rayleigh_time(R, rho, E, nu)
    sim = wd.Simulation(b.finalize(device), dt=dt)
    n = int(round(1e-3 / dt))
    sim.run(n)
    t1, v1 = sim.time, sim.velocities()[0, 0]
    sim.run(n)
    t2, v2 = sim.time, sim.velocities()[0, 0]
    assert (v2 - v1) / (t2 - t1) == pytest.approx(5 / 7 * G * math.sin(theta), rel=1e-4)
    assert sim.angular_velocities()[0, 1] * (R - 0.5 * d_h) == pytest.approx(v2, rel=1e-4)  # no slip
