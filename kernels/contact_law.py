"""Hertz-Mindlin contact law with tangential history, as LIGGGHTS `model hertz tangential history`.

Small pure functions, one per piece of the law, called from the contact kernels (particle_contacts,
walls, mesh_contacts) and unit-tested alone (tests/test_contact_law.py). All quantities SI and
float32: the overlap and the relative velocity are formed in float64 (positions, radii,
velocities) and then rounded, so they keep float32's relative precision however small they are.

Sign convention (LIGGGHTS): n points from partner j to particle i, v_n = (v_i - v_j) . n is
negative on approach, and F_n = k_n delta - gamma_n v_n is the force on i along n, so the
damping term resists the relative normal motion.
"""

import warp as wp

# sqrt(5/6), the LIGGGHTS prefactor of the damping coefficients.
SQRT_FIVE_SIXTHS = wp.constant(0.9128709291752769)


@wp.func
def hertz_normal_force(delta: float, vn: float, y_eff: float, r_eff: float, m_eff: float, beta: float):
    """Normal force [N] on i along n, for overlap delta [m] and normal velocity vn [m/s].

    k_n = 4/3 Y* sqrt(R* delta), S_n = 2 Y* sqrt(R* delta), gamma_n = -2 sqrt(5/6) beta sqrt(S_n m*).
    Not clipped at zero (LIGGGHTS default `limitForce off`).
    """
    root = wp.sqrt(r_eff * delta)
    kn = (4.0 / 3.0) * y_eff * root
    sn = 2.0 * y_eff * root
    gamma_n = -2.0 * SQRT_FIVE_SIXTHS * beta * wp.sqrt(sn * m_eff)
    return kn * delta - gamma_n * vn


@wp.func
def hertz_tangential_coefficients(delta: float, g_eff: float, r_eff: float, m_eff: float, beta: float):
    """Tangential stiffness k_t = S_t = 8 G* sqrt(R* delta) [N/m] and damping gamma_t [kg/s]."""
    kt = 8.0 * g_eff * wp.sqrt(r_eff * delta)
    gamma_t = -2.0 * SQRT_FIVE_SIXTHS * beta * wp.sqrt(kt * m_eff)
    return kt, gamma_t


@wp.func
def tangential_spring_update(spring: wp.vec3, vt: wp.vec3, n: wp.vec3, dt: float):
    """Advance the tangential spring [m]: s += v_t dt, then project onto the plane normal to n.

    LIGGGHTS projects without rescaling the length; v_t includes the rotational part.
    """
    s = spring + vt * dt
    return s - n * wp.dot(s, n)


@wp.func
def coulomb_cap(spring: wp.vec3, vt: wp.vec3, fn: float, kt: float, gamma_t: float, mu: float):
    """Tangential force [N] on i and the (possibly rescaled) spring [m].

    F_t = -k_t s - gamma_t v_t. If |k_t s| > mu |F_n| the contact slides: |F_t| = mu |F_n|
    along -s and the spring is reset to s = -F_t / k_t (no damping while sliding).
    """
    ft = -kt * spring - gamma_t * vt
    f_spring = kt * wp.length(spring)
    f_friction = mu * wp.abs(fn)
    s = spring
    if f_spring > f_friction:
        s = spring * (f_friction / f_spring)
        ft = -kt * s
    return ft, s
