"""Sphere-triangle-mesh contacts against closed forms (docs/physics.md sections 2 and 6).

A bead touching a triangulated surface must feel the same single Hertz-Mindlin contact as on
the analytic surface, whatever triangle feature (face, edge, vertex) it sits over: one
contact per flat face (coplanar triangles share one contact and one tangential spring), one
per sharp edge or corner. Against a rigid mesh R* = r and m* = m (as for a wall).

Units SI. Soft millimetre beads (E = 1e7 Pa) keep the step count small.
"""

import math

import numpy as np
import pytest
import warp as wp

import warpdem as wd
from warpdem.engine.materials import STANDARD_GRAVITY, hertz_contact_time, hertz_max_overlap

wp.config.log_level = wp.LOG_WARNING

R = 1e-3  # bead radius [m]
E_BEAD, NU, RHO = 1e7, 0.3, 2500.0
G = STANDARD_GRAVITY


def _materials(e, mu, E=E_BEAD, nu=NU):
    mats = wd.MaterialTable()
    bead = mats.add(wd.Material("bead", E, nu, RHO))
    wall = mats.add(wd.Material("wall", math.inf, nu))  # rigid mesh / plane
    mats.set_pair(bead, bead, e=e, mu=mu)
    mats.set_pair(bead, wall, e=e, mu=mu)
    return mats, bead, wall


def _y_eff(mats, a, b):
    return mats.effective(a, b)["y_eff"]


def _hertz_static_overlap(m, weight_factor, y_eff, r=R):
    # F = (4/3) Y* sqrt(R) delta^1.5 = W  ->  delta = (3 W / (4 Y* sqrt(R)))^(2/3)
    return (3.0 * m * G * weight_factor / (4.0 * y_eff * math.sqrt(r))) ** (2.0 / 3.0)


# ------------------------------------------------------------------------------------------
# 1. A bead at rest over each kind of triangle feature: one contact, Hertz overlap
# ------------------------------------------------------------------------------------------

# rectangle +-6 mm, 6 x 6 quads of 2 mm; vertex (0, 0) has 8 triangles with alternating
# diagonals, (-2 mm, 0) has 4, and (0, 0) has 6 without alternation.
REST_CASES = {
    "face": ((0.7e-3, 1.4e-3), True, None),
    "edge": ((1.0e-3, 0.0), True, None),  # midpoint of an axis-parallel edge
    "diagonal": ((1.0e-3, 1.0e-3), True, None),  # quad centre, on its diagonal
    "vertex8": ((0.0, 0.0), True, 8),
    "vertex4": ((-2.0e-3, 0.0), True, 4),
    "vertex6": ((0.0, 0.0), False, 6),
}


def _rest_on(device, surface, xy, mats, bead, wall, z0, alternate=True, steps=3000):
    b = wd.ModelBuilder(mats)
    b.add_particle((xy[0], xy[1], z0), R, bead)
    if surface == "mesh":
        b.add_mesh(wd.rectangle((0, 0, 0), (6e-3, 0, 0), (0, 6e-3, 0), 6, 6, alternate_diagonals=alternate), wall)
    else:
        b.add_plane((0, 0, 0), (0, 0, 1), wall)
    model = b.finalize(device)
    mat = mats.materials[bead]
    dt = 0.1 * wd.rayleigh_time(R, RHO, mat.E, mat.nu)
    sim = wd.Simulation(model, dt)
    sim.run(steps)
    fz = []
    for _ in range(20):
        sim.run(1)
        fz.append(sim.forces()[0].copy())
    return sim, np.array(fz), float(model.particle_mass_host[0])


