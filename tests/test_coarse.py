"""Coarse graining (docs/physics.md, section 5): the segment fraction and lens volume against Monte Carlo,
the stress and volume fraction of a loaded simple-cubic lattice against the continuum values,
rotation covariance, the rotating frame, the validity mask, snapshot reading, and the vertical
force balance of a settled column."""

import math

import numpy as np
import pytest
import warp as wp
from util import add_box, box_column

import warpdem as wd
from warpdem.analysis import coarse as cg
from warpdem.engine.mesh import mesh_distance
from warpdem.kernels import coarse as ck

wp.config.log_level = wp.LOG_WARNING

MC_N = 1_000_000
MC_SIGMAS = 4.0


def _segment_fraction(device, a, b, c, R):
    a, b, c = (np.atleast_2d(np.asarray(v, dtype=np.float64)) for v in (a, b, c))
    R = np.broadcast_to(np.asarray(R, dtype=np.float64), (len(a),))
    out = wp.zeros(len(a), dtype=wp.float64, device=device)
    wp.launch(
        ck.eval_segment_fraction,
        dim=len(a),
        inputs=[
            wp.array(a, dtype=wp.vec3d, device=device),
            wp.array(b, dtype=wp.vec3d, device=device),
            wp.array(c, dtype=wp.vec3d, device=device),
            wp.array(R, dtype=wp.float64, device=device),
            out,
        ],
        device=device,
    )
    return out.numpy()


def _lens_volume(device, r, R, s):
    r, R, s = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (r, R, s)))
    out = wp.zeros(r.size, dtype=wp.float64, device=device)
    wp.launch(
        ck.eval_lens_volume,
        dim=r.size,
        inputs=[wp.array(np.ascontiguousarray(v.ravel()), dtype=wp.float64, device=device) for v in (r, R, s)] + [out],
        device=device,
    )
    return out.numpy()


# ---------------------------------------------------------------------------- primitives


def test_segment_fraction_matches_monte_carlo(device):
    # W = fraction of the segment inside the sphere; MC: points uniform on the segment.
    # Tolerance 4 MC standard errors sqrt(p (1 - p) / N) (+1e-12 for the exact 0 and 1 cases).
    rng = np.random.default_rng(1)
    R = 1.0
    c = np.zeros(3)
    cases = [rng.uniform(-1.5, 1.5, (2, 3)) for _ in range(20)]
    cases += [
        (np.array([-0.3, 0.1, 0.0]), np.array([0.4, -0.2, 0.5])),  # fully inside: 1
        (np.array([-3.0, 1.2, 0.0]), np.array([3.0, 1.2, 0.0])),  # line misses the sphere: 0
        (np.array([1.5, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])),  # on the line, beyond the sphere: 0
        (np.array([-3.0, 0.6, 0.0]), np.array([3.0, 0.6, 0.0])),  # crosses it: 2 sqrt(1 - 0.36) / 6
        (np.array([0.2, 0.2, 0.2]), np.array([0.2, 0.2, 0.2])),  # point segment inside: 1
    ]
    a = np.array([p[0] for p in cases])
    b = np.array([p[1] for p in cases])
    w = _segment_fraction(device, a, b, np.tile(c, (len(a), 1)), R)
    t = rng.uniform(0.0, 1.0, MC_N)
    worst = 0.0
    for k, (pa, pb) in enumerate(cases):
        x = pa + t[:, None] * (pb - pa)
        p = np.mean(np.einsum("nk,nk->n", x - c, x - c) < R * R)
        se = math.sqrt(max(p * (1 - p), 0.0) / MC_N)
        assert abs(w[k] - p) <= MC_SIGMAS * se + 1e-12, (k, w[k], p, se)
        if se > 0:
            worst = max(worst, abs(w[k] - p) / se)
    assert w[-5] == 1.0 and w[-4] == 0.0 and w[-3] == 0.0 and w[-1] == 1.0
    assert w[-2] == pytest.approx(2 * math.sqrt(1 - 0.36) / 6, rel=1e-14)
    assert worst < MC_SIGMAS  # measured: max 2.4 standard errors over the 17 partial cases


