"""The contact-law functions alone, against the formulas of docs/physics.md section 2, and the
paper's Table I derived from E, nu, e through the same code path the engine uses."""

import math

import numpy as np
import pytest
import warp as wp

from warpdem import Material, MaterialTable, hertz_coefficients
from warpdem.kernels.contact_law import coulomb_cap, hertz_normal_force, hertz_tangential_coefficients, tangential_spring_update


@wp.kernel
def _law(
    delta: wp.array(dtype=float),
    vn: wp.array(dtype=float),
    y: float,
    g: float,
    r: float,
    m: float,
    beta: float,
    fn: wp.array(dtype=float),
    kt: wp.array(dtype=float),
    gt: wp.array(dtype=float),
):
    i = wp.tid()
    fn[i] = hertz_normal_force(delta[i], vn[i], y, r, m, beta)
    a, b = hertz_tangential_coefficients(delta[i], g, r, m, beta)
    kt[i] = a
    gt[i] = b


@wp.kernel
def _tangential(
    s: wp.array(dtype=wp.vec3),
    vt: wp.array(dtype=wp.vec3),
    n: wp.array(dtype=wp.vec3),
    dt: float,
    fn: wp.array(dtype=float),
    kt: float,
    gt: float,
    mu: float,
    s_upd: wp.array(dtype=wp.vec3),
    ft_out: wp.array(dtype=wp.vec3),
    s_out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    su = tangential_spring_update(s[i], vt[i], n[i], dt)
    s_upd[i] = su
    ft, sc = coulomb_cap(su, vt[i], fn[i], kt, gt, mu)
    ft_out[i] = ft
    s_out[i] = sc


def test_normal_and_tangential_coefficients_match_liggghts_formulas(device):
    # docs/physics.md 2: k_n = 4/3 Y* sqrt(R* d), S_n = 2 Y* sqrt(R* d), gamma_n = -2 sqrt(5/6) beta sqrt(S_n m*),
    # F_n = k_n d - gamma_n v_n; k_t = 8 G* sqrt(R* d), gamma_t = -2 sqrt(5/6) beta sqrt(k_t m*).
    # float32 evaluation: tolerance 1e-5 relative.
    rng = np.random.default_rng(1)
    y, g, r, m, beta = 8.3e8, 3.1e8, 3.75e-4, 2.2e-6, -0.16
    delta = rng.uniform(1e-9, 1e-5, 64).astype(np.float32)
    vn = rng.uniform(-1, 1, 64).astype(np.float32)
    out = [wp.zeros(64, dtype=float, device=device) for _ in range(3)]
    wp.launch(_law, 64, [wp.array(delta, device=device), wp.array(vn, device=device), y, g, r, m, beta, *out], device=device)
    fn, kt, gt = (o.numpy().astype(np.float64) for o in out)
    d = delta.astype(np.float64)
    root = np.sqrt(r * d)
    kn_ref = 4 / 3 * y * root
    gn_ref = -2 * math.sqrt(5 / 6) * beta * np.sqrt(2 * y * root * m)
    np.testing.assert_allclose(fn, kn_ref * d - gn_ref * vn, rtol=1e-5)
    np.testing.assert_allclose(kt, 8 * g * root, rtol=1e-5)
    np.testing.assert_allclose(gt, -2 * math.sqrt(5 / 6) * beta * np.sqrt(8 * g * root * m), rtol=1e-5)
    # damping resists approach: for v_n < 0 (approach) the force exceeds the elastic part
    assert np.all((fn > kn_ref * d)[vn < -1e-3])


def test_spring_update_projects_and_coulomb_caps(device):
    # docs/physics.md 2: s += v_t dt then s -= (s.n) n; if k_t |s| > mu |F_n|: |F_t| = mu |F_n|, s = -F_t/k_t,
    # else F_t = -k_t s - gamma_t v_t. float32 with a cancelling projection: 1e-5 relative,
    # 1e-12 m absolute (float32 epsilon times |s| ~ 1e-6 m).
    rng = np.random.default_rng(2)
    N = 256
    n = rng.normal(size=(N, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    s = rng.normal(size=(N, 3)) * 1e-6
    vt = rng.normal(size=(N, 3)) * 1e-2
    fn = rng.uniform(0, 2e-2, N)
    dt, kt, gt, mu = 1e-6, 1e4, 0.05, 0.5
    arrs = [wp.array(a.astype(np.float32), dtype=wp.vec3, device=device) for a in (s, vt, n)]
    outs = [wp.zeros(N, dtype=wp.vec3, device=device) for _ in range(3)]
    wp.launch(_tangential, N, [*arrs, dt, wp.array(fn.astype(np.float32), device=device), kt, gt, mu, *outs], device=device)
    s_upd, ft, s_new = (o.numpy().astype(np.float64) for o in outs)
    ref = s + vt * dt
    ref -= np.sum(ref * n, axis=1, keepdims=True) * n
    np.testing.assert_allclose(s_upd, ref, rtol=1e-5, atol=1e-12)
    assert np.max(np.abs(np.sum(s_upd * n, axis=1))) < 1e-12  # in the tangent plane
    slide = kt * np.linalg.norm(ref, axis=1) > mu * fn
    assert 20 < slide.sum() < N - 20  # both branches exercised
    np.testing.assert_allclose(np.linalg.norm(ft[slide], axis=1), mu * fn[slide], rtol=1e-5)
    np.testing.assert_allclose(s_new[slide], -ft[slide] / kt, rtol=1e-5, atol=1e-12)
    stick = ~slide
    np.testing.assert_allclose(ft[stick], -kt * ref[stick] - gt * vt[stick], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(s_new[stick], ref[stick], rtol=1e-6, atol=1e-12)


def test_table_one_of_the_paper():
    # Guillard et al. 2015, Table I, E = 1.5 GPa, nu = 0.45, e = 0.6, d = 1.5 mm, rho = 2500:
    # particle-particle k_n* 24e6, k_t* 26e6, gamma_n* 2.6; particle-cylinder (same material,
    # R* = d/2, m* = m) k_n* 34e6 (the table's "34e7" is a typo), k_t* 37e6, gamma_n* 4.4. Two significant digits.
    mats = MaterialTable()
    glass = mats.add(Material("glass", 1.5e9, 0.45, 2500.0))
    cyl = mats.add(Material("cylinder", 1.5e9, 0.45))
    mats.set_pair(glass, glass, e=0.6, mu=0.5)
    mats.set_pair(glass, cyl, e=0.6, mu=0.5)
    d = 1.5e-3
    m = 2500.0 * math.pi * d**3 / 6
    pp = mats.effective(glass, glass)
    c = hertz_coefficients(pp["y_eff"], pp["g_eff"], pp["beta"], r_eff=d / 4, m_eff=m / 2)
    assert float(f"{c['kn']:.2g}") == 24e6
    assert float(f"{c['kt']:.2g}") == 26e6
    assert float(f"{c['gamma_n']:.2g}") == 2.6
    pc = mats.effective(glass, cyl)
    c = hertz_coefficients(pc["y_eff"], pc["g_eff"], pc["beta"], r_eff=d / 2, m_eff=m)
    assert float(f"{c['kn']:.2g}") == 34e6
    assert float(f"{c['kt']:.2g}") == 37e6
    assert float(f"{c['gamma_n']:.2g}") == 4.4
    # and the closed forms of the table itself
    nu = 0.45
    kn = 1.5e9 * math.sqrt(d) / (3 * (1 - nu**2))
    assert pytest.approx(kn, rel=1e-12) == hertz_coefficients(pp["y_eff"], pp["g_eff"], pp["beta"], d / 4, m / 2)["kn"]
