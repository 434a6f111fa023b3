"""The impacts of the LIGGGHTS cross-check (issue 17), and the measurements taken from a run.

Pure numpy, no warpdem and no LIGGGHTS: `make_references.py` turns each case into a LIGGGHTS
input and stores what LIGGGHTS measured; the tests build the same impact in warpdem from the
stored case and take the same measurements with the same functions (`measure`).

Every case: one bead (or two) of d = 2 mm (R = 1 mm rounded to float32, or 1 mm: R below),
rho = 2500 kg/m3, E = 5 MPa or 70 GPa, nu = 0.3 or 0.45; walls and meshes of the bead's
material (so Y* = E / (2 (1 - nu^2)) against them, as for a pair); dt = T_R / 20 (T_R as
warpdem.rayleigh_time); gravity off except on the moving belt. The contact starts within the
first few steps (the gap is a few steps of approach); impact speed 0.5 m/s (relative, for a pair).
"""

from __future__ import annotations

import math

import numpy as np

# Bead radius [m]: 1 mm rounded to the nearest float32 (1.0000000475e-3), exact in float32 and
# float64 radius storage (kernels/types.py radius_t), so that these cases test the contact law
# alone. The "_r1mm" cases take R = 1 mm exactly, which float32 radii would store 4.75e-11 m too
# large, 1e-4 of the peak overlap at 70 GPa (issue 17 finding 3).
R = float(np.float32(1e-3))
R_NOMINAL = 1e-3
RHO = 2500.0  # [kg/m3]
V_IMPACT = 0.5  # impact speed [m/s]: relative speed of a pair, bead speed against a wall
STIFFNESS = (5e6, 7e10)  # E [Pa]
GAP_STEPS = 2.5  # initial gap = this many steps of normal approach


def rayleigh_time(radius, density, E, nu):
    """As warpdem.rayleigh_time (checked equal by the tests): pi R sqrt(rho/G) / (0.1631 nu + 0.8766)."""
    G = E / (2 * (1 + nu))
    return math.pi * radius * math.sqrt(density / G) / (0.1631 * nu + 0.8766)


def _mass(r):
    return RHO * 4.0 / 3.0 * math.pi * r**3


def _hertz_time(E, nu, pair, vn, r):
    """Elastic Hertz contact time 2.868 (m*^2 / (R* Y*^2 v))^(1/5) [s] (walls of the bead's material)."""
    y = E / (2 * (1 - nu**2))
    r_eff, m_eff = (r / 2, _mass(r) / 2) if pair else (r, _mass(r))
    return 2.868 * (m_eff**2 / (r_eff * y**2 * vn)) ** 0.2


def _tag(E, r=R):
    return ("5MPa" if E < 1e8 else "70GPa") + ("" if r == R else "_r1mm")


def _base(name, kind, E, nu, e, mu, vn, r=R):
    dt = rayleigh_time(r, RHO, E, nu) / 20
    tc = _hertz_time(E, nu, kind == "pair", vn, r)
    steps = int(math.ceil(GAP_STEPS + 1.4 * tc / dt)) + 5
    return {
        "name": name,
        "kind": kind,
        "E": E,
        "nu": nu,
        "density": RHO,
        "radius": r,
        "e": e,
        "mu": mu,
        "dt": dt,
        "steps": steps,
        "gravity": [0.0, 0.0, 0.0],
        "gap": GAP_STEPS * vn * dt,
    }


def head_on_pair(E, nu, e, r=R):
    """Two beads approaching along x at +-V/2."""
    c = _base(f"pair_headon_{_tag(E, r)}_nu{nu:g}_e{e:g}", "pair", E, nu, e, 0.3, V_IMPACT, r)
    h = r + c["gap"] / 2
    c.update(x=[[-h, 0, 0], [h, 0, 0]], v=[[V_IMPACT / 2, 0, 0], [-V_IMPACT / 2, 0, 0]], normal=[1, 0, 0], tangent=[0, 1, 0])
    return c