def test_lens_volume_matches_monte_carlo_and_limits(device):
    # V = V_small x P(a point uniform in the smaller sphere lies in the other one), 4 standard
    # errors (measured: max 1.3). Limits: small sphere inside the big one (4/3 pi min^3),
    # touching and disjoint (0).
    rng = np.random.default_rng(2)
    cases = (
        [(0.5, 2.0, s) for s in (1.6, 2.0, 2.3, 2.45)]
        + [(1.0, 1.0, s) for s in (0.3, 1.0, 1.9)]
        + [(2.0, 0.7, s) for s in (1.5, 2.0, 2.6)]
    )
    r, R, s = (np.array(v) for v in zip(*cases))
    v = _lens_volume(device, r, R, s)
    u = rng.normal(size=(MC_N, 3))
    u *= (rng.uniform(size=MC_N) ** (1 / 3) / np.linalg.norm(u, axis=1))[:, None]  # uniform in the unit ball
    for k, (ri, Ri, si) in enumerate(cases):
        small, big = min(ri, Ri), max(ri, Ri)
        x = small * u  # small sphere at the origin, the other at distance s along x
        p = np.mean((x[:, 0] - si) ** 2 + x[:, 1] ** 2 + x[:, 2] ** 2 < big * big)
        vs = 4 / 3 * math.pi * small**3
        se = vs * math.sqrt(p * (1 - p) / MC_N)
        assert abs(v[k] - vs * p) <= MC_SIGMAS * se, (ri, Ri, si, v[k], vs * p, se)
    # limiting cases, both orderings of r and R
    lim = _lens_volume(
        device,
        [0.5, 2.0, 0.5, 0.5, 0.5, 0.5, 1.0],
        [2.0, 0.5, 2.0, 2.0, 2.0, 2.0, 1.0],
        [0.0, 1.0, 1.5, 2.5, 3.0, 1.5 + 1e-9, 0.0],
    )
    vs = 4 / 3 * math.pi * 0.5**3
    np.testing.assert_allclose(lim[:3], vs, rtol=1e-14)  # inside, inside, internally tangent
    assert lim[3] == 0.0 and lim[4] == 0.0  # externally tangent, disjoint
    assert lim[5] == pytest.approx(vs, rel=1e-7)  # continuous at s = |R - r|
    assert lim[6] == pytest.approx(4 / 3 * math.pi, rel=1e-14)


# ---------------------------------------------------------------------------- lattice


def _cubic_lattice(n=12, a=1.0, F=1.0, G=0.0):
    """n^3 beads of diameter a on a simple-cubic lattice of spacing a; every vertical contact
    carries F, every horizontal one G (compressive). Returns (x, contacts)."""
    x = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3) * a
    idx = np.arange(n**3).reshape(n, n, n)
    parts = []
    for ax, load in ((0, G), (1, G), (2, F)):
        hi = [slice(None)] * 3
        lo = [slice(None)] * 3
        hi[ax], lo[ax] = slice(1, None), slice(0, -1)
        i, j = idx[tuple(hi)].ravel(), idx[tuple(lo)].ravel()
        e = np.eye(3)[ax]
        # force on the upper bead i from j pushes it along +e; branch x_i - x_j = a e
        parts.append((i, j, np.tile(load * e, (len(i), 1)), np.tile(a * e, (len(i), 1))))
    i, j, f, b = (np.concatenate(p) for p in zip(*parts))
    return x.astype(np.float64), {"kind": np.zeros(len(i), np.int32), "id_i": i, "id_j": j, "force": f, "branch": b}


def _chord_sum(points, a, R, axis, n):
    """Sum over the lattice lines parallel to `axis` of the chord length inside each sphere."""
    other = [k for k in range(3) if k != axis]
    g = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2) * a
    q2 = (points[:, None, other[0]] - g[None, :, 0]) ** 2 + (points[:, None, other[1]] - g[None, :, 1]) ** 2
    return (2 * np.sqrt(np.clip(R * R - q2, 0, None))).sum(axis=1)