@pytest.mark.parametrize("case", list(REST_CASES))
def test_bead_rests_on_one_contact(device, case):
    xy, alternate, valence = REST_CASES[case]
    if valence is not None:  # the premise: that many triangles meet at this vertex
        mesh = wd.rectangle((0, 0, 0), (6e-3, 0, 0), (0, 6e-3, 0), 6, 6, alternate_diagonals=alternate)
        vtx = int(np.argmin(np.linalg.norm(mesh.vertices[:, :2] - xy, axis=1)))
        start = mesh.topology()["vertex_tri_start"]
        assert start[vtx + 1] - start[vtx] == valence
    mats, bead, wall = _materials(e=0.5, mu=0.5)
    y = _y_eff(mats, bead, wall)
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    d_h = _hertz_static_overlap(m, 1.0, y)
    # released with half the equilibrium overlap; contact damping (e = 0.5, damping ratio
    # ~0.2 at omega_n ~ 6e3 rad/s) settles it in ~1 ms, the run lasts 3000 dt = 26 ms
    sim, f, m = _rest_on(device, "mesh", xy, mats, bead, wall, R - 0.5 * d_h, alternate)
    mg = m * G
    # one contact: F_z = m g to 1e-5 (float32 forces: ~2e-7). Two contacts at the same depth
    # would each carry m g / 2 at delta = 2^(-2/3) delta_H = 0.63 delta_H.
    assert np.max(np.abs(f[:, 2] / mg - 1.0)) < 1e-5
    assert np.max(np.abs(f[:, :2])) < 1e-6 * mg
    assert np.max(np.abs(sim.torques()[0])) < 1e-6 * mg * R
    # equilibrium overlap delta_H = (3 m g / (4 Y* sqrt(R)))^(2/3) to 1e-4 (measured ~1e-8)
    delta = R - sim.positions()[0, 2]
    assert delta == pytest.approx(d_h, rel=1e-4)
    # the reaction on the mesh is -m g (Newton's third law through mesh_force_torque)
    fm, _ = sim.mesh_force_torque(0)
    assert fm[2] == pytest.approx(-f[-1, 2], rel=1e-6)


# ------------------------------------------------------------------------------------------
# 2. Sliding then rolling across many triangles; drops onto edges and vertices
# ------------------------------------------------------------------------------------------

ROLL_V0 = np.array([0.08, 0.03, 0.0])  # initial velocity [m/s], no spin: slides first
ROLL_MU = 0.3
ROLL_T = 0.1  # [s]


def _roll(device, surface):
    mats, bead, wall = _materials(e=0.5, mu=ROLL_MU)
    y = _y_eff(mats, bead, wall)
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    d_h = _hertz_static_overlap(m, 1.0, y)
    b = wd.ModelBuilder(mats)
    x0 = np.array([-4e-3, -2e-3, R - d_h])  # released at the equilibrium overlap
    b.add_particle(x0, R, bead, v=ROLL_V0)
    if surface == "mesh":  # 20 x 20 quads of 1 mm over +-10 mm: 800 triangles
        b.add_mesh(wd.rectangle((0, 0, 0), (10e-3, 0, 0), (0, 10e-3, 0), 20, 20), wall)
    else:
        b.add_plane((0, 0, 0), (0, 0, 1), wall)
    model = b.finalize(device)
    dt = 0.1 * wd.rayleigh_time(R, RHO, E_BEAD, NU)
    sim = wd.Simulation(model, dt)
    fz = []
    for _ in range(int(round(ROLL_T / dt))):
        sim.run(1)
        fz.append(sim.forces()[0, 2])
    m = float(model.particle_mass_host[0])
    return {
        "x0": x0,
        "x": sim.positions()[0],
        "v": sim.velocities()[0],
        "w": sim.angular_velocities()[0],
        "fz": np.array(fz),
        "m": m,
        "d_h": d_h,
        "t": sim.time,
        "rebuilds": sim.rebuilds,
    }


@pytest.fixture(scope="module")
def rolling(device):
    return {s: _roll(device, s) for s in ("mesh", "plane")}


