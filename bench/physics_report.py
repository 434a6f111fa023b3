"""Print measured vs. closed-form values of the contact-law checks (docs/physics.md section 6).

    python bench/physics_report.py [--device cpu|cuda:0]

The same set-ups as tests/test_impacts.py, with the numbers printed instead of asserted.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import warp as wp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import warpdem as wd  # noqa: E402
from warpdem.engine.materials import hertz_contact_time  # noqa: E402


def mats(E, nu, rho, e, mu):
    t = wd.MaterialTable()
    p = t.add(wd.Material("p", E, nu, rho))
    w = t.add(wd.Material("w", math.inf, nu))
    t.set_pair(p, p, e=e, mu=mu)
    t.set_pair(p, w, e=e, mu=mu)
    return t, p, w


def pair_impact(device, E, nu, rho, R, v, e=1.0, per_contact=1000):
    t, p, _ = mats(E, nu, rho, e, 0.0)
    b = wd.ModelBuilder(t, gravity=(0, 0, 0))
    gap = 1e-3 * R
    b.add_particle((-R - gap, 0, 0), R, p, v=(v, 0, 0))
    b.add_particle((R + gap, 0, 0), R, p, v=(-v, 0, 0))
    eff = t.effective(p, p)
    m = rho * 4 / 3 * math.pi * R**3
    tc = hertz_contact_time(eff["y_eff"], R / 2, m / 2, 2 * v)
    dt = tc / per_contact
    sim = wd.Simulation(b.finalize(device), dt=dt)
    dmax = fmax = 0.0
    n_in = 0
    for _ in range(int((2 * gap / (2 * v) + 1.3 * tc) / dt)):
        sim.run(1)
        x = sim.positions()
        d = 2 * R - math.dist(x[0], x[1])
        n_in += d > 0
        dmax = max(dmax, d)
        fmax = max(fmax, abs(sim.forces()[0, 0]))
    return dmax, fmax, n_in * dt, sim.velocities()[1, 0] / v, eff, m, tc


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    rows = []
    dmax, fmax, tin, _, eff, m, tc = pair_impact(args.device, 4.8e10, 0.2, 2800.0, 0.01, 10.0)
    rows += [
        ("C&O test 1 delta_max [um]", dmax * 1e6, 274.0),
        ("C&O test 1 F_max [kN]", fmax / 1e3, 10.70),
        ("C&O test 1 t_c [us]", tin * 1e6, 40.3),
    ]
    for e in (0.3, 0.6, 0.9):
        *_, vr, _, _, _ = pair_impact(args.device, 1.5e9, 0.45, 2500.0, 0.75e-3, 0.5, e=e, per_contact=200)
        rows.append((f"restitution e = {e} (pair)", vr, e))
    print(f"\ncontact-law checks on {wp.get_device(args.device).name}")
    print(f"{'check':<32} {'measured':>12} {'reference':>12} {'rel. error':>11}")
    for name, got, ref in rows:
        print(f"{name:<32} {got:>12.5g} {ref:>12.5g} {got / ref - 1:>+11.2e}")


if __name__ == "__main__":
    main()