def test_cubic_lattice_stress_and_volume_fraction(device):
    # 12^3 beads, spacing a = d = 1 (units are arbitrary), F = 1 on vertical and G = 0.3 on
    # horizontal contacts. Continuum: sigma_zz = F / a^2, sigma_xx = sigma_yy = G / a^2, no
    # off-diagonal, phi = pi / 6. R = 2 d; spheres around one central cell (5.5 +- 0.5 a), so
    # each sphere stays >= 1.5 a inside the lattice and every line through it is unbroken.
    #
    # Discreteness: the bonds of one direction form unbroken lines, so exactly sigma_zz(x) =
    # F / V_R * sum over vertical lines of the chord 2 sqrt(R^2 - q^2) (checked to 1e-12). That
    # lattice sum differs from its continuum value V_R / a^2 pointwise by up to 13 % at R = 2 d
    # (measured: -13 % on a lattice line, +3 % at a cell centre; phi: -4.3 % and +4.5 %; over the
    # 6^3 sub-grid below -6.5 % .. +3.9 % and phi -3.3 % .. +3.6 %), but its
    # average over all positions of the sphere in a unit cell is exactly the continuum value.
    # The mean over a 6^3 sub-grid of one cell (a midpoint rule for that average) is checked to
    # 1e-3 (measured 2.1e-4 for the stress, 2.8e-5 for phi) and every point to 15 %.
    a, n, F, G, R = 1.0, 12, 1.0, 0.3, 2.0
    x, contacts = _cubic_lattice(n, a, F, G)
    k = 6
    off = (np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5) / k * a
    pts = 5.0 * a + off
    out = cg.coarse_grain(x, 0.5 * a, contacts, pts, R, device=device)
    s = out["stress"]
    VR = 4 / 3 * math.pi * R**3
    # exact discrete references
    np.testing.assert_allclose(s[:, 2, 2], F * _chord_sum(pts, a, R, 2, n) / VR, rtol=1e-12)
    np.testing.assert_allclose(s[:, 0, 0], G * _chord_sum(pts, a, R, 0, n) / VR, rtol=1e-12)
    np.testing.assert_allclose(s[:, 1, 1], G * _chord_sum(pts, a, R, 1, n) / VR, rtol=1e-12)
    off_diag = s * (1 - np.eye(3))
    assert np.abs(off_diag).max() == 0.0
    # continuum values: on average over the cell, and pointwise within the discreteness bound
    assert s[:, 2, 2].mean() == pytest.approx(F / a**2, rel=1e-3)
    assert s[:, 0, 0].mean() == pytest.approx(G / a**2, rel=1e-3)
    assert s[:, 1, 1].mean() == pytest.approx(G / a**2, rel=1e-3)
    assert np.abs(s[:, 2, 2] / (F / a**2) - 1).max() < 0.15
    np.testing.assert_allclose(out["pressure"], np.trace(s, axis1=1, axis2=2) / 3, rtol=1e-14)
    phi = out["volume_fraction"]
    assert phi.mean() == pytest.approx(math.pi / 6, rel=1e-3)
    assert np.abs(phi / (math.pi / 6) - 1).max() < 0.06
    # the lens sum itself, against an independent numpy evaluation at a few points
    sel = pts[::37]
    dist = np.linalg.norm(x[None] - sel[:, None], axis=-1)
    r = 0.5 * a
    lens = np.where(
        dist >= r + R,
        0.0,
        np.where(
            dist <= R - r,
            4 / 3 * math.pi * r**3,
            math.pi
            * np.clip(r + R - dist, 0, None) ** 2
            * (dist**2 + 2 * dist * (r + R) - 3 * (r - R) ** 2)
            / (12 * np.maximum(dist, 1e-300)),
        ),
    )
    np.testing.assert_allclose(phi[::37], lens.sum(axis=1) / VR, rtol=1e-12)


# ---------------------------------------------------------------------------- covariance


