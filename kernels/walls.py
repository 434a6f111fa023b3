"""Particle-wall contacts with the analytic walls (`types.WallKind`): the gap and normal, the
contact law against a wall (also the mesh's, whose features are walls locally), the walls'
share of the particle walk, and the per-wall sums of the forces the host asks for."""

import warp as wp

from .contact_law import coulomb_cap, hertz_normal_force, hertz_tangential_coefficients, tangential_spring_update
from .types import ContactKind, ContactRecord, Flag, PairMaterial, WallKind, radius_t, record, record_contact, vec_v

wp.set_module_options({"enable_backward": False})

# The bits of a walk's wall mask (`add_wall_forces`): bit wl for the walls below
# WALL_MASK_BITS; a caller that keeps no mask passes every bit.
WALL_MASK_BITS = wp.constant(31)
ALL_WALLS_LIVE = wp.constant(-1)


@wp.func
def wall_gap(kind: int, point: wp.vec3d, axis: wp.vec3d, wall_radius: wp.float64, xi: wp.vec3d):
    """Distance [m] from the particle centre to an analytic wall and the unit normal from the
    wall towards the centre."""
    if kind == WallKind.PLANE:
        return wp.dot(xi - point, axis), wp.vec3(axis)
    rel = xi - point
    radial = rel - axis * wp.dot(rel, axis)
    rho = wp.length(radial)
    if rho == wp.float64(0.0):
        return wall_radius, wp.vec3(0.0)
    u = wp.vec3(radial / rho)
    if kind == WallKind.CYLINDER_INSIDE:
        return wall_radius - rho, -u
    return rho - wall_radius, u


@wp.func
def wall_lever(ri: wp.float64, gap: wp.float64):
    """The distance [m] from the centre of a particle of radius ri to its contact point with a
    wall at distance gap: r - delta/2 = (r + gap)/2, in float64 (`wall_contact`)."""
    return wp.float64(0.5) * (ri + gap)


@wp.func
def wall_contact(
    delta: float,
    n: wp.vec3,
    vr: wp.vec3,
    wi: wp.vec3,
    ri: float,
    mi: float,
    y_eff: float,
    g_eff: float,
    beta: float,
    mu: float,
    spring: wp.vec3,
    h: float,
):
    """Force [N] and torque [N m] on a particle from a wall (R* = r, m* = m), with the new spring;
    vr is the particle's velocity relative to the wall's at the contact [m/s], wi its spin [rad/s].

    The contact point is at c = r - delta/2 from the centre, as between two particles: the
    lever arm of the torque and of the spin's share of the sliding velocity. It is LIGGGHTS'
    (`fix wall/gran`, meshes included), which gave the paper's results; the geometric point
    on the wall surface, r - delta, differs by O(delta/r) (tangential rebound and spin up to
    8 % and 33 % apart on oblique impacts at 5 MPa). The walls' and meshes' torques take the
    same point (`wall_lever`), so the angular momentum of particle and wall balances."""
    c = ri - 0.5 * delta
    vn = wp.dot(vr, n)
    vt = vr - n * vn
    vtr = vt + wp.cross(n, wi * c)
    fn = hertz_normal_force(delta, vn, y_eff, ri, mi, beta)
    kt, gamma_t = hertz_tangential_coefficients(delta, g_eff, ri, mi, beta)
    s = tangential_spring_update(spring, vtr, n, h)
    ft, s = coulomb_cap(s, vtr, fn, kt, gamma_t, mu)
    force = n * fn + ft
    tq = -c * wp.cross(n, ft)
    return force, tq, s


