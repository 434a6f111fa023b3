"""Time integration: the clock and prescribed mesh motion, the mesh pose, and velocity Verlet
(as LIGGGHTS `nve/sphere`), with the rebuild, NaN and domain checks of the drift. The half
kicks add in float64 and store in `types.vec_v`."""

import warp as wp

from .geometry import rotate_about_axis
from .types import Flag, record, vec_v

wp.set_module_options({"enable_backward": False})


@wp.kernel
def advance_clock(
    # control
    dt: wp.array(dtype=wp.float64),
    mesh_omega: wp.array(dtype=wp.float64),
    mesh_velocity: wp.array(dtype=wp.vec3d),
    force_rebuild_every: int,
    # state in/out
    time: wp.array(dtype=wp.float64),
    step: wp.array(dtype=wp.int64),
    mesh_angle: wp.array(dtype=wp.float64),
    mesh_offset: wp.array(dtype=wp.vec3d),
    # state out
    mesh_force: wp.array(dtype=wp.vec3d),
    mesh_torque: wp.array(dtype=wp.vec3d),
    flags: wp.array(dtype=wp.int32),
):
    """One thread: advance time and the prescribed mesh motion, and clear the mesh force
    reductions (the wall sums are made on demand: `sum_wall_forces`)."""
    h = dt[0]
    time[0] = time[0] + h
    step[0] = step[0] + wp.int64(1)
    if force_rebuild_every > 0:
        if step[0] % wp.int64(force_rebuild_every) == wp.int64(0):
            flags[Flag.REBUILD] = 1
    for m in range(mesh_angle.shape[0]):
        mesh_angle[m] = mesh_angle[m] + mesh_omega[m] * h
        mesh_offset[m] = mesh_offset[m] + mesh_velocity[m] * h
        mesh_force[m] = wp.vec3d(0.0, 0.0, 0.0)
        mesh_torque[m] = wp.vec3d(0.0, 0.0, 0.0)


@wp.kernel
def update_mesh_vertices(
    # model
    vertex_local: wp.array(dtype=wp.vec3d),
    vertex_mesh: wp.array(dtype=wp.int32),
    mesh_pivot: wp.array(dtype=wp.vec3d),
    mesh_axis: wp.array(dtype=wp.vec3d),
    half_skin_sq: wp.float64,
    # state in
    mesh_angle: wp.array(dtype=wp.float64),
    mesh_offset: wp.array(dtype=wp.vec3d),
    vertex_at_build: wp.array(dtype=wp.vec3d),
    # state out
    vertex_world: wp.array(dtype=wp.vec3d),
    flags: wp.array(dtype=wp.int32),
):
    """World position of each vertex: pivot + offset + R(axis, angle) (local - pivot)."""
    v = wp.tid()
    m = vertex_mesh[v]
    p = mesh_pivot[m]
    xw = p + mesh_offset[m] + rotate_about_axis(vertex_local[v] - p, mesh_axis[m], mesh_angle[m])
    vertex_world[v] = xw
    d = xw - vertex_at_build[v]
    if wp.dot(d, d) > half_skin_sq:
        flags[Flag.REBUILD] = 1


@wp.struct
class Integrator:
    """What the half kicks and the drift read besides the state: masses, gravity, damping,
    the time step and the rebuild and domain checks."""

    inv_mass: wp.array(dtype=float)  # [1/kg], 0: fixed particle
    inv_inertia: wp.array(dtype=float)  # [1/(kg m^2)]
    gravity: wp.array(dtype=wp.vec3d)  # [m/s^2], one element
    damping: float  # [1/s]
    dt: wp.array(dtype=wp.float64)  # [s], one element (a device array: graphs replay it)
    x_at_build: wp.array(dtype=wp.vec3d)  # [m], positions at the last rebuild
    half_skin_sq: wp.float64  # [m^2]
    check_domain: int
    domain_lo: wp.vec3d  # [m]
    domain_hi: wp.vec3d  # [m]