def _random_packing(rng, n=150, box=6.0):
    x = rng.uniform(0, box, (n, 3))
    dist = np.linalg.norm(x[:, None] - x[None], axis=-1)
    i, j = np.nonzero(np.triu(dist < 1.3, 1))
    branch = x[i] - x[j]
    wi = rng.integers(0, n, 40)  # wall-like contacts: contact point at a random offset
    wb = rng.normal(size=(40, 3)) * 0.5
    ids = np.concatenate([i, wi])
    return x, {
        "kind": np.r_[np.zeros(len(i)), np.ones(40)].astype(np.int32),
        "id_i": ids,
        "id_j": np.r_[j, np.zeros(40, int)],
        "force": rng.normal(size=(len(ids), 3)),
        "branch": np.vstack([branch, wb]),
    }


def test_rotation_covariance(device):
    # Rotating (and translating) positions, branch vectors, forces and the grid by a random
    # orthogonal Q gives Q sigma Q^T and the same phi, to 1e-10 of max |sigma| (measured 9e-15; phi 1.3e-15).
    rng = np.random.default_rng(3)
    x, c = _random_packing(rng)
    pts = rng.uniform(1.0, 5.0, (60, 3))
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    t = rng.normal(size=3)
    c2 = dict(c, force=c["force"] @ Q.T, branch=c["branch"] @ Q.T)
    a = cg.coarse_grain(x, 0.5, c, pts, 2.0, device=device)
    b = cg.coarse_grain(x @ Q.T + t, 0.5, c2, pts @ Q.T + t, 2.0, device=device)
    scale = np.abs(a["stress"]).max()
    assert scale > 0
    err = np.abs(b["stress"] - Q @ a["stress"] @ Q.T).max() / scale
    assert err < 1e-10
    np.testing.assert_allclose(b["volume_fraction"], a["volume_fraction"], rtol=1e-10, atol=1e-14)


def test_rotate_to_frame_inverts_a_rotation():
    rng = np.random.default_rng(4)
    x0 = rng.normal(size=(50, 3))
    s0 = rng.normal(size=(50, 3, 3))
    angle, xa = 0.7 * math.pi, np.array([0.3, -0.2, 0.1])
    Q = cg.rotation_z(angle)
    x = xa + x0 @ Q.T
    s = Q @ s0 @ Q.T
    xp, sp = cg.rotate_to_frame(x, s, angle, axis_point=xa)
    np.testing.assert_allclose(xp, x0, atol=1e-14)
    np.testing.assert_allclose(sp, s0, atol=1e-14)
    assert cg.rotate_to_frame(x, None, angle, xa)[1] is None


def test_principal_stresses():
    rng = np.random.default_rng(5)
    m = rng.normal(size=(20, 3, 3))
    s = m + np.swapaxes(m, 1, 2)
    w, v = cg.principal_stresses(s)
    assert np.all(np.diff(w, axis=1) <= 0)
    np.testing.assert_allclose(v @ (w[:, :, None] * np.swapaxes(v, 1, 2)), s, atol=1e-12)


# ---------------------------------------------------------------------------- kinetic stress


def test_kinetic_stress(device):
    # Against a direct numpy evaluation; a uniform velocity added to all beads changes only the
    # mean velocity (Galilean invariance), so a rigid translation has zero kinetic stress.
    rng = np.random.default_rng(6)
    x, _ = _random_packing(rng, n=120)
    v = rng.normal(size=x.shape)
    m = rng.uniform(1.0, 2.0, len(x))
    r, R = 0.5, 1.5
    pts = rng.uniform(1.0, 5.0, (10, 3))
    s, u = cg.kinetic_stress(x, r, v, m, pts, R, device=device)
    VR = 4 / 3 * math.pi * R**3
    for p in range(len(pts)):
        dist = np.linalg.norm(x - pts[p], axis=1)
        w = _lens_volume(device, r, R, dist) / (4 / 3 * math.pi * r**3)
        uu = (m * w) @ v / (m * w).sum()
        ref = np.einsum("i,ik,il->kl", m * w, v - uu, v - uu) / VR
        np.testing.assert_allclose(u[p], uu, rtol=1e-12)
        np.testing.assert_allclose(s[p], ref, rtol=1e-10, atol=1e-14 * np.abs(ref).max())
    s2, u2 = cg.kinetic_stress(x, r, v + [3.0, -1.0, 2.0], m, pts, R, device=device)
    np.testing.assert_allclose(s2, s, rtol=1e-9, atol=1e-12 * np.abs(s).max())
    np.testing.assert_allclose(u2, u + [3.0, -1.0, 2.0], rtol=1e-12)
    s3, _ = cg.kinetic_stress(x, r, np.tile([1.0, 2.0, 3.0], (len(x), 1)), m, pts, R, device=device)
    assert np.abs(s3).max() < 1e-12