def test_sliding_then_rolling_on_triangles_closed_form(rolling):
    r = rolling["mesh"]
    m, c = r["m"], R - 0.5 * r["d_h"]  # lever arm of the contact: c = r - delta/2
    inertia = 0.4 * m * R**2
    v0 = np.linalg.norm(ROLL_V0)
    u = ROLL_V0 / v0
    # slide with friction mu m g until v = c w; angular momentum about the contact line,
    # m c v + I w, is conserved whatever the friction history (all tangential forces act at
    # the contact point), so v_f = v0 / (1 + I / (m c^2)) (= 5/7 v0 for c = R), along v0.
    # Tolerance 1e-4 (float32 forces; the velocities add in float64).
    v_f = v0 / (1.0 + inertia / (m * c * c))
    assert r["v"] == pytest.approx(v_f * u, abs=1e-4 * v_f)
    assert r["w"] == pytest.approx(np.cross([0.0, 0.0, 1.0], v_f * u) / c, abs=1e-4 * v_f / c)
    # position: t_s = (v0 - v_f) / (mu g), s(t) = v0 t_s - mu g t_s^2 / 2 + v_f (t - t_s).
    # At t = 0 the set-up force evaluation (dt = 0, spring 0) applies the tangential damping
    # -gamma_t v_t uncapped for one half step (LIGGGHTS caps only k_t s): -8e-4 m/s, which
    # shifts s by ~7 um. Tolerance 1e-5 m out of 6 mm.
    t_s = (v0 - v_f) / (ROLL_MU * G)
    s = v0 * t_s - 0.5 * ROLL_MU * G * t_s**2 + v_f * (r["t"] - t_s)
    assert r["x"] == pytest.approx(r["x0"] + s * u, abs=1e-5)
    assert r["rebuilds"] > 10  # it really moved across the mesh (~4 mm, 1 mm triangles)
    # no bumps at edge crossings: max |F_z - m g| over every step < 1e-5 m g (float32: 2e-7)
    assert np.max(np.abs(r["fz"] / (m * G) - 1.0)) < 1e-5


def test_rolling_on_triangles_matches_analytic_plane(rolling):
    a, p = rolling["mesh"], rolling["plane"]
    # same trajectory on 800 triangles as on the analytic plane (which has no edges): both
    # compute delta = r - z in float64, so the runs agree to float32 rounding, 1e-6 relative
    vn = np.linalg.norm(p["v"])
    assert np.max(np.abs(a["v"] - p["v"])) < 1e-6 * vn
    assert np.max(np.abs(a["w"] - p["w"])) < 1e-6 * np.linalg.norm(p["w"])
    assert np.max(np.abs(a["x"] - p["x"])) < 1e-6 * vn * ROLL_T
    assert np.max(np.abs(p["fz"] / (p["m"] * G) - 1.0)) < 1e-5


DROP_CASES = {"face": (0.7e-3, 1.4e-3), "edge": (1.0e-3, 0.0), "diagonal": (1.0e-3, 1.0e-3), "vertex8": (0.0, 0.0)}


def _drop(device, surface, xy, e, v0=0.2):
    mats, bead, wall = _materials(e=e, mu=0.3)
    y = _y_eff(mats, bead, wall)
    b = wd.ModelBuilder(mats, gravity=(0.0, 0.0, 0.0))
    gap = 0.05 * R
    b.add_particle((xy[0], xy[1], R + gap), R, bead, v=(0.0, 0.0, -v0))
    if surface == "mesh":
        b.add_mesh(wd.rectangle((0, 0, 0), (6e-3, 0, 0), (0, 6e-3, 0), 6, 6), wall)
    else:
        b.add_plane((0, 0, 0), (0, 0, 1), wall)
    model = b.finalize(device)
    m = float(model.particle_mass_host[0])
    tc = hertz_contact_time(y, R, m, v0)
    sim = wd.Simulation(model, tc / 100)
    fmax = 0.0
    for _ in range(int((gap / v0 + 2.0 * tc) / (tc / 100))):
        sim.run(1)
        fmax = max(fmax, sim.forces()[0, 2])
    return sim.velocities()[0], fmax


