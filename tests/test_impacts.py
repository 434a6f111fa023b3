"""Binary collisions against Hertz theory (docs/physics.md section 6, Chung & Ooi 2011 tests 1, 2, 4)."""

import math

import pytest
from util import one_material, pair_overlap

import warpdem as wd
from warpdem.engine.materials import hertz_contact_time, hertz_max_overlap


def _pair_impact(device, E, nu, rho, R, v, e=1.0, mu=0.0, steps_per_contact=1000):
    mats, p, _ = one_material(E, nu, rho, e, mu)
    b = wd.ModelBuilder(mats, gravity=(0, 0, 0))
    gap = 1e-3 * R
    b.add_particle((-R - gap, 0.0, 0.0), R, p, v=(v, 0, 0))
    b.add_particle((R + gap, 0.0, 0.0), R, p, v=(-v, 0, 0))
    eff = mats.effective(p, p)
    m = rho * 4 / 3 * math.pi * R**3
    tc = hertz_contact_time(eff["y_eff"], R / 2, m / 2, 2 * v)
    dt = tc / steps_per_contact
    sim = wd.Simulation(b.finalize(device), dt=dt)
    return sim, eff, m, dt, tc, gap


def _measure_pair(sim, R, dt, steps):
    dmax, fmax, n_in = 0.0, 0.0, 0
    for _ in range(steps):
        sim.run(1)
        d = pair_overlap(sim, R, R)
        if d > 0:
            n_in += 1
        dmax = max(dmax, d)
        fmax = max(fmax, abs(sim.forces()[0, 0]))
    return dmax, fmax, n_in * dt


def test_hertz_pair_impact_chung_ooi_test1(device):
    # Chung & Ooi test 1: glass pair E 4.8e10, nu 0.2, 2800 kg/m3, R 10 mm, each at 10 m/s:
    # delta_max = 274 um, F_max = 10.70 kN, t_c = 40.3 us. Tolerance 2 % (issue); dt = t_c/1000
    # resolves t_c to 0.1 % and delta_max to (pi/1000)^2.
    R, v = 0.01, 10.0
    sim, eff, m, dt, tc, gap = _pair_impact(device, 4.8e10, 0.2, 2800.0, R, v)
    steps = int((gap * 2 / (2 * v) + 1.3 * tc) / dt)
    dmax, fmax, t_in = _measure_pair(sim, R, dt, steps)
    assert dmax == pytest.approx(274e-6, rel=0.02)
    assert fmax == pytest.approx(10.70e3, rel=0.02)
    assert t_in == pytest.approx(40.3e-6, rel=0.02)
    # and the closed forms with the effective quantities themselves, tighter: 0.3 %
    assert dmax == pytest.approx(hertz_max_overlap(eff["y_eff"], R / 2, m / 2, 2 * v), rel=3e-3)
    assert t_in == pytest.approx(tc, rel=3e-3)


def test_hertz_sphere_on_rigid_plane_chung_ooi_test2(device):
    # Chung & Ooi test 2: Al sphere E 7.0e10, nu 0.3, 2699 kg/m3, R 0.1 m at 0.2 m/s on a rigid
    # plane: delta_max 49.7 um, F_max 11.37 kN, t_c 732 us (Y* = E/(1-nu^2), R* = R, m* = m). 2 %.
    R, v = 0.1, 0.2
    mats, p, w = one_material(7.0e10, 0.3, 2699.0, 1.0, 0.0)
    b = wd.ModelBuilder(mats, gravity=(0, 0, 0))
    b.add_particle((0, 0, R + 1e-6), R, p, v=(0, 0, -v))
    b.add_plane((0, 0, 0), (0, 0, 1), w)
    eff = mats.effective(p, w)
    m = 2699.0 * 4 / 3 * math.pi * R**3
    tc = hertz_contact_time(eff["y_eff"], R, m, v)
    dt = tc / 1000
    sim = wd.Simulation(b.finalize(device), dt=dt)
    dmax = fmax = 0.0
    n_in = 0
    for _ in range(int(1.2 * tc / dt) + 10):
        sim.run(1)
        d = R - sim.positions()[0, 2]
        n_in += d > 0
        dmax = max(dmax, d)
        fmax = max(fmax, sim.forces()[0, 2])
    assert dmax == pytest.approx(49.7e-6, rel=0.02)
    assert fmax == pytest.approx(11.37e3, rel=0.02)
    assert n_in * dt == pytest.approx(732e-6, rel=0.02)
    # the wall felt the reaction of the last step's contact force (balance to float32)
    assert sim.velocities()[0, 2] == pytest.approx(v, rel=1e-4)  # e = 1 rebound