# ---------------------------------------------------------------------------- validity, grid, IO


def test_grid_and_validity_mask():
    grid = cg.Grid((-1.0, -1.0, 0.0), (1.0, 1.0, 4.0), (4, 4, 8))
    assert grid.shape == (4, 4, 8) and grid.points.shape == (128, 3)
    np.testing.assert_allclose(grid.axes[2], 0.25 + 0.5 * np.arange(8))
    np.testing.assert_array_equal(grid.reshape(grid.points)[1, 2, 3], [grid.axes[0][1], grid.axes[1][2], grid.axes[2][3]])
    R = 0.2
    # container: radius 1, floor 0, top 4
    pts = np.array([[0.0, 0.0, 1.0], [0.79, 0.0, 1.0], [0.81, 0.0, 1.0], [0.0, 0.0, 0.19], [0.0, 0.0, 3.85], [0.5, 0.5, 2.0]])
    ok = cg.validity_mask(pts, R, container=dict(radius=1.0, floor=0.0, top=4.0))
    np.testing.assert_array_equal(ok, [True, True, False, False, False, True])
    assert cg.validity_mask(pts[4:5], R, container=dict(radius=1.0))[0]  # no top
    # stirrer: closed cylinder of radius 0.6 and length 2 about x at z = 2; its caps are at x = +-1
    mesh = wd.capped_cylinder(0.6, 2.0, center=(0.0, 0.0, 2.0))
    st = dict(vertices=mesh.vertices, triangles=mesh.triangles)
    pts = np.array(
        [
            [0.0, 0.0, 2.0],  # on the axis: 0.6 > R from the surface, but inside
            [1.0 + 1.5 * R, 0.0, 2.0],
            [1.0 + 0.5 * R, 0.0, 2.0],
            [0.0, 0.0, 2.9],
            [0.0, 0.0, 2.65],
            [0.0, 0.0, 0.5],
        ]
    )
    ok = cg.validity_mask(pts, R, stirrer=st)
    np.testing.assert_array_equal(ok, [False, True, False, True, False, True])
    np.testing.assert_allclose(mesh_distance(pts[1:3], mesh.vertices, mesh.triangles), [1.5 * R, 0.5 * R], rtol=1e-12)
    np.testing.assert_allclose(np.abs(cg.mesh_winding_number(pts[[0, 1]], mesh.vertices, mesh.triangles)), [1.0, 0.0], atol=1e-9)
    # the mask is returned with the fields, values are still computed
    out = cg.coarse_grain(
        np.array([[0.0, 0.0, 2.0]]),
        0.1,
        {"id_i": [], "force": np.zeros((0, 3)), "branch": np.zeros((0, 3))},
        pts,
        R,
        container=dict(radius=2.0, floor=0.0),
        stirrer=st,
    )
    np.testing.assert_array_equal(out["valid"], [False, True, False, True, False, True])
    assert out["volume_fraction"][0] > 0


