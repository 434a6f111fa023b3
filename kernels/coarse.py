"""Coarse-graining kernels (one Warp module, so CI compiles it once): contact stress, volume
fraction and kinetic stress on a set of grid points, with a top-hat sphere of radius R
(docs/physics.md 5; Glasser & Goldhirsch 2001, MercuryDPM's boundary treatment for walls).

Everything is float64. A contact c is given by the centre x_i of its particle i, its branch
vector b (from the partner's centre, or from the contact point for walls and meshes, to x_i)
and its force f on i; its segment runs from x_i - b to x_i, so that bead-bead, wall and mesh
contacts are handled alike. sigma(x) = (1/V_R) sum_c f (outer) b W_c(x): with f the force on
i from j and b = x_i - x_j, a compressive contact (f along +b) gives a positive stress.

Loops are brute force (one thread per grid point, all contacts or beads): 4000 points x 1e6
contacts is ~4e9 cheap evaluations on a GPU.
"""

import warp as wp

PI = wp.constant(wp.float64(3.14159265358979323846))


@wp.func
def segment_fraction(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, R: wp.float64) -> wp.float64:
    """Fraction of the segment a->b inside the sphere of radius R centred at c (a point
    segment counts 1 if it lies strictly inside, else 0)."""
    zero = wp.float64(0.0)
    d = b - a
    ca = c - a
    l = wp.length(d)
    if l <= zero:
        if wp.dot(ca, ca) < R * R:
            return wp.float64(1.0)
        return zero
    u = d / l
    s0 = wp.dot(ca, u)
    q2 = wp.dot(ca, ca) - s0 * s0
    if q2 >= R * R:
        return zero
    h = wp.sqrt(R * R - wp.max(q2, zero))
    return wp.max(zero, wp.min(l, s0 + h) - wp.max(zero, s0 - h)) / l


@wp.func
def lens_volume(r: wp.float64, R: wp.float64, s: wp.float64) -> wp.float64:
    """Volume of the intersection of spheres of radii r and R whose centres are s apart."""
    if s >= r + R:
        return wp.float64(0.0)
    if s <= wp.abs(R - r):
        m = wp.min(r, R)
        return wp.float64(4.0) / wp.float64(3.0) * PI * m * m * m
    t = r + R - s
    dr = r - R
    return PI * t * t * (s * s + wp.float64(2.0) * s * (r + R) - wp.float64(3.0) * dr * dr) / (wp.float64(12.0) * s)


@wp.func
def sphere_volume(R: wp.float64) -> wp.float64:
    return wp.float64(4.0) / wp.float64(3.0) * PI * R * R * R


@wp.kernel
def contact_stress_grid(
    points: wp.array(dtype=wp.vec3d),  # grid points [m]
    centre: wp.array(dtype=wp.vec3d),  # x_i of each contact [m]
    branch: wp.array(dtype=wp.vec3d),  # b of each contact [m]
    force: wp.array(dtype=wp.vec3d),  # f on i [N]
    R: wp.float64,  # averaging radius [m]
    stress: wp.array(dtype=wp.mat33d),  # out [Pa]
):
    """sigma(x) = (1/V_R) sum_c f_c (outer) b_c W_c(x), one thread per grid point."""
    p = wp.tid()
    x = points[p]
    s = wp.mat33d()
    for c in range(centre.shape[0]):
        xi = centre[c]
        b = branch[c]
        w = segment_fraction(xi - b, xi, x, R)
        if w > wp.float64(0.0):
            s += wp.outer(force[c], b) * w
    stress[p] = s / sphere_volume(R)


@wp.kernel
def volume_fraction_grid(
    points: wp.array(dtype=wp.vec3d),
    positions: wp.array(dtype=wp.vec3d),
    radius: wp.array(dtype=wp.float64),
    R: wp.float64,
    phi: wp.array(dtype=wp.float64),
):
    """phi(x) = sum_i V_lens(r_i, R, |x_i - x|) / V_R, one thread per grid point."""
    p = wp.tid()
    x = points[p]
    v = wp.float64(0.0)
    for i in range(positions.shape[0]):
        v += lens_volume(radius[i], R, wp.length(positions[i] - x))
    phi[p] = v / sphere_volume(R)


@wp.kernel
def kinetic_stress_grid(
    points: wp.array(dtype=wp.vec3d),
    positions: wp.array(dtype=wp.vec3d),
    radius: wp.array(dtype=wp.float64),
    velocity: wp.array(dtype=wp.vec3d),  # [m/s]
    mass: wp.array(dtype=wp.float64),  # [kg]
    R: wp.float64,
    mean_velocity: wp.array(dtype=wp.vec3d),  # out: u(x) [m/s]
    stress: wp.array(dtype=wp.mat33d),  # out [Pa]
):
    """sigma_k(x) = (1/V_R) sum_i m_i w_i (v_i - u)(v_i - u), w_i = V_lens / (4/3 pi r_i^3)
    the fraction of bead i inside the sphere, u = sum m_i w_i v_i / sum m_i w_i (two passes)."""
    p = wp.tid()
    x = points[p]
    zero = wp.float64(0.0)
    msum = zero
    mv = wp.vec3d()
    for i in range(positions.shape[0]):
        r = radius[i]
        w = lens_volume(r, R, wp.length(positions[i] - x)) / sphere_volume(r)
        if w > zero:
            msum += mass[i] * w
            mv += velocity[i] * (mass[i] * w)
    u = wp.vec3d()
    if msum > zero:
        u = mv / msum
    s = wp.mat33d()
    if msum > zero:
        for i in range(positions.shape[0]):
            r = radius[i]
            w = lens_volume(r, R, wp.length(positions[i] - x)) / sphere_volume(r)
            if w > zero:
                dv = velocity[i] - u
                s += wp.outer(dv, dv) * (mass[i] * w)
    mean_velocity[p] = u
    stress[p] = s / sphere_volume(R)


@wp.kernel
def eval_segment_fraction(
    a: wp.array(dtype=wp.vec3d),
    b: wp.array(dtype=wp.vec3d),
    c: wp.array(dtype=wp.vec3d),
    R: wp.array(dtype=wp.float64),
    out: wp.array(dtype=wp.float64),
):
    """Elementwise segment_fraction (tests and host use)."""
    k = wp.tid()
    out[k] = segment_fraction(a[k], b[k], c[k], R[k])


@wp.kernel
def eval_lens_volume(
    r: wp.array(dtype=wp.float64),
    R: wp.array(dtype=wp.float64),
    s: wp.array(dtype=wp.float64),
    out: wp.array(dtype=wp.float64),
):
    """Elementwise lens_volume (tests and host use)."""
    k = wp.tid()
    out[k] = lens_volume(r[k], R[k], s[k])