@pytest.fixture(scope="module")
def plane_drop(device):
    return _drop(device, "plane", (0.3e-3, 0.1e-3), e=0.5)


@pytest.mark.parametrize("case", list(DROP_CASES))
def test_drop_on_edge_or_vertex_rebounds_as_on_plane(device, plane_drop, case):
    e, v0 = 0.5, 0.2
    v, fmax = _drop(device, "mesh", DROP_CASES[case], e=e, v0=v0)
    vp, fmax_p = plane_drop
    # normal restitution = e (docs/physics.md section 2); at dt = t_c/100 the discrete contact
    # gives e to ~1.2e-3 (measured; converges to ~4e-4 at t_c/800): tolerance 2e-3
    assert v[2] / v0 == pytest.approx(e, rel=2e-3)
    # and the same as on the analytic plane to 1e-5 (plane's float32 gap rounding: 2e-6)
    assert v[2] == pytest.approx(vp[2], rel=1e-5)
    assert fmax == pytest.approx(fmax_p, rel=1e-5)  # one contact: the same peak force
    assert np.max(np.abs(v[:2])) < 1e-9 * v0  # straight rebound


# ------------------------------------------------------------------------------------------
# 3. Incline: rolling without slip across triangle edges (tangential history hand-over)
# ------------------------------------------------------------------------------------------


def _incline(device, cfg, theta, mu):
    mats, bead, wall = _materials(e=0.5, mu=mu)
    y = _y_eff(mats, bead, wall)
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    d_h = _hertz_static_overlap(m, math.cos(theta), y)
    u = np.array([math.cos(theta), 0.0, -math.sin(theta)])  # down the slope
    side = np.array([0.0, 1.0, 0.0])
    n = np.cross(u, side)  # plane normal (sin, 0, cos)
    b = wd.ModelBuilder(mats)
    # tilted 20 mm square of 40 x 40 quads (0.5 mm, half the bead radius): 3200 triangles
    b.add_mesh(wd.rectangle((0, 0, 0), 10e-3 * u, 10e-3 * side, 40, 40), wall)
    # two beads on separate lanes (cells), so that alternate_sort swaps their storage slots
    for y_lane in (-4e-3, 4e-3):
        b.add_particle(-6.863e-3 * u + y_lane * side + (R - d_h) * n, R, bead)
    model = b.finalize(device)
    dt = 0.15 * wd.rayleigh_time(R, RHO, E_BEAD, NU)
    sim = wd.Simulation(model, dt, cfg)
    sim.run(int(0.01 / dt))  # let the tangential spring load (transient ~1 ms)
    t1, v1 = sim.time, sim.velocities() @ u
    orders, slip = set(), []
    for _ in range(40):
        sim.run(int(0.08 / dt / 40))
        orders.add(tuple(sim.state.particle_id.numpy().tolist()))
        # slip velocity of the contact point, v - c w (c = r - delta/2), sampled 40 times
        slip.append(sim.velocities() @ u - (sim.angular_velocities() @ side) * (R - 0.5 * d_h))
    t2, v2 = sim.time, sim.velocities() @ u
    dist = (sim.positions() - model.initial_x) @ u
    return (v2 - v1) / (t2 - t1), v2, np.array(slip), dist, orders


