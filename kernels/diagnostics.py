"""Reductions for the time series: kinetic energy, angular momentum and contact counts."""

import warp as wp

from .types import radius_t, record, vec_v
from .walls import wall_gap

wp.set_module_options({"enable_backward": False})


@wp.kernel
def reduce_diagnostics(
    # model
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    # state in
    radius: wp.array(dtype=radius_t),
    inv_mass: wp.array(dtype=float),
    particle_id: wp.array(dtype=wp.int32),
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    mesh_contact_key: wp.array2d(dtype=wp.int32),
    # out
    kinetic_energy: wp.array(dtype=wp.float64),
    angular_momentum: wp.array(dtype=wp.vec3d),
    contacts: wp.array(dtype=wp.int32),
):
    """Kinetic energy [J] (translation + rotation, free particles), angular momentum about
    the origin [kg m^2/s] and contact counts
    (particle pairs, wall, mesh), reduced on the device for the time series."""
    i = wp.tid()
    im = inv_mass[i]
    if im > 0.0:
        m = wp.float64(1.0 / im)
        r = wp.float64(radius[i])
        vi = wp.vec3d(v[i])
        wi = wp.vec3d(w[i])
        e = wp.float64(0.5) * m * (wp.dot(vi, vi) + wp.float64(0.4) * r * r * wp.dot(wi, wi))
        wp.atomic_add(kinetic_energy, 0, e)
        wp.atomic_add(angular_momentum, 0, m * wp.cross(x[i], vi) + wp.float64(0.4) * m * r * r * wi)
    xi = x[i]
    pid = particle_id[i]
    n_pp = int(0)
    for s in range(nbr_count[i]):
        j = nbr_index[s, i]
        if particle_id[j] > pid:
            d = xi - x[j]
            rs = wp.float64(radius[i]) + wp.float64(radius[j])
            if wp.dot(d, d) < rs * rs:
                n_pp += 1
    n_w = int(0)
    for wl in range(wall_kind.shape[0]):
        gap, n = wall_gap(wall_kind[wl], wall_point[wl], wall_axis[wl], wall_radius[wl], xi)
        if gap < wp.float64(radius[i]):
            n_w += 1
    n_m = int(0)
    for s in range(mesh_contact_key.shape[0]):
        if mesh_contact_key[s, i] >= 0:
            n_m += 1
    if n_pp > 0:
        wp.atomic_add(contacts, 0, n_pp)
    if n_w > 0:
        wp.atomic_add(contacts, 1, n_w)
    if n_m > 0:
        wp.atomic_add(contacts, 2, n_m)


def diagnostics(model, state, contacts, kinetic_energy, angular_momentum, counts):
    """`reduce_diagnostics` into the three outputs (the caller zeroes them)."""
    m, st, c = model, state, contacts
    return record(
        reduce_diagnostics,
        st.particle_count,
        [
            m.wall_kind,
            m.wall_point,
            m.wall_axis,
            m.wall_radius,
            st.particle_radius,
            st.particle_inv_mass,
            st.particle_id,
            st.particle_x,
            st.particle_v,
            st.particle_w,
            c.nbr_count,
            c.nbr_index,
            c.mesh_contact_key,
            kinetic_energy,
            angular_momentum,
            counts,
        ],
        st.device,
    )
