"""Time the full warpdem step on a lattice packing, side by side with the naive step.

Same initial condition as ../shared/bench/naive_step.py (cubic lattice of spacing d, 2 %
jitter, on a floor, E = 1.5 GPa, d = 1.5 mm, dt = 1e-6 s), but with the full physics: float64
positions, tangential history, rotation, four side walls. Graph-captured on CUDA, timed with
a host clock around synchronised replays after a warm-up.

    python bench/gpu_check.py --device cuda:0 --sizes 65536,350000 --steps 2000 [--naive PATH]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import warpdem as wd  # noqa: E402


def lattice_sim(n, device, steps_per_check):
    d, rho, E, nu = 1.5e-3, 2500.0, 1.5e9, 0.45
    side = int(round((n / 0.9) ** (1 / 3)))
    nz = int(np.ceil(n / side**2))
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)[:n]
    x = (g + 0.5) * d + np.random.default_rng(0).uniform(-0.02, 0.02, g.shape) * d
    mats = wd.MaterialTable()
    bead = mats.add(wd.Material("glass", E, nu, rho))
    wall = mats.add(wd.Material("wall", math.inf, nu))
    mats.set_pair(bead, bead, e=0.6, mu=0.5)
    mats.set_pair(bead, wall, e=0.6, mu=0.5)
    b = wd.ModelBuilder(mats)
    b.add_particles(x, 0.5 * d, bead)
    b.add_plane((0, 0, 0), (0, 0, 1), wall)
    L = side * d
    b.add_plane((0, 0, 0), (1, 0, 0), wall)
    b.add_plane((0, 0, 0), (0, 1, 0), wall)
    b.add_plane((L, L, 0), (-1, 0, 0), wall)
    b.add_plane((L, L, 0), (0, -1, 0), wall)
    cfg = wd.SimulationConfig(check_every=steps_per_check, domain=((-d, -d, -d), (L + d, L + d, (nz + 20) * d)))
    return wd.Simulation(b.finalize(device), dt=1e-6, config=cfg)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--sizes", default="65536,350000")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--naive", default=None, help="path of naive_step.py to run at the same sizes")
    args = ap.parse_args()
    wp.config.quiet = True
    wp.init()
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        block = 100
        sim = lattice_sim(n, args.device, block)
        sim.run(2 * block)  # warm-up: compile, capture, first rebuilds
        wp.synchronize_device(args.device)
        r0 = sim.rebuilds
        t = time.perf_counter()
        sim.run(args.steps)
        wp.synchronize_device(args.device)
        el = time.perf_counter() - t
        cnt = sim.contacts.nbr_count.numpy()
        rows.append((n, el / args.steps * 1e6, n * args.steps / el, 1000 * (sim.rebuilds - r0) / args.steps, cnt.mean()))
    dev = wp.get_device(args.device)
    print(f"\nwarpdem full step on {dev.name} (warp {wp.__version__})")
    print(f"{'beads':>9} {'us/step':>9} {'particle-steps/s':>17} {'rebuilds/1000':>14} {'neighbours/bead':>16}")
    for n, us, ps, rb, nb in rows:
        print(f"{n:>9} {us:>9.1f} {ps:>17.3e} {rb:>14.1f} {nb:>16.2f}")
    if args.naive:
        arg = [f"{n}:{args.steps}" for n, *_ in rows]
        print("\nnaive step, same call:")
        subprocess.run([sys.executable, args.naive, *arg], check=False)


if __name__ == "__main__":
    main()
