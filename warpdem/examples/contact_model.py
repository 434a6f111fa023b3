"""The contact model of the paper: its Table I from warpdem's materials, and a two-bead collision
against the Hertz closed forms.

    python -m warpdem.examples contact_model [--E 1.5e9] [--e 0.6] [--device cpu] [--steps-per-contact 400]

    table_one(E=1.5e9)          # the coefficients of Table I, warpdem's and the paper's expressions
    pair_collision(e=0.6)       # two beads meeting head on: force against overlap, contact time, restitution
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from warpdem.engine.materials import (
    STANDARD_GRAVITY,
    Material,
    MaterialTable,
    hertz_coefficients,
    hertz_contact_time,
    hertz_max_overlap,
)
from warpdem.engine.model import ModelBuilder
from warpdem.engine.simulation import Simulation

# The paper's Table I as printed (E = 1.5 GPa, nu = 0.45, e = 0.6, d = 1.5 mm, rho_g = 2500):
# particle-particle and particle-cylinder k_n* [N m^-3/2], k_t* [N m^-3/2], gamma_n*, gamma_t*
# [kg s^-1 m^-1/4]. The particle-cylinder k_n* is printed "34 x 10^7", a typo for 34 x 10^6
# (docs/physics.md, section 2).
TABLE_I_PRINTED = {
    "particle-particle": {"kn": 24e6, "kt": 26e6, "gamma_n": 2.6, "gamma_t": 2.7},
    "particle-cylinder": {"kn": 34e7, "kt": 37e6, "gamma_n": 4.4, "gamma_t": 4.6},
}
COEFFICIENTS = {
    "kn": "k_n* [N m^-3/2]",
    "kt": "k_t* [N m^-3/2]",
    "gamma_n": "gamma_n* [kg s^-1 m^-1/4]",
    "gamma_t": "gamma_t* [kg s^-1 m^-1/4]",
}


def table_one(
    E: float = 1.5e9, nu: float = 0.45, e: float = 0.6, d: float = 1.5e-3, density: float = 2500.0, mu: float = 0.5
) -> dict:
    """The coefficients of the paper's Table I from warpdem.engine.materials (LIGGGHTS definitions) for
    beads of modulus E [Pa], Poisson ratio nu, restitution e, diameter d [m] and density [kg/m3]
    against each other and against a cylinder of the same material (R* = d/2, m* = m): per
    contact kind, kn, kt [N m^-3/2], gamma_n, gamma_t [kg s^-1 m^-1/4] (warpdem) and the same
    from the paper's closed-form expressions (`paper_*`), plus E_star = E / (rho_g g d) and
    overlap_weight_over_d, the overlap under one bead's weight over d (how stiff the beads are
    compared with gravity)."""
    mats = MaterialTable()
    bead = mats.add(Material("bead", E, nu, density))
    cyl = mats.add(Material("cylinder", E, nu))  # the scenario default: the cylinder is made of the beads' material
    mats.set_pair(bead, bead, e=e, mu=mu)
    mats.set_pair(bead, cyl, e=e, mu=mu)
    m = density * math.pi * d**3 / 6
    beta = mats.effective(bead, bead)["beta"]
    kn_pp = E * math.sqrt(d) / (3 * (1 - nu**2))
    kn_pc = 2 * E / (3 * (1 - nu**2)) * math.sqrt(d / 2)
    ratio = 3 * (1 - nu) / (2 - nu)
    paper = {
        "particle-particle": {
            "kn": kn_pp,
            "kt": ratio * kn_pp,
            "gamma_n": -math.sqrt(5 / 2) * beta * math.sqrt(m * kn_pp),
            "gamma_t": -math.sqrt(5 / 3) * beta * math.sqrt(m * ratio * kn_pp),
        },
        "particle-cylinder": {
            "kn": kn_pc,
            "kt": ratio * kn_pc,
            "gamma_n": -math.sqrt(5) * beta * math.sqrt(math.sqrt(2) * m * kn_pc),
            "gamma_t": -math.sqrt(10 / 3) * beta * math.sqrt(math.sqrt(2) * m * ratio * kn_pc),
        },
    }
    out = {"E_star": E / (density * STANDARD_GRAVITY * d), "mass": m, "beta": beta}
    for kind, (other, r_eff, m_eff) in {"particle-particle": (bead, d / 4, m / 2), "particle-cylinder": (cyl, d / 2, m)}.items():
        eff = mats.effective(bead, other)
        c = hertz_coefficients(eff["y_eff"], eff["g_eff"], eff["beta"], r_eff, m_eff)
        c.update({f"paper_{k}": v for k, v in paper[kind].items()})
        c["overlap_weight_over_d"] = (m * STANDARD_GRAVITY / c["kn"]) ** (2 / 3) / d
        c["y_eff"], c["r_eff"], c["m_eff"] = eff["y_eff"], r_eff, m_eff
        out[kind] = c
    return out


def pair_collision(
    E: float = 1.5e9,
    nu: float = 0.45,
    e: float = 1.0,
    d: float = 1.5e-3,
    density: float = 2500.0,
    v: float = 0.05,
    steps_per_contact: int = 400,
    device: str = "cpu",
) -> dict:
    """Two beads meeting head on at +-v [m/s] without gravity or friction, one step at a time:
    overlap [m] and normal force [N] on bead 0 every step of the contact, with the Hertz closed
    forms for comparison: force_hertz = (4/3) Y* sqrt(R*) delta^1.5, max_overlap_hertz and
    contact_time_hertz [s] (elastic, docs/physics.md, section 6), and the measured max_overlap,
    contact_time and restitution (separation over approach speed)."""
    mats = MaterialTable()
    p = mats.add(Material("bead", E, nu, density))
    mats.set_pair(p, p, e=e, mu=0.0)
    R = 0.5 * d
    m = density * math.pi * d**3 / 6
    eff = mats.effective(p, p)
    tc = hertz_contact_time(eff["y_eff"], R / 2, m / 2, 2 * v)
    dt = tc / steps_per_contact
    gap = 2 * v * dt  # they touch after about one step
    b = ModelBuilder(mats, gravity=(0.0, 0.0, 0.0))
    b.add_particle((-R - gap / 2, 0.0, 0.0), R, p, v=(v, 0.0, 0.0))
    b.add_particle((R + gap / 2, 0.0, 0.0), R, p, v=(-v, 0.0, 0.0))
    sim = Simulation(b.finalize(device), dt=dt)
    overlap, force = [], []
    for _ in range(3 * steps_per_contact):
        sim.run(1)
        x = sim.positions()
        delta = 2 * R - float(np.linalg.norm(x[1] - x[0]))
        if delta > 0:
            overlap.append(delta)
            force.append(-float(sim.forces()[0, 0]))  # bead 0 is pushed towards -x
        elif overlap:
            break
    overlap, force = np.array(overlap), np.array(force)
    vel = sim.velocities()
    return {
        "overlap": overlap,
        "force": force,
        "force_hertz": 4.0 / 3.0 * eff["y_eff"] * math.sqrt(R / 2) * np.maximum(overlap, 0.0) ** 1.5,
        "max_overlap": float(overlap.max()),
        "max_overlap_hertz": hertz_max_overlap(eff["y_eff"], R / 2, m / 2, 2 * v),
        "contact_time": len(overlap) * dt,
        "contact_time_hertz": tc,
        "restitution": float((vel[1, 0] - vel[0, 0]) / (2 * v)),
        "dt": dt,
        "E": E,
        "e": e,
        "v": v,
        "d": d,
    }


def print_table_one(t: dict, printed: bool = False, out=sys.stdout):
    """Print a table_one result; printed: with the paper's printed values (E = 1.5 GPa)."""
    print(f"E* = E / (rho_g g d) = {t['E_star']:.3g}, beta = {t['beta']:.4f}, m = {t['mass']:.4g} kg", file=out)
    print(f"  {'':28s}{'warpdem':>11s}{'paper expr.':>13s}{'paper printed':>15s}", file=out)
    for kind in ("particle-particle", "particle-cylinder"):
        c = t[kind]
        print(f"  {kind}: overlap under one bead's weight = {c['overlap_weight_over_d']:.3g} d", file=out)
        for k, label in COEFFICIENTS.items():
            value = TABLE_I_PRINTED[kind][k] if printed else float("nan")
            print(f"    {label:26s}{c[k]:11.3g}{c['paper_' + k]:13.3g}{value:15.3g}", file=out)


