"""The packing fraction a rain gives, against its rate, speed and fall height (issue 20: which
rain gives the loose bed, 0.59, that screens the weight, where the study's rain gives 0.62).

A column of the paper's beads (d, E, nu, e, mu of the study) in a cylinder `--width` d wide,
`--beads` beads rained in as `fill.method: rain` does (warpdem.stirring.rain: batches at
random non-overlapping positions in a slab, parked until their step, all with the downward
speed `--v0`), from a slab `--fall` m above the floor, the side wall frictionless as in the
study's fill (`--wall-mu`); then settled (mean kinetic energy per
bead below 1e-6 m g d, at most 0.5 s). No stirrer: the bulk packing fraction is measured as the
runs measure it (r < 0.8 R, 3 d above the floor to 3 d below the surface,
`measure.packing_fraction`). The rate is given as the free surface's rise speed [m/s] (the
study's rain: 150,000 beads/s into the 75 mm container, 0.0968 m/s), so that columns of
other widths see the same flux per area.

    python bench/rain_packing.py --rise 0.0968 0.387 --v0 0.5 0 --json out.json   # every combination
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
import types

import numpy as np

import warpdem as wd
from warpdem.stirring import measure, rain

DENSITY = 2500.0  # [kg/m3]


def column(args, R, x_parked):
    """The floor (friction args.mu) and the side wall (args.wall_mu) of radius R [m], the beads
    parked at x_parked [m]."""
    mats = wd.MaterialTable()
    g = mats.add(wd.Material("glass", E=args.E, nu=args.nu, density=DENSITY))
    floor = mats.add(wd.Material("floor", E=args.E, nu=args.nu))
    side = mats.add(wd.Material("side wall", E=args.E, nu=args.nu))
    mats.set_pair(g, g, e=args.e, mu=args.mu if args.mu_during_rain is None else args.mu_during_rain)
    mats.set_pair(g, floor, e=args.e, mu=args.mu)
    mats.set_pair(g, side, e=args.e, mu=args.wall_mu)
    b = wd.ModelBuilder(mats)
    b.add_plane((0, 0, 0), (0, 0, 1), floor)
    b.add_cylinder_wall((0, 0, 0), (0, 0, 1), R, side, inside=True)
    b.add_particles(x_parked, args.d / 2, g)
    return b.finalize(args.device)


def rain_column(args, rise: float, v0: float, fall: float, log=print) -> dict:
    """Rain args.beads beads at the rise speed `rise` [m/s] with downward speed v0 [m/s] from a
    slab whose bottom is `fall` [m] above the floor; settle; the bulk packing fraction."""
    d, R = args.d, 0.5 * args.width * args.d
    dt = args.rayleigh_fraction * wd.rayleigh_time(d / 2, DENSITY, args.E, args.nu)
    v_bead = math.pi * d**3 / 6
    rate = rise * 0.62 * math.pi * R**2 / v_bead  # [beads/s], the fill's 0.62 as in the study
    fill = types.SimpleNamespace(method="rain", rain_rate=rate, rain_velocity=v0, rain_clearance=0.0, rain_slab_thickness=None)
    s = rain.slab(fill, d, R, fall, dt)
    problems = rain.problems(fill, d, R, fall, dt)
    if problems:
        raise SystemExit("\n".join(problems))
    x, sched = rain.schedule(np.random.default_rng(args.seed), args.beads, 0, dt, s, rate, v0, d)
    sim = wd.Simulation(
        column(args, R, x),
        dt,
        wd.SimulationConfig(domain=((-R - d, -R - d, -d), (R + d, R + d, s.z_top + 5 * d)), check_every=s.steps),
        insertion=sched,
    )
    t0 = time.perf_counter()
    last = sched.last_step
    fall_time = rain.fall_time(s.z_top, v0)
    landed = last + int(math.ceil(1.1 * fall_time / dt))
    while sim.step_count < landed:
        sim.run(min(20000, landed - sim.step_count))
        inside = args.beads - sim.parked_count()
        log(f"  t = {sim.time:.3f} s, {inside} of {args.beads} beads in, {time.perf_counter() - t0:.0f} s")
    if args.mu_during_rain is not None:
        sim.set_pair(0, 0, mu=args.mu)  # material 0: the beads (`column`)
    m = DENSITY * v_bead
    settled = False
    while sim.time < last * dt + fall_time + args.settle:
        sim.run(1000)
        if sim.diagnostics()["kinetic_energy"] / args.beads < 1e-6 * m * wd.STANDARD_GRAVITY * d:
            settled = True
            break
    sim.end_insertion()
    xs = sim.positions()
    zs = measure.free_surface(xs, d, R)
    phi = measure.packing_fraction(xs, zs, d, R, -1.0, 0.0)
    row = dict(
        rise_speed=rise,
        rain_rate=rate,
        rain_velocity=v0,
        fall=fall,
        impact_speed_at_floor=math.sqrt(v0 * v0 + 2 * wd.STANDARD_GRAVITY * s.z_bot),
        beads=args.beads,
        width_over_d=args.width,
        E=args.E,
        mu=args.mu,
        wall_mu=args.wall_mu,
        mu_during_rain=args.mu_during_rain,
        seed=args.seed,
        dt=dt,
        slab_fraction=s.fraction,
        free_surface=zs,
        packing_fraction=phi,
        packing_fraction_global=measure.global_packing_fraction(args.beads, zs, d, R, 0.0, 0.0),
        settled=settled,
        simulated_time=sim.time,
        wall_seconds=time.perf_counter() - t0,
    )
    log(
        f"rise {rise:.4g} m/s ({rate:.4g} beads/s), v0 {v0:.3g} m/s, slab {fall:.3g} m above the floor: "
        f"surface {zs:.4g} m, packing fraction {phi:.4f} (bulk), {row['packing_fraction_global']:.4f} (global), "
        f"{'settled' if settled else 'not settled'} at t = {sim.time:.3f} s, {row['wall_seconds']:.0f} s"
    )
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rise", type=float, nargs="+", default=[0.0968], help="free surface rise speeds [m/s]")
    p.add_argument("--v0", type=float, nargs="+", default=[0.5], help="downward speeds at insertion [m/s]")
    p.add_argument("--fall", type=float, nargs="+", default=[0.12], help="slab bottom above the floor [m]")
    p.add_argument("--beads", type=int, default=10000)
    p.add_argument("--width", type=float, default=30.0, help="container diameter [d]")
    p.add_argument("--d", type=float, default=1.5e-3, help="bead diameter [m]")
    p.add_argument("--E", type=float, default=1.5e8, help="Young's modulus [Pa]")
    p.add_argument("--nu", type=float, default=0.45)
    p.add_argument("--e", type=float, default=0.6, help="restitution")
    p.add_argument("--mu", type=float, default=0.5, help="friction, bead-bead and bead-floor")
    p.add_argument("--mu-during-rain", type=float, default=None, help="bead-bead friction while raining (fill.mu_during_pour)")
    p.add_argument("--wall-mu", type=float, default=0.0, help="side wall friction during the rain (the study's fill: 0)")
    p.add_argument("--rayleigh-fraction", type=float, default=0.15)
    p.add_argument("--settle", type=float, default=0.5, help="longest settling after the last bead lands [s]")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, help="write the rows here")
    args = p.parse_args(argv)
    if args.beads < 500 or not 8 <= args.width <= 200:
        print(f"--beads = {args.beads} (at least 500), --width = {args.width} d (8-200)", file=sys.stderr)
        return 2
    rows = [rain_column(args, r, v, f) for r, v, f in itertools.product(args.rise, args.v0, args.fall)]
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "warpdem": wd.__version__}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