def test_from_snapshot(tmp_path):
    h5py = pytest.importorskip("h5py")
    rng = np.random.default_rng(7)
    x, c = _random_packing(rng, n=30)
    with h5py.File(tmp_path / "s.h5", "w") as h:
        g = h.create_group("snapshots/0")
        g.attrs["time"], g.attrs["turns"], g.attrs["mesh_angle"] = 1.5, 0.5, math.pi
        g.create_dataset("positions", data=x)
        g.create_dataset("radius", data=np.full(len(x), 0.5, np.float32))
        g.create_dataset("velocities", data=np.zeros((len(x), 3), np.float32))
        cc = g.create_group("contacts")
        for k in ("kind", "id_i", "id_j"):
            cc.create_dataset(k, data=np.asarray(c[k], np.int32))
        cc.create_dataset("force", data=c["force"].astype(np.float32))
        cc.create_dataset("branch", data=c["branch"])
    with h5py.File(tmp_path / "s.h5", "r") as h:
        xp, r, cp, meta = cg.from_snapshot(h["snapshots/0"])
    np.testing.assert_array_equal(xp, x)
    assert r.dtype == np.float64 and np.all(r == 0.5)
    np.testing.assert_array_equal(cp["id_i"], c["id_i"])
    np.testing.assert_allclose(cp["force"], c["force"], rtol=1e-6)
    assert meta["mesh_angle"] == math.pi and meta["velocities"].shape == (len(x), 3)


# ---------------------------------------------------------------------------- force balance


@pytest.fixture(scope="module")
def settled_contacts(device):
    # The 300-bead column of test_packing (5 x 5 x 12 beads of d = 2 mm in a 5.25 d square box
    # of frictional planes), settled for 0.6 s with weak damping; then one recorded step.
    sim, builder, half = box_column(device, config=wd.SimulationConfig(damping=20.0, check_every=500))
    sim.run(int(0.6 / sim.control.dt_host))
    contacts = sim.record_step()
    return sim, contacts, half


def test_slice_force_balance(settled_contacts, device):
    # For a horizontal plane z', the integral of the *unsmoothed* (line) contact stress
    # sigma0_zz over the plane is the vertical force T(z') transmitted across it, and the
    # equilibrium of the beads whose centres lie above z' gives T(z') = W_above(z') -
    # F_wall_above(z') (F_wall: vertical friction of the side walls; floor segments end below
    # the planes used). The coarse-grained sigma = sigma0 convolved with the top-hat sphere, so
    # its plane integral at z0 is T smoothed along z with K(u) = 3 (R^2 - u^2) / (4 R^3): every
    # bead above-step H(z_i - z') becomes C((z_i - z0)/R) = 1/2 + 3/4 u - 1/4 u^3 (clipped).
    # The identity needs the whole plane where sigma != 0, so the slice extends R beyond the
    # box walls (points whose spheres leave the box, invalid as averages but needed here).
    # Against this smoothed reference the residual is the midpoint-rule error of the slice
    # integral plus the column's residual acceleration: measured <= 9.5e-4 (24^2 points) and
    # <= 6e-4 (48^2); tolerance 3e-3.
    # Against the *unsmoothed* weight above z0 (a 2 % target) the difference is the
    # layering of this nearly crystalline column (one layer is ~9 % of the weight, smeared by
    # the smoothing over 2R = 4 d): measured +0.3 % to -6.8 % for z0 = 3..8 d, so 2 % cannot be
    # met pointwise at R = 2 d; it is only asserted at 8 % here.
    sim, c, half = settled_contacts
    x, m, g, R = sim.positions(), sim.model.particle_mass_host, 9.81, 2 * 2e-3

    def smooth_step(u):
        u = np.clip(u / R, -1.0, 1.0)
        return 0.5 + 0.75 * u - 0.25 * u**3

    for z0 in np.arange(3, 9) * 2e-3:
        T, zi_side, f_side = _slice_force(sim, c, half, z0, R, device)
        smoothed = (m * g * smooth_step(x[:, 2] - z0)).sum() - (f_side * smooth_step(zi_side - z0)).sum()
        assert T == pytest.approx(smoothed, rel=3e-3), z0
        step = (m * g * (x[:, 2] > z0)).sum() - (f_side * (zi_side > z0)).sum()
        assert T == pytest.approx(step, rel=8e-2), z0