def oblique_pair(E, nu, angle, e=0.6, mu=0.3, r=R):
    """Two beads on the x axis, relative velocity V at `angle` [deg] from the line of centres."""
    a = math.radians(angle)
    vn, vt = V_IMPACT * math.cos(a), V_IMPACT * math.sin(a)
    c = _base(f"pair_oblique_{_tag(E, r)}_nu{nu:g}_{angle:g}deg", "pair", E, nu, e, mu, vn, r)
    h = r + c["gap"] / 2
    c.update(
        x=[[-h, 0, 0], [h, 0, 0]],
        v=[[vn / 2, vt / 2, 0], [-vn / 2, -vt / 2, 0]],
        normal=[1, 0, 0],
        tangent=[0, 1, 0],
        angle=angle,
    )
    return c


def oblique_plane(E, nu, angle, e=0.6, mu=0.3):
    """One bead onto the plane z = 0 (normal +z) at `angle` [deg] from the normal, sliding along +x."""
    a = math.radians(angle)
    vn, vt = V_IMPACT * math.cos(a), V_IMPACT * math.sin(a)
    c = _base(f"plane_oblique_{_tag(E)}_nu{nu:g}_{angle:g}deg", "plane", E, nu, e, mu, vn)
    c.update(
        x=[[0, 0, R + c["gap"]]],
        v=[[vt, 0, -vn]],
        normal=[0, 0, 1],
        tangent=[1, 0, 0],
        angle=angle,
        plane={"point": [0, 0, 0], "normal": [0, 0, 1]},
    )
    return c


# Mesh geometry [m]: a square plate of two triangles (diagonal y = x) and one lone triangle whose
# edge (x = 0) and vertex ((L, 0, 0)) the edge and vertex cases hit.
L = 5e-3
PLATE = {"vertices": [[-L, -L, 0], [L, -L, 0], [L, L, 0], [-L, L, 0]], "triangles": [[0, 1, 2], [0, 2, 3]]}
TRIANGLE = {"vertices": [[0, -L, 0], [L, 0, 0], [0, L, 0]], "triangles": [[0, 1, 2]]}


def mesh_face(E, nu, angle, e=0.6, mu=0.3):
    """Oblique impact on the face of the plate, at (L/2, -L/2) (3.5 mm from the diagonal)."""
    a = math.radians(angle)
    vn, vt = V_IMPACT * math.cos(a), V_IMPACT * math.sin(a)
    c = _base(f"mesh_face_{_tag(E)}_nu{nu:g}_{angle:g}deg", "mesh", E, nu, e, mu, vn)
    c.update(
        x=[[L / 2, -L / 2, R + c["gap"]]],
        v=[[vt, 0, -vn]],
        normal=[0, 0, 1],
        tangent=[1, 0, 0],
        angle=angle,
        mesh=PLATE,
        mesh_velocity=[0, 0, 0],
    )
    return c


def mesh_edge(E, nu, e=0.6, mu=0.3, tilt=45.0, slide=0.1):
    """Normal impact on the triangle's boundary edge x = 0 along the direction tilted `tilt` deg
    from +z towards -x (outside the triangle), plus a velocity `slide` [m/s] along the edge (+y)."""
    t = math.radians(tilt)
    n = [-math.sin(t), 0.0, math.cos(t)]
    c = _base(f"mesh_edge_{_tag(E)}_nu{nu:g}", "mesh", E, nu, e, mu, V_IMPACT)
    d = R + c["gap"]
    c.update(
        x=[[n[0] * d, 0.0, n[2] * d]],
        v=[[-V_IMPACT * n[0], slide, -V_IMPACT * n[2]]],
        normal=n,
        tangent=[0, 1, 0],
        mesh=TRIANGLE,
        mesh_velocity=[0, 0, 0],
    )
    return c


def mesh_vertex(E, nu, e=0.6, mu=0.3, tilt=45.0, slide=0.1):
    """Normal impact on the triangle's vertex (L, 0, 0) along the direction tilted `tilt` deg from
    +z towards +x (beyond the vertex), plus `slide` [m/s] along +y."""
    t = math.radians(tilt)
    n = [math.sin(t), 0.0, math.cos(t)]
    c = _base(f"mesh_vertex_{_tag(E)}_nu{nu:g}", "mesh", E, nu, e, mu, V_IMPACT)
    d = R + c["gap"]
    c.update(
        x=[[L + n[0] * d, 0.0, n[2] * d]],
        v=[[-V_IMPACT * n[0], slide, -V_IMPACT * n[2]]],
        normal=n,
        tangent=[0, 1, 0],
        mesh=TRIANGLE,
        mesh_velocity=[0, 0, 0],
    )
    return c