@wp.func
def half_kick(
    vi: wp.vec3d,
    wi: wp.vec3d,
    fi: wp.vec3,
    ti: wp.vec3,
    fe: wp.vec3,
    im: float,
    inv_i: float,
    g: wp.vec3d,
    damping: float,
    h: wp.float64,
):
    """v += a dt/2, w += alpha dt/2 with a = (f + f_ext)/m + g - damping v [m/s^2], in float64:
    at small dt the increment is a few float32 ulps of v, and a float32 sum would round it
    with a bias."""
    hh = wp.float64(0.5) * h
    dmp = wp.float64(damping)
    a = wp.vec3d(fi + fe) * wp.float64(im) + g - dmp * vi
    alpha = wp.vec3d(ti) * wp.float64(inv_i) - dmp * wi
    return vi + a * hh, wi + alpha * hh


@wp.func
def drift(
    i: int, vi: wp.vec3d, wi: wp.vec3d, h: wp.float64, p: Integrator, x: wp.array(dtype=wp.vec3d), flags: wp.array(dtype=wp.int32)
):
    """x += v dt [m]; flags a NaN, a particle outside the domain, and a move of more than half
    the skin since the last build (Flag.REBUILD)."""
    xi = x[i] + vi * h
    x[i] = xi
    if not (wp.isfinite(xi) and wp.isfinite(vi) and wp.isfinite(wi)):
        flags[Flag.NAN] = 1
    if p.check_domain != 0:
        for k in range(3):
            if xi[k] < p.domain_lo[k] or xi[k] > p.domain_hi[k]:
                flags[Flag.LOST] = 1
    d = xi - p.x_at_build[i]
    if wp.dot(d, d) > p.half_skin_sq:
        flags[Flag.REBUILD] = 1


@wp.func
def total_force(
    i: int,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    near_flag: wp.array(dtype=wp.int32),
    scratch_mesh_f: wp.array(dtype=wp.vec3),
    scratch_mesh_t: wp.array(dtype=wp.vec3),
):
    """Contact force [N] and torque [N m]: the particle kernel's, plus for a near-mesh particle
    the mesh kernel's from its near slot near_flag[i] - 1 (written back to f and torque)."""
    fi = f[i]
    ti = torque[i]
    kn = near_flag[i]
    if kn > 0:
        fi = fi + scratch_mesh_f[kn - 1]
        ti = ti + scratch_mesh_t[kn - 1]
        f[i] = fi
        torque[i] = ti
    return fi, ti


@wp.kernel
def integrate_begin(
    p: Integrator,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    f_ext: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
    flags: wp.array(dtype=wp.int32),
):
    """Velocity Verlet, first half: v += a dt/2, w += alpha dt/2, x += v dt.

    a = (f + f_ext)/m + g - damping v. Particles with inv_mass = 0 are fixed.
    Sets Flag.REBUILD when the particle moved more than half the skin since the last build.
    """
    i = wp.tid()
    im = p.inv_mass[i]
    if im == 0.0:
        return
    h = p.dt[0]
    vi, wi = half_kick(
        wp.vec3d(v[i]), wp.vec3d(w[i]), f[i], torque[i], f_ext[i], im, p.inv_inertia[i], p.gravity[0], p.damping, h
    )
    v[i] = vec_v(vi)
    w[i] = vec_v(wi)
    drift(i, vi, wi, h, p, x, flags)


@wp.kernel
def integrate_end(
    p: Integrator,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    f_ext: wp.array(dtype=wp.vec3),
    near_flag: wp.array(dtype=wp.int32),
    scratch_mesh_f: wp.array(dtype=wp.vec3),
    scratch_mesh_t: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
):
    """Velocity Verlet, second half: v += a dt/2 with the new forces (`total_force`: the mesh
    kernel leaves its forces in near slots, so that it can run beside the particle kernel)."""
    i = wp.tid()
    im = p.inv_mass[i]
    if im == 0.0:
        return
    fi, ti = total_force(i, f, torque, near_flag, scratch_mesh_f, scratch_mesh_t)
    vi, wi = half_kick(wp.vec3d(v[i]), wp.vec3d(w[i]), fi, ti, f_ext[i], im, p.inv_inertia[i], p.gravity[0], p.damping, p.dt[0])
    v[i] = vec_v(vi)
    w[i] = vec_v(wi)