@pytest.mark.parametrize("e", [0.3, 0.6, 0.9])
@pytest.mark.parametrize("target", ["particle", "wall"])
def test_restitution(device, e, target):
    # docs/physics.md 2: with LIGGGHTS damping and no force clipping the restitution equals the input e;
    # measured within 1 % (dt = t_c/200: time-discretisation error ~1e-4).
    R, v, E, nu, rho = 0.75e-3, 0.5, 1.5e9, 0.45, 2500.0
    mats, p, w = one_material(E, nu, rho, e, 0.5)
    b = wd.ModelBuilder(mats, gravity=(0, 0, 0))
    m = rho * 4 / 3 * math.pi * R**3
    if target == "particle":
        b.add_particle((-R - 1e-7, 0, 0), R, p, v=(v, 0, 0))
        b.add_particle((R + 1e-7, 0, 0), R, p, v=(-v, 0, 0))
        eff = mats.effective(p, p)
        tc = hertz_contact_time(eff["y_eff"], R / 2, m / 2, 2 * v)
    else:
        b.add_particle((0, 0, R + 1e-7), R, p, v=(0, 0, -v))
        b.add_plane((0, 0, 0), (0, 0, 1), w)
        eff = mats.effective(p, w)
        tc = hertz_contact_time(eff["y_eff"], R, m, v)
    dt = tc / 200
    sim = wd.Simulation(b.finalize(device), dt=dt)
    sim.run(int(2.0 * tc / dt))
    vel = sim.velocities()
    v_out = vel[1, 0] if target == "particle" else vel[0, 2]
    assert v_out / v == pytest.approx(e, rel=0.01)


def test_energy_conserved_elastic_frictionless(device):
    # docs/physics.md 6: e = 1, mu = 0, g = 0: kinetic + elastic energy, elastic = (8/15) Y* sqrt(R*) delta^2.5,
    # conserved to 1e-4 over a collision (velocity Verlet, dt = t_c/500: error ~ (dt/t_c)^2).
    R, v = 0.01, 1.0
    sim, eff, m, dt, tc, gap = _pair_impact(device, 4.8e10, 0.2, 2800.0, R, v, steps_per_contact=500)
    e0 = sim.kinetic_energy()
    worst = 0.0
    seen_contact = False
    for _ in range(int((gap / v + 1.2 * tc) / dt)):
        sim.run(1)
        d = max(pair_overlap(sim, R, R), 0.0)
        seen_contact |= d > 0
        total = sim.kinetic_energy() + 8 / 15 * eff["y_eff"] * math.sqrt(R / 2) * d**2.5
        worst = max(worst, abs(total - e0) / e0)
    assert seen_contact
    assert worst < 1e-4


@pytest.mark.parametrize("regime,e,f", [("sliding", 1.0, 2.0), ("sliding", 0.9, 1.5), ("rolling", 0.6, 0.3)])
def test_oblique_impact_on_plane(device, regime, e, f):
    # docs/physics.md 6 (Chung & Ooi test 4), rigid limit, no initial spin, sphere on a rigid plane:
    # sliding when v_t0/v_n0 >= (7/2) mu (1+e): dv_t = mu (1+e) v_n0, omega = (5/2) mu (1+e) v_n0 / R,
    # within 2 %. Otherwise the rigid sphere leaves rolling with v_t = (5/7) v_t0.
    # In both regimes the tangential impulse spins the sphere about its centre with lever arm
    # R - delta/2: I dw = R m dv_t (1 + O(delta/R)), i.e. w R = (5/2)(v_t0 - v_t), checked to 2 %.
    # Notes on the LIGGGHTS law: (i) friction acts on |F_n| including the tensile tail of the
    # damped force, so for e < 1 the sliding impulse exceeds mu (1+e) m v_n0 (by 9 % at e = 0.6;
    # 0.4 % at e = 0.9, hence the e values here). (ii) The tangential spring is compliant, so the
    # rolling regime leaves with a spring-driven spin overshoot (Maw, Barber & Fawcett 1976):
    # 0.731 v_t0 against the rigid 0.714 here; asserted to 5 %, not 2 %.
    R, vn0, mu = 0.01, 1.0, 0.3
    vt0 = f * (7 / 2) * mu * (1 + e) * vn0
    mats, p, w = one_material(7.0e10, 0.3, 2699.0, e, mu)
    b = wd.ModelBuilder(mats, gravity=(0, 0, 0))
    b.add_particle((0, 0, R + 1e-6), R, p, v=(vt0, 0, -vn0))
    b.add_plane((0, 0, 0), (0, 0, 1), w)
    eff = mats.effective(p, w)
    m = 2699.0 * 4 / 3 * math.pi * R**3
    tc = hertz_contact_time(eff["y_eff"], R, m, vn0)
    dt = tc / 500
    sim = wd.Simulation(b.finalize(device), dt=dt)
    sim.run(int(2 * tc / dt))
    vx = sim.velocities()[0, 0]
    wy = sim.angular_velocities()[0, 1]
    assert sim.velocities()[0, 2] == pytest.approx(e * vn0, rel=0.01)
    assert wy * R == pytest.approx(2.5 * (vt0 - vx), rel=0.02)
    if regime == "sliding":
        assert vt0 - vx == pytest.approx(mu * (1 + e) * vn0, rel=0.02)
        assert wy == pytest.approx(2.5 * mu * (1 + e) * vn0 / R, rel=0.02)
    else:
        assert vx == pytest.approx(5 / 7 * vt0, rel=0.05)