def test_incline_rolls_without_slip_across_edges(device):
    theta, mu = math.radians(20.0), 0.5
    assert math.tan(theta) < 3.5 * mu  # rolling regime (docs/physics.md section 6)
    a_roll = 5.0 / 7.0 * G * math.sin(theta)  # a = (5/7) g sin(theta)
    runs = {}
    for name, cfg in (
        ("default", wd.SimulationConfig()),
        ("forced", wd.SimulationConfig(force_rebuild_every=3, alternate_sort=True)),
    ):
        a, v, slip, dist, orders = _incline(device, cfg, theta, mu)
        runs[name] = a
        # a = (5/7) g sin(theta) within 1e-3 (brief: 1 %). The lever arm r - delta/2 instead of
        # r shifts it by -1e-4; sliding would give g (sin - mu cos) = -0.04 g.
        assert a == pytest.approx(np.full(2, a_roll), rel=1e-3)
        # no slip: |v - c w| < 1e-5 v at all 40 samples (measured 4e-8 v). A spring lost at
        # each edge crossing (or carried to the wrong storage slot at a rebuild) reloads
        # through slip: 1e-4..1e-3 v, and the acceleration alone would not show it (< 1e-3).
        assert np.max(np.abs(slip)) < 1e-5 * np.max(v)
        assert np.all(dist > 8e-3)  # crossed ~16 quads (0.5 mm) of the same flat face
        if name == "forced":
            assert len(orders) == 2  # storage slots really swapped between rebuilds
    # forced rebuilds every 3 steps with slot swaps give the same acceleration (1e-6)
    assert runs["forced"] == pytest.approx(runs["default"], rel=1e-6)


# ------------------------------------------------------------------------------------------
# 4. Rotating mesh: a bead on a turntable
# ------------------------------------------------------------------------------------------