def main(argv=None, out=sys.stdout) -> int:
    """Print Table I for modulus --E and a two-bead collision at restitution --e."""
    ap = argparse.ArgumentParser(prog="python -m warpdem.examples contact_model", description=__doc__.split("\n\n")[0])
    ap.add_argument("--E", type=float, default=1.5e9, help="Young's modulus [Pa] (default: the paper's 1.5 GPa)")
    ap.add_argument("--e", type=float, default=0.6, help="restitution coefficient of the collision")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--steps-per-contact", type=int, default=400, help="time steps per Hertz contact time")
    a = ap.parse_args(argv)
    print(f"Table I at E = {a.E:.3g} Pa, nu = 0.45, e = 0.6, d = 1.5 mm, rho_g = 2500 kg/m3", file=out)
    print_table_one(table_one(E=a.E), printed=a.E == 1.5e9, out=out)
    c = pair_collision(E=a.E, e=a.e, steps_per_contact=a.steps_per_contact, device=a.device)
    err = np.abs(c["force"] - c["force_hertz"]).max() / c["force"].max()
    print(
        f"two beads head on at 2 x {c['v']:g} m/s, e = {a.e:g}: max overlap {c['max_overlap']:.4g} m "
        f"(Hertz elastic {c['max_overlap_hertz']:.4g}), contact {c['contact_time']:.4g} s (Hertz {c['contact_time_hertz']:.4g}), "
        f"restitution {c['restitution']:.4f}, max |F - F_Hertz| / F_max = {err:.2g}",
        file=out,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
