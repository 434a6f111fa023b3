"""Soft fill then stiffen: the similarity law behind fill.E_during_fill, and the stage itself.

With every Young's modulus and gravity scaled by lambda and time by 1/sqrt(lambda), the
Hertz-Mindlin dynamics is exactly similar (normal and tangential elastic forces are linear in
E at fixed overlaps and spring lengths, the damping forces ~ sqrt(E) v, the Coulomb limit
~ F_n): x'(t') = x(sqrt(lambda) t'), v' = sqrt(lambda) v, springs unchanged.
"""

import math
import os

import numpy as np
import pytest
import yaml

import warpdem as wd
from warpdem.engine import STANDARD_GRAVITY
from warpdem.stirring.config import Scenario
from warpdem.stirring.runner import Runner

LAMBDA = 50.0


def _few_beads(device, lam):
    """Two beads in an oblique, spinning collision (sticking then sliding friction, damping)
    that then land on the floor, and a third resting on the floor under gravity. The scaled
    system gets lambda E, lambda g, dt / sqrt(lambda) and v, omega x sqrt(lambda)."""
    d = 2e-3
    mats = wd.MaterialTable()
    p = mats.add(wd.Material("p", 1e7 * lam, 0.3, 2500.0))
    w = mats.add(wd.Material("w", math.inf, 0.3))
    mats.set_pair(p, p, e=0.5, mu=0.3)
    mats.set_pair(p, w, e=0.5, mu=0.3)
    b = wd.ModelBuilder(mats, gravity=(0.0, 0.0, -STANDARD_GRAVITY * lam))
    s = math.sqrt(lam)
    b.add_particles(
        np.array([[0.0, 0.0, 1.5 * d], [1.05 * d, 0.3 * d, 1.6 * d], [5 * d, 0.0, 0.5 * d - 1e-6]]),
        0.5 * d,
        p,
        v=np.array([[0.5, 0.0, -0.1], [-0.5, 0.1, -0.2], [0.0, 0.0, 0.0]]) * s,
        w=np.array([[0.0, 0.0, 200.0], [50.0, 0.0, 0.0], [0.0, 0.0, 0.0]]) * s,
    )
    b.add_plane((0, 0, 0), (0, 0, 1), w)
    dt = 0.05 * wd.rayleigh_time(0.5 * d, 2500.0, 1e7, 0.3) / s
    return wd.Simulation(b.finalize(device), dt=dt, config=wd.SimulationConfig(damping=0.0))


def test_similarity_of_the_contact_law(device):
    """(E, g, dt) and (lambda E, lambda g, dt / sqrt(lambda)): the same positions step by step,
    velocities and spins x sqrt(lambda), forces x lambda. Tolerance: velocities are float32, and
    the kick (f/m + g) dt/2 ~ 2e-5 m/s is rounded to the ulp of v (6e-8 at 0.5 m/s), differently
    in the two systems: up to 3e-3 relative per kick, systematic in free flight, so positions
    drift apart quadratically in time (measured 1.1e-4 d after 3000 steps, velocities and spins
    5e-4 relative) - asserted 1e-3 d and 3e-3 relative. A missing scaling (tangential stiffness, damping, friction) changes
    the collision outcome by O(1)."""
    a = _few_beads(device, 1.0)
    c = _few_beads(device, LAMBDA)
    d = 2e-3
    saw = {"pair": 0, "wall": 0}
    for _ in range(300):
        a.run(10)
        c.run(10)
        dg = a.diagnostics()
        saw["pair"] += dg["contacts_particle"] > 0
        saw["wall"] += dg["contacts_wall"] > 0
        assert np.abs(a.positions() - c.positions()).max() < 1e-3 * d
    assert saw["pair"] > 0 and saw["wall"] > 0  # both kinds of contact happened
    s = math.sqrt(LAMBDA)
    np.testing.assert_allclose(c.velocities() / s, a.velocities(), rtol=3e-3, atol=1e-5)
    np.testing.assert_allclose(c.angular_velocities() / s, a.angular_velocities(), rtol=3e-3, atol=1e-2)
    np.testing.assert_allclose(c.forces() / LAMBDA, a.forces(), rtol=3e-3, atol=1e-8)


def test_set_material_and_gravity_give_the_scaled_system(device):
    """The same scaling applied at run time with set_material / set_gravity / set_dt gives the
    system built scaled: bitwise in positions after 2000 steps."""
    built = _few_beads(device, LAMBDA)
    a = _few_beads(device, 1.0)
    for k in range(2):
        a.set_material(k, E=a.control.materials.materials[k].E * LAMBDA)
    a.set_gravity((0.0, 0.0, -STANDARD_GRAVITY * LAMBDA))
    a.set_dt(built.dt.numpy()[0])
    st = a.get_state()
    s = np.float32(math.sqrt(LAMBDA))
    st["particle_v"] = st["particle_v"] * s
    st["particle_w"] = st["particle_w"] * s
    a.load_state(st)
    built.run(2000)
    a.run(2000)
    # not bitwise: the scaled initial velocities are rounded twice; 1e-6 d
    assert np.abs(a.positions() - built.positions()).max() < 1e-6 * 2e-3