def moving_belt(E=5e6, nu=0.3, e=0.6, mu=0.3, belt=0.1, duration=12e-3, r=R):
    """A bead set on a plate (40 mm square) translating at `belt` [m/s] along +x, gravity -z: it
    slides, spins up and ends rolling (rigid-body estimate: slip ends after belt / (3.5 mu g))."""
    c = _base(f"mesh_belt_{_tag(E, r)}_nu{nu:g}", "mesh", E, nu, e, mu, V_IMPACT, r)
    big = 20e-3
    c.update(
        x=[[0.0, 0.0, r]],
        v=[[0.0, 0.0, 0.0]],
        normal=[0, 0, 1],
        tangent=[1, 0, 0],
        gravity=[0.0, 0.0, -9.81],
        mesh={"vertices": [[-big, -big, 0], [big, -big, 0], [big, big, 0], [-big, big, 0]], "triangles": [[0, 1, 2], [0, 2, 3]]},
        mesh_velocity=[belt, 0, 0],
        gap=0.0,
        steps=int(round(duration / c["dt"])),
        persistent=True,
    )
    return c


def all_cases():
    out = []
    for E in STIFFNESS:
        for nu in (0.3, 0.45):
            for e in (0.6, 0.9, 1.0):
                out.append(head_on_pair(E, nu, e))
        for angle in (5, 30, 60, 85):
            out.append(oblique_pair(E, 0.3, angle))
        out.append(oblique_pair(E, 0.45, 30))
        for angle in (5, 30, 60, 85):
            out.append(oblique_plane(E, 0.3, angle))
        out.append(oblique_plane(E, 0.45, 30))
        out.append(mesh_face(E, 0.3, 30))
        out.append(mesh_edge(E, 0.3))
        out.append(mesh_vertex(E, 0.3))
    out.append(moving_belt())
    out.append(moving_belt(E=7e10, duration=1e-3))  # 19k steps of 52 ns: still sliding at the end
    # R = 1 mm exactly: needs float64 radii (issue 17 finding 3)
    out += [
        head_on_pair(7e10, 0.3, 0.6, r=R_NOMINAL),
        oblique_pair(7e10, 0.3, 5, r=R_NOMINAL),
        oblique_pair(7e10, 0.3, 85, r=R_NOMINAL),
        moving_belt(r=R_NOMINAL),
    ]
    return out


# ------------------------------------------------------------------------------------------
# Measurements on a trajectory: arrays over the dumped steps 0..steps of
#   x (S, N, 3) positions, v (S, N, 3), w (S, N, 3) spins, f (S, N, 3) forces [SI].
# ------------------------------------------------------------------------------------------