@wp.kernel
def integrate_end_begin(
    p: Integrator,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    f_ext: wp.array(dtype=wp.vec3),
    near_flag: wp.array(dtype=wp.int32),
    scratch_mesh_f: wp.array(dtype=wp.vec3),
    scratch_mesh_t: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
    flags: wp.array(dtype=wp.int32),
):
    """`integrate_end` of one step and `integrate_begin` of the next in one pass, inside a
    block of steps: the same arithmetic in the same order (bitwise the same state), with the
    velocities, forces and masses read once instead of twice."""
    i = wp.tid()
    im = p.inv_mass[i]
    if im == 0.0:
        return
    h = p.dt[0]
    g = p.gravity[0]
    inv_i = p.inv_inertia[i]
    fe = f_ext[i]
    fi, ti = total_force(i, f, torque, near_flag, scratch_mesh_f, scratch_mesh_t)
    vi, wi = half_kick(wp.vec3d(v[i]), wp.vec3d(w[i]), fi, ti, fe, im, inv_i, g, p.damping, h)
    # rounded to the storage type between the kicks, as integrate_end stores and integrate_begin reads
    vi, wi = half_kick(wp.vec3d(vec_v(vi)), wp.vec3d(vec_v(wi)), fi, ti, fe, im, inv_i, g, p.damping, h)
    v[i] = vec_v(vi)
    w[i] = vec_v(wi)
    drift(i, vi, wi, h, p, x, flags)


# ----------------------------------------------------------------------------------------
# launch wrappers: each returns the recorded wp.Launch (None when there is nothing to launch)
# ----------------------------------------------------------------------------------------


def clock(state, control, force_rebuild_every: int):
    return record(
        advance_clock,
        1,
        [
            control.dt,
            control.mesh_omega,
            control.mesh_velocity,
            int(force_rebuild_every),
            state.time,
            state.step,
            state.mesh_angle,
            state.mesh_offset,
            state.mesh_force,
            state.mesh_torque,
            state.flags,
        ],
        state.device,
    )


def mesh_vertices(model, state, contacts, half_skin_sq: float):
    return record(
        update_mesh_vertices,
        model.mesh_vertex_count,
        [
            model.vertex_local,
            model.vertex_mesh,
            model.mesh_pivot,
            model.mesh_axis,
            wp.float64(half_skin_sq),
            state.mesh_angle,
            state.mesh_offset,
            contacts.vertex_at_build,
            state.vertex_world,
            state.flags,
        ],
        state.device,
    )


def integrator(state, control, contacts, half_skin_sq: float, domain) -> Integrator:
    """The Integrator of `state`; domain: ((x0, y0, z0), (x1, y1, z1)) [m] to check, or None."""
    p = Integrator()
    p.inv_mass, p.inv_inertia, p.gravity = state.particle_inv_mass, state.particle_inv_inertia, control.gravity
    p.damping, p.dt, p.x_at_build, p.half_skin_sq = (
        float(control.damping),
        control.dt,
        contacts.x_at_build,
        wp.float64(half_skin_sq),
    )
    if domain is None:
        p.check_domain, p.domain_lo, p.domain_hi = 0, wp.vec3d(0.0, 0.0, 0.0), wp.vec3d(0.0, 0.0, 0.0)
    else:
        p.check_domain, p.domain_lo, p.domain_hi = 1, wp.vec3d(*domain[0]), wp.vec3d(*domain[1])
    return p


def begin(state, contacts, p: Integrator):
    """First half kick and drift."""
    st = state
    return record(
        integrate_begin,
        st.particle_count,
        [p, st.particle_f, st.particle_t, st.particle_f_ext, st.particle_x, st.particle_v, st.particle_w, st.flags],
        st.device,
    )


def end(state, contacts, p: Integrator):
    """Second half kick, with the mesh forces of the near slots."""
    st, c = state, contacts
    return record(
        integrate_end,
        st.particle_count,
        [
            p,
            st.particle_f,
            st.particle_t,
            st.particle_f_ext,
            c.near_flag,
            c.scratch_mesh_f,
            c.scratch_mesh_t,
            st.particle_v,
            st.particle_w,
        ],
        st.device,
    )


def end_begin(state, contacts, p: Integrator):
    """`end` of one step and `begin` of the next, in one pass."""
    st, c = state, contacts
    return record(
        integrate_end_begin,
        st.particle_count,
        [
            p,
            st.particle_f,
            st.particle_t,
            st.particle_f_ext,
            c.near_flag,
            c.scratch_mesh_f,
            c.scratch_mesh_t,
            st.particle_x,
            st.particle_v,
            st.particle_w,
            st.flags,
        ],
        st.device,
    )