def test_gravity_and_material_setters_reach_a_captured_graph(device):
    """set_gravity / set_material between graph replays: a free-falling bead accelerates at the
    new g (v = g t exactly for constant g in velocity Verlet)."""
    mats = wd.MaterialTable()
    p = mats.add(wd.Material("p", 1e7, 0.3, 2500.0))
    mats.set_pair(p, p, e=0.5, mu=0.5)
    bld = wd.ModelBuilder(mats)
    bld.add_particles(np.array([[0.0, 0.0, 1.0]]), 1e-3, p)
    sim = wd.Simulation(bld.finalize(device), dt=1e-4, config=wd.SimulationConfig(check_every=50))
    sim.run(100)
    sim.set_gravity((0.0, 0.0, -2.0))
    sim.run(100)
    # v = -9.81 * 0.01 - 2.0 * 0.01 (float32 velocity: tolerance 1e-5 relative)
    assert sim.velocities()[0, 2] == pytest.approx(-0.1181, rel=1e-5)
    assert sim.gravity[2] == pytest.approx(-2.0)
    with pytest.raises(wd.ConfigError, match="gravity"):
        sim.set_gravity((0.0, float("nan"), 0.0))
    with pytest.raises(wd.ConfigError, match="rigid"):
        sim.set_material(p, E=math.inf)


@pytest.fixture(scope="module")
def stiffened(tmp_path_factory, device):
    """scenarios/small/tiny.yaml filled at E / 20 and stiffened, stopped before rotating."""
    with open(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenarios", "small", "tiny.yaml")) as fh:
        data = yaml.safe_load(fh)
    data["beads"]["E"] = 1e8
    data["fill"] = {"E_during_fill": 5e6, "mu_during_pour": 0.0}
    path = tmp_path_factory.mktemp("stiffen") / "tiny_stiff.yaml"
    path.write_text(yaml.safe_dump(data))
    run = Runner(Scenario.from_yaml(str(path)), str(path.with_suffix(".h5")), device=device)
    run.write_header()
    out = {}
    for stage in ("pour_below", "place_cylinder", "pour_above", "settle"):
        run.run_stage(stage)
    out["soft_overlap"] = _median_overlap(run.sim)
    out["soft_x"] = run.sim.positions()
    run.run_stage("stiffen")
    out["stiff_overlap"] = _median_overlap(run.sim)
    out["run"] = run
    return out


def _median_overlap(sim):
    """Median bead-bead overlap [m] of the contacts of the packing."""
    x = sim.positions()
    pairs = sim.neighbor_pairs()
    r = sim.model.particle_radius_host
    o = r[pairs[:, 0]] + r[pairs[:, 1]] - np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    return float(np.median(o[o > 0]))


def test_stiffen_stage_reaches_the_stiff_equilibrium(stiffened):
    run = stiffened["run"]
    sim = run.sim
    lam = 1e8 / 5e6
    # material and step restored, gravity back to g
    assert sim.control.materials.materials[run.app.bead].E == 1e8
    assert sim.dt.numpy()[0] == pytest.approx(run.der.dt)
    assert sim.gravity[2] == pytest.approx(-STANDARD_GRAVITY, rel=1e-6)
    # static Hertz overlaps under the same loads scale as E^(-2/3): delta_stiff / delta_soft = lambda^(-2/3)
    # = 0.1357 (measured on the median overlap: 0.148; tolerance 15 %: contacts rearrange while
    # gravity is lowered, and the side wall ends up pulling the bed down with 0.15 W, so the
    # loads are not exactly the same)
    ratio = stiffened["stiff_overlap"] / stiffened["soft_overlap"]
    assert ratio == pytest.approx(lam ** (-2 / 3), rel=0.15), (ratio, lam ** (-2 / 3))
    # equilibrium: floor + wall carry the weight of the beads (the stirrer is at rest and carries
    # part of it too) to 1 %, and the packing is at rest
    n = sim.model.particle_count
    weight = float(sim.model.particle_mass_host.sum()) * STANDARD_GRAVITY
    fz_mesh = sim.mesh_force_torque(0)[0][2]
    support = -sim.wall_forces()[:, 2].sum() - fz_mesh
    assert support == pytest.approx(weight, rel=0.01)
    assert sim.kinetic_energy() / n < run.der.settle_ke_per_bead
    # the beads barely moved: the stiff bed expanded by the difference of the overlaps (< 0.05 d)
    disp = np.linalg.norm(sim.positions() - stiffened["soft_x"], axis=1)
    assert np.median(disp) < 0.05 * run.d