def _closest_on_triangles(p, tri):
    """Closest points on triangles tri (T, 3, 3) to p (3,) (Ericson, Real-Time Collision Detection 5.1.5)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    out = np.empty_like(a)
    for k in range(len(a)):
        if d1[k] <= 0 and d2[k] <= 0:
            q = a[k]
        elif d3[k] >= 0 and d4[k] <= d3[k]:
            q = b[k]
        elif d6[k] >= 0 and d5[k] <= d6[k]:
            q = c[k]
        elif vc[k] <= 0 and d1[k] >= 0 and d3[k] <= 0:
            q = a[k] + d1[k] / (d1[k] - d3[k]) * ab[k]
        elif vb[k] <= 0 and d2[k] >= 0 and d6[k] <= 0:
            q = a[k] + d2[k] / (d2[k] - d6[k]) * ac[k]
        elif va[k] <= 0 and (d4[k] - d3[k]) >= 0 and (d5[k] - d6[k]) >= 0:
            q = b[k] + (d4[k] - d3[k]) / ((d4[k] - d3[k]) + (d5[k] - d6[k])) * (c[k] - b[k])
        else:
            den = 1.0 / (va[k] + vb[k] + vc[k])
            q = a[k] + ab[k] * vb[k] * den + ac[k] * vc[k] * den
        out[k] = q
    return out


def overlaps(case, x):
    """Overlap [m] of bead 0 with its partner (bead 1, the plane, or the nearest mesh triangle)
    per step, and the contact normal per step (unit, oriented as case["normal"]: from bead 0 to
    bead 1 for a pair, out of the wall for walls and meshes)."""
    r = case["radius"]
    if case["kind"] == "pair":
        dx = x[:, 1] - x[:, 0]
        dist = np.linalg.norm(dx, axis=1)
        return 2 * r - dist, dx / dist[:, None]
    if case["kind"] == "plane":
        p, n = np.asarray(case["plane"]["point"]), np.asarray(case["plane"]["normal"], dtype=np.float64)
        return r - (x[:, 0] - p) @ n, np.tile(n, (len(x), 1))
    verts = np.asarray(case["mesh"]["vertices"], dtype=np.float64)
    tris = np.asarray(case["mesh"]["triangles"])
    vel = np.asarray(case["mesh_velocity"], dtype=np.float64)
    out = np.empty(len(x))
    nrm = np.empty((len(x), 3))
    for s in range(len(x)):
        tri = (verts + vel * s * case["dt"])[tris]
        q = _closest_on_triangles(x[s, 0], tri)
        dq = x[s, 0] - q
        dist = np.linalg.norm(dq, axis=1)
        k = int(np.argmin(dist))
        out[s] = r - dist[k]
        nrm[s] = dq[k] / dist[k]
    return out, nrm


def _crossing(t, d, k):
    """Time where d crosses 0 between samples k-1 and k (linear interpolation)."""
    return t[k - 1] + (t[k] - t[k - 1]) * d[k - 1] / (d[k - 1] - d[k])


def measure(case, x, v, w, f):
    """The compared quantities (floats, SI) of one run; see README.md."""
    x, v, w, f = (np.asarray(a, dtype=np.float64) for a in (x, v, w, f))
    dt = case["dt"]
    t = np.arange(len(x)) * dt
    n, tg = np.asarray(case["normal"], dtype=np.float64), np.asarray(case["tangent"], dtype=np.float64)
    axis = np.cross(n, tg)  # spin axis of a rolling-type rotation (n x t)
    d, nrm = overlaps(case, x)
    out = {"delta_max": float(d.max()), "f_max": float(np.linalg.norm(f[:, 0], axis=1).max())}
    if case.get("persistent"):
        # moving belt: the bead's velocity and spin at 8 times, and the mean tangential force
        idx = np.linspace(0, len(x) - 1, 9).round().astype(int)[1:]
        out["sample_steps"] = idx.tolist()
        out["vt"] = (v[idx, 0] @ tg).tolist()
        out["spin"] = (w[idx, 0] @ axis).tolist()
        out["vn"] = (v[idx, 0] @ n).tolist()
        out["ft_mean"] = float(np.mean(f[len(x) // 10 :, 0] @ tg))
        out["delta_end"] = float(d[-1])
        return out
    inside = d > 0
    k_in = int(np.argmax(inside))
    k_out = len(d) - int(np.argmax(inside[::-1]))  # first sample after the contact
    if not inside.any() or k_in == 0 or k_out >= len(d) or inside[k_out:].any() or not inside[k_in:k_out].all():
        raise ValueError(f"{case['name']}: not one clean contact inside the run (steps in contact: {int(inside.sum())})")
    out["t_contact"] = float(_crossing(t, d, k_out) - _crossing(t, d, k_in))
    out["steps_in_contact"] = int(inside.sum())
    v0, v1, w0 = v[0], v[-1], w[-1]
    if case["kind"] == "pair":
        rel_in, rel_out = v0[0] - v0[1], v1[0] - v1[1]
        out["spin1"] = float(w0[1] @ axis)
        out["vt1"] = float(v1[1] @ tg)
    else:
        vw = np.asarray(case.get("mesh_velocity", [0, 0, 0]), dtype=np.float64)
        rel_in, rel_out = v0[0] - vw, v1[0] - vw
    out["vn_in"] = float(rel_in @ n)
    out["vn"] = float(v1[0] @ n)
    out["vt"] = float(v1[0] @ tg)
    out["spin"] = float(w0[0] @ axis)
    # normal restitution: the relative normal velocity along the normal at separation
    out["restitution"] = float(-(rel_out @ nrm[k_out]) / (rel_in @ n))
    out["v_out"] = v1[0].tolist()
    out["w_out"] = w0[0].tolist()
    return out