@wp.func
def add_wall_forces(
    i: int,
    pid_i: int,
    xi: wp.vec3d,
    ri: wp.float64,
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    wall_material: wp.array(dtype=wp.int32),
    pairs: PairMaterial,
    max_overlap_fraction: float,
    h: float,
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    wall_spring: wp.array2d(dtype=wp.vec3),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    live: int,
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
    fsum: wp.vec3,
    tsum: wp.vec3,
):
    """fsum, tsum plus the force [N] and torque [N m] of every analytic wall particle i
    touches, and the mask of the walls it touches now; updates its wall springs and leaves each
    wall's force in wall_contact_force[wl, i]. A wall it does not touch gets a zero spring and
    force (`sum_wall_forces` reads them) where `live` has its bit: the walls whose spring or
    force may be non-zero (ALL_WALLS_LIVE when the caller keeps no mask; walls from
    WALL_MASK_BITS on are always cleared)."""
    nm = pairs.n_materials
    vi = wp.vec3(v[i])
    wi = wp.vec3(w[i])
    r = float(ri)
    im = inv_mass[i]
    mi = float(0.0)
    if im > 0.0:
        mi = 1.0 / im
    now = int(0)
    for wl in range(wall_kind.shape[0]):
        gap, n = wall_gap(wall_kind[wl], wall_point[wl], wall_axis[wl], wall_radius[wl], xi)
        delta = float(ri - gap)  # in float64: the gap is ~r, the overlap ~1e-5 r
        if delta > 0.0 and im > 0.0:
            if wl < WALL_MASK_BITS:
                now = now | (1 << wl)
            if delta > max_overlap_fraction * 2.0 * r:
                flags[Flag.WALL_OVERLAP] = 1
            k = material[i] * nm + wall_material[wl]
            force, tq, spring = wall_contact(
                delta,
                n,
                vi,
                wi,
                r,
                mi,
                pairs.y_eff[k],
                pairs.g_eff[k],
                pairs.beta[k],
                pairs.mu[k],
                wall_spring[wl, i],
                h,
            )
            wall_spring[wl, i] = spring
            wall_contact_force[wl, i] = force
            fsum = fsum + force
            tsum = tsum + tq
            if rec.enabled != 0:
                record_contact(rec, ContactKind.WALL, pid_i, wl, force, wp.vec3d(n) * wall_lever(ri, gap), flags)
        elif wl >= WALL_MASK_BITS or ((live >> wl) & 1) != 0:
            wall_spring[wl, i] = wp.vec3(0.0)
            wall_contact_force[wl, i] = wp.vec3(0.0)
    return fsum, tsum, now


@wp.kernel
def sum_wall_forces(
    # model
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    # state in
    x: wp.array(dtype=wp.vec3d),
    radius: wp.array(dtype=radius_t),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    # out
    wall_force: wp.array(dtype=wp.vec3d),
    wall_torque: wp.array(dtype=wp.vec3d),
):
    """One thread per particle, on the host's demand (outside any step): adds the force [N] on
    each wall from this particle at the last evaluation of the particle forces, and its torque
    [N m] about the origin, into wall_force / wall_torque (zeroed by the caller). The contact
    point (`wall_lever`) is recomputed from the current position, which is the evaluation's: the drift
    comes before the evaluation in a step (integrate_begin), the step's end (integrate_end)
    changes only v and w. Kept out of the step: float64 atomics on one address per wall cost
    a GPU more there than the per-bead stores."""
    i = wp.tid()
    xi = x[i]
    ri = wp.float64(radius[i])
    for wl in range(wall_kind.shape[0]):
        force = wall_contact_force[wl, i]
        if force[0] != 0.0 or force[1] != 0.0 or force[2] != 0.0:  # skipping a zero adds nothing
            gap, n = wall_gap(wall_kind[wl], wall_point[wl], wall_axis[wl], wall_radius[wl], xi)
            fw = -wp.vec3d(force)
            wp.atomic_add(wall_force, wl, fw)
            wp.atomic_add(wall_torque, wl, wp.cross(xi - wp.vec3d(n) * wall_lever(ri, gap), fw))


# ----------------------------------------------------------------------------------------
# launch wrapper: returns the recorded wp.Launch (None when there is nothing to launch)
# ----------------------------------------------------------------------------------------


def wall_sums(model, state, contacts, wall_force, wall_torque):
    """`sum_wall_forces` into wall_force, wall_torque (the caller zeroes them)."""
    m, st = model, state
    if not m.wall_count:
        return None
    return record(
        sum_wall_forces,
        st.particle_count,
        [
            m.wall_kind,
            m.wall_point,
            m.wall_axis,
            m.wall_radius,
            st.particle_x,
            st.particle_radius,
            contacts.wall_contact_force,
            wall_force,
            wall_torque,
        ],
        st.device,
    )