def _slice_force(sim, c, half, z0, R, device):
    """Vertical force [N] across the plane z = z0 (the sigma_zz integral over a 24 x 24 slice
    reaching R beyond the box walls), and the heights [m] and vertical forces [N] of the
    side-wall contacts (walls 1-4; wall 0 is the floor)."""
    x = sim.positions()
    L = half + R
    grid = cg.Grid((-L, -L, z0), (L, L, z0), (24, 24, 1))
    out = cg.coarse_grain(x, sim.model.particle_radius_host, c, grid, R, device=device)
    side = (c["kind"] == 1) & (c["id_j"] > 0)
    return out["stress"][:, 2, 2].sum() * grid.cell[0] * grid.cell[1], x[c["id_i"][side], 2], c["force"][side, 2]


@pytest.fixture(scope="module")
def disordered_contacts(device):
    # A disordered bed: 6 x 6 x 30 beads dropped from a loose lattice (spacing 1.6 d, +-0.25 d
    # jitter, random velocities) into a 6.3 d square box of frictional planes, settled with weak
    # damping; the layering of the crystalline column above is gone away from the floor.
    d = 2e-3
    mats = wd.MaterialTable()
    p = mats.add(wd.Material("bead", 1e7, 0.3, 2500.0))
    w = mats.add(wd.Material("wall", math.inf, 0.3))
    mats.set_pair(p, p, e=0.3, mu=0.5)
    mats.set_pair(p, w, e=0.3, mu=0.3)
    b = wd.ModelBuilder(mats)
    half = 3.15 * d
    rng = np.random.default_rng(7)
    g = np.stack(np.meshgrid(np.arange(6), np.arange(6), np.arange(30), indexing="ij"), -1).reshape(-1, 3)
    x = (g - [2.5, 2.5, 0]) * 1.05 * d + [0, 0, 0.6 * d]
    x[:, 2] = 0.6 * d + g[:, 2] * 1.6 * d
    x += rng.uniform(-0.025, 0.025, x.shape) * d
    x[:, 2] += rng.uniform(0, 0.5, len(x)) * d
    b.add_particles(x, 0.5 * d, p, v=rng.normal(0, 0.05, x.shape))
    add_box(b, half, w)
    dt = 0.1 * wd.rayleigh_time(0.5 * d, 2500.0, 1e7, 0.3)
    cfg = wd.SimulationConfig(damping=20.0, check_every=500, domain=((-2 * half, -2 * half, -d), (2 * half, 2 * half, 60 * d)))
    sim = wd.Simulation(b.finalize(device), dt=dt, config=cfg)
    sim.run(int(0.8 / dt / 500) * 500)
    return sim, sim.record_step(), half


def test_slice_force_balance_disordered(disordered_contacts, device):
    # The force balance: integral of sigma_zz over a horizontal slice + the side-wall support
    # above it = the weight of the beads above it, against the plain (unsmoothed) weight, in a
    # disordered bed, at slices 6-12 d above the floor and R = 2 d. The residual is the
    # smoothing of the residual density layering over 2R (see the crystalline test above) plus
    # the midpoint-rule error: measured -1.5 %, +0.2 %, +0.5 %, -0.8 % at 6, 8, 10, 12 d (and
    # within 2 % at every d from 4 to 14 d, largest -1.98 % at 11 d); tolerance 2 %.
    sim, c, half = disordered_contacts
    x, m, d, g = sim.positions(), sim.model.particle_mass_host, 2e-3, 9.81
    assert x[:, 2].max() > 16 * d  # the bed reaches above the slices (+ 2R)
    assert sim.kinetic_energy() / len(x) < 1e-3 * m[0] * g * d  # settled
    for z0 in np.arange(6, 13, 2) * d:
        T, zi_side, f_side = _slice_force(sim, c, half, z0, 2 * d, device)
        step = (m * g * (x[:, 2] > z0)).sum() - (f_side * (zi_side > z0)).sum()
        assert T == pytest.approx(step, rel=0.02), (z0 / d, T / step - 1)