def test_bead_on_turntable(device):
    """Ball rolling without slip on a turntable turning at Omega(t) about z (no rolling
    resistance in this contact law): from no-slip v + c z x w = Omega z x r and I dw/dt =
    -c z x F, m dv/dt = F, one gets dv/dt = (2/7)(Omega' z x r + Omega z x v). Started at rest
    with Omega(0) = 0, the exact solution is v = (2/7) Omega z x r: the bead circles the disc
    centre at constant radius at 2/7 of the disc's rate (it does NOT co-rotate; v = Omega z x r
    is no solution for r != 0). The friction force on the bead is then
    F = (2/7) m Omega' z x r - (4/49) m Omega^2 r, the torque on the disc about z is
    tau_z = -(r x F)_z = -(2/7) m Omega' r^2, and the force on the disc is -F - m g z."""
    mats, bead, wall = _materials(e=0.5, mu=0.8)
    y = _y_eff(mats, bead, wall)
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    d_h = _hertz_static_overlap(m, 1.0, y)
    r0 = 15e-3
    b = wd.ModelBuilder(mats)
    b.add_particle((r0, 0.0, R - d_h), R, bead)
    b.add_mesh(wd.disc(30e-3, 64), wall, pivot=(0, 0, 0), axis=(0, 0, 1), omega=0.0)  # fan of 64
    model = b.finalize(device)
    m = float(model.particle_mass_host[0])
    dt = 0.15 * wd.rayleigh_time(R, RHO, E_BEAD, NU)
    sim = wd.Simulation(model, dt)
    alpha, n_ramp = 100.0, int(round(0.1 / dt))  # Omega' [rad/s^2]; ramp to 10 rad/s in 0.1 s
    # no slip needs |F| < mu m g: (2/7) alpha r0 = 0.43 and (4/49) Omega^2 r0 = 0.12 << 7.8 m/s^2
    phi = 0.0  # bead's angle about the axis: integral of (2/7) Omega dt
    tz = []
    for k in range(n_ramp):
        omega = alpha * (k + 0.5) * dt  # Omega updated every step: a continuous ramp
        sim.set_mesh_motion(0, omega=omega)
        sim.run(1)
        phi += 2.0 / 7.0 * omega * dt
        if k >= n_ramp // 2:
            tz.append(sim.mesh_force_torque(0)[1][2])
    x, f = sim.positions()[0], sim.forces()[0]
    fm, tm = sim.mesh_force_torque(0)
    rr = math.hypot(x[0], x[1])
    # torque balance on the disc, exact by construction: tau_z = -(r x F_bead)_z, and the
    # force on the disc is minus the force on the bead (float32 force vs float64 sums: 1e-6)
    assert tm[2] == pytest.approx(-np.cross(x, f)[2], rel=1e-5)
    assert fm == pytest.approx(-f, rel=1e-6, abs=1e-6 * m * G)
    # vertical equilibrium: the disc carries the weight, F_z = -m g to 1e-4
    assert fm[2] == pytest.approx(-m * G, rel=1e-4)
    # closed form tau_z = -(2/7) m Omega' r^2 (mean of the second half of the ramp) to 1 %
    assert np.mean(tz) == pytest.approx(-2.0 / 7.0 * m * alpha * r0**2, rel=1e-2)
    # hold Omega, let the bead go round across the fan's edges (0.1 rad per triangle)
    omega = alpha * n_ramp * dt
    sim.set_mesh_motion(0, omega=omega)
    n_hold = int(round(0.1 / dt))
    sim.run(n_hold // 2)
    f_dev = []  # every step: the friction force stays the steady centripetal one at fan edges
    for _ in range(n_hold - n_hold // 2):
        sim.run(1)
        x, f = sim.positions()[0], sim.forces()[0]
        f_dev.append(np.linalg.norm(f[:2] + 4.0 / 49.0 * m * omega**2 * x[:2]))
    phi += 2.0 / 7.0 * omega * n_hold * dt
    x, v, f = sim.positions()[0], sim.velocities()[0], sim.forces()[0]
    fm, tm = sim.mesh_force_torque(0)
    rr = math.hypot(x[0], x[1])
    assert phi > 0.4  # crossed 4+ triangles of the fan
    # constant radius (to 1e-4: the elastic contact's creep is ~4e-5) and angle = int (2/7) Omega
    assert rr == pytest.approx(r0, rel=1e-4)
    assert math.atan2(x[1], x[0]) == pytest.approx(phi, rel=2e-3)
    # v = (2/7) Omega z x r to 2e-3 (measured 6e-4); co-rotation would be off by 250 %
    v_th = 2.0 / 7.0 * omega * np.cross([0.0, 0.0, 1.0], x)
    assert np.linalg.norm(v - v_th) < 2e-3 * np.linalg.norm(v_th)
    # constant Omega: the disc feels the reaction of the centripetal force, +(4/49) m Omega^2 r
    # radially outward (1 %), no torque about the axis, and the weight
    radial = np.array([x[0], x[1], 0.0]) / rr
    f_c = 4.0 / 49.0 * m * omega**2 * rr
    assert fm @ radial == pytest.approx(f_c, rel=1e-2)
    assert abs(tm[2]) < 1e-2 * f_c * rr
    # at every step of the last 50 ms (two fan edges crossed): |F_h - F_c| < 2 % F_c; a
    # spring lost at an edge would drop the friction to zero and reload it over ~1 ms
    assert max(f_dev) < 2e-2 * f_c
    assert fm[2] == pytest.approx(-m * G, rel=1e-4)


@pytest.mark.parametrize("surface", ["mesh", "plane"])
def test_angular_momentum_balances_at_the_contact_point(device, surface):
    # An oblique, spinning impact on a tilted surface (mu = 0.3: sticks, then slides): at every
    # step in contact the torque on the surface about a point p balances the bead's, its torque
    # about its centre plus (x - p) x F, to float32 rounding (1e-6 of r |F|, measured 8e-8): the surface's
    # torque takes the bead's contact point, r - delta/2 from its centre. Another point, the
    # wall surface at r - delta, would leave (delta/2) n x F_t, 2e-3 of r |F| here.
    mats, bead, wall = _materials(e=0.5, mu=0.3)
    n = np.array([math.sin(0.5), 0.0, math.cos(0.5)])
    u = np.cross([0.0, 1.0, 0.0], n)
    b = wd.ModelBuilder(mats, gravity=(0.0, 0.0, 0.0))
    v0 = 0.2
    b.add_particle(1.02 * R * n, R, bead, v=v0 * (0.6 * u - 0.8 * n) + [0.0, 0.05, 0.0], w=(30.0, -50.0, 80.0))
    if surface == "mesh":
        b.add_mesh(wd.rectangle((0, 0, 0), 5e-3 * u, (0, 5e-3, 0), 5, 5), wall, pivot=(0, 0, 0))
    else:
        b.add_plane((0, 0, 0), n, wall)
    model = b.finalize(device)
    y = _y_eff(mats, bead, wall)
    tc = hertz_contact_time(y, R, float(model.particle_mass_host[0]), v0)
    sim = wd.Simulation(model, tc / 100)
    worst, in_contact = 0.0, 0
    for _ in range(200):
        sim.run(1)
        x, f, t = sim.positions()[0], sim.forces()[0], sim.torques()[0]
        if not f.any():
            continue
        in_contact += 1
        # the mesh's torque is about its pivot + offset (the origin), the wall's about the origin
        t_surface = sim.mesh_force_torque(0)[1] if surface == "mesh" else sim.wall_torques()[0]
        worst = max(worst, np.linalg.norm(t_surface + t + np.cross(x, f)) / (R * np.linalg.norm(f)))
    assert in_contact > 50
    assert worst < 1e-6


# ------------------------------------------------------------------------------------------
# 5. Impacts on the capped cylinder: facets, seams (convex edges) and seam corners
# ------------------------------------------------------------------------------------------

CYL_R, CYL_L = 2.5e-3, 30e-3  # the paper's stirrer: D = 5 mm, L = 30 mm, 32 x 12 facets
_PHI_F = 0.5 * math.pi + math.pi / 32  # mid-angle of the facet just past the top seam


def _cyl_target(case, mesh):
    """Landing point on the surface and unit approach normal."""
    top = np.array([0.0, 0.0, 1.0])
    nf = np.array([0.0, math.cos(_PHI_F), math.sin(_PHI_F)])  # facet normal
    tan_f = np.array([0.0, -math.sin(_PHI_F), math.cos(_PHI_F)])  # across the facet, to the seam
    half_w = CYL_R * math.sin(math.pi / 32)  # facet half-width 0.245 mm
    face_centre = CYL_R * math.cos(math.pi / 32) * nf
    if case == "facet":  # off the quad's diagonal, far from its edges
        return face_centre + np.array([0.6e-3, 0.0, 0.0]), nf
    if case == "facet_near_seam":  # 0.1 mm from the top seam: the seam is within reach
        return face_centre + np.array([0.6e-3, 0.0, 0.0]) + (half_w - 0.1e-3) * tan_f, nf
    if case == "seam_edge":  # middle of a seam segment (segments of 2.5 mm along x)
        return np.array([1.25e-3, 0.0, CYL_R]), top
    # seam corner: the ring vertex on the top seam at x = 0 (6 triangles of 2 facets)
    v = mesh.vertices
    on_top = (np.abs(v[:, 1]) < 1e-12) & (v[:, 2] > 0)
    return v[on_top][np.argmin(np.abs(v[on_top][:, 0]))], top


@pytest.mark.parametrize("case", ["facet", "facet_near_seam", "seam_edge", "seam_corner"])
def test_elastic_impact_on_capped_cylinder(device, case):
    v0 = 0.2
    mesh = wd.capped_cylinder(CYL_R, CYL_L, 32, 12)
    target, n = _cyl_target(case, mesh)
    mats, bead, wall = _materials(e=1.0, mu=0.0)
    y = _y_eff(mats, bead, wall)
    b = wd.ModelBuilder(mats, gravity=(0.0, 0.0, 0.0))
    gap = 0.05 * R
    b.add_particle(target + (R + gap) * n, R, bead, v=-v0 * n)
    b.add_mesh(mesh, wall)
    model = b.finalize(device)
    m = float(model.particle_mass_host[0])
    tc = hertz_contact_time(y, R, m, v0)  # 2.868 (m^2 / (R Y*^2 v))^(1/5) = 0.23 ms
    dt = tc / 100
    sim = wd.Simulation(model, dt)
    fmax = 0.0
    for _ in range(int((gap / v0 + 1.5 * tc) / dt)):
        sim.run(1)
        fmax = max(fmax, float(sim.forces()[0] @ n))
    v = sim.velocities()[0]
    # e = 1, mu = 0: kinetic energy conserved, rebound speed = v0 to 1e-4 (Verlet: ~5e-6)
    assert v @ n == pytest.approx(v0, rel=1e-4)
    assert np.linalg.norm(v - (v @ n) * n) < 1e-6 * v0  # straight back: normal along n
    # one contact: peak force F_max = (4/3) Y* sqrt(R) delta_max^1.5 with
    # delta_max = (15 m v^2 / (16 Y* sqrt(R)))^(2/5), within 1e-3 (sampled peak at t_c/100:
    # (pi/100)^2/2 = 5e-4). The engine treats an edge or corner as a point contact with
    # R* = r (as LIGGGHTS does for meshes), so the same law holds on the seam; a double
    # contact (two facets both claiming the seam) would stiffen it: F_max x 2^(2/5) = 1.32.
    d_max = hertz_max_overlap(y, R, m, v0)
    assert fmax == pytest.approx(4.0 / 3.0 * y * math.sqrt(R) * d_max**1.5, rel=1e-3)


# ------------------------------------------------------------------------------------------
# Analytic-plane overlap precision
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("E", [1e7, 1.5e9])
def test_analytic_plane_overlap_precision(device, E):
    """The overlap with an analytic wall is taken in float64, `delta = float(ri - gap)`
    (kernels/walls.py), as the mesh contact's: rounding the centre-to-wall gap
    (~r = 1e-3 m) to float32 first would quantise the overlap in steps of ulp_f32(r) =
    1.2e-10 m. At rest the overlap is delta_H = 0.34 um (E = 10 MPa) or 7.4 nm (the paper's
    beads, 1.5 GPa, d = 1.5 mm), where that would make the normal force chatter by 4e-4 resp.
    7e-3 of m g."""
    r = R if E == 1e7 else 0.75e-3
    nu = NU if E == 1e7 else 0.45
    mats, bead, wall = _materials(e=0.6, mu=0.5, E=E, nu=nu)
    y = _y_eff(mats, bead, wall)
    m = RHO * 4.0 / 3.0 * math.pi * r**3
    d_h = _hertz_static_overlap(m, 1.0, y, r)
    for surface in ("mesh", "plane"):
        b = wd.ModelBuilder(mats)
        b.add_particle((0.3e-3, 0.1e-3, r - 0.5 * d_h), r, bead)
        if surface == "mesh":
            b.add_mesh(wd.rectangle((0, 0, 0), (6e-3, 0, 0), (0, 6e-3, 0), 6, 6), wall)
        else:
            b.add_plane((0, 0, 0), (0, 0, 1), wall)
        model = b.finalize(device)
        dt = 0.1 * wd.rayleigh_time(r, RHO, E, nu)
        sim = wd.Simulation(model, dt)
        sim.run(5000)  # >= 20 damping times (e = 0.6)
        fz = []
        for _ in range(50):
            sim.run(1)
            fz.append(sim.forces()[0, 2])
        mg = float(model.particle_mass_host[0]) * G
        # at rest: F_z = m g to 1e-5 at every step, delta = delta_H to 1e-4
        assert np.max(np.abs(np.array(fz) / mg - 1.0)) < 1e-5, surface
        assert r - sim.positions()[0, 2] == pytest.approx(d_h, rel=1e-4), surface
