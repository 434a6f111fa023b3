"""Speed of the stirring stage: the paper's geometry at several sizes, timed on one device.

For each size N the paper's set-up (d = 1.5 mm glass, container 50 d x 130 d, stirrer
L = 20 d, L/D = 6, h/L = 3.9, 832 triangles, 0.5 turn/s) is scaled by (N / N_paper)^(1/3)
in every length except d, filled by the scenario runner with soft beads (fill.E_during_fill,
large dt, frictionless pour) and stiffened to the target E (the runner's stiffen stage), or
loaded from --cache. The stirrer is started, --skip steps are run, and --steps stirring
steps are timed with device events. On CUDA both are rounded up to whole graphs of
engine.check_every = 1000 steps, at least one each: the skip captures the graph, so that the
timed steps are replays only (a capture holds the GPU idle while the host records it).

    python bench/stirring.py --device cuda:0 --beads 50000,350000,1000000 --naive .devwarp/naive_step.py
    python bench/stirring.py --device cpu --beads 2000,10000 --steps 2000 --skip 200
    python bench/stirring.py --device cuda:0 --beads 350000 --skins 0.2,0.1,0.05   # Verlet skin [d]

Printed: beads, contacts and neighbours per bead, rebuilds per 1000 steps, us per step,
particle-steps/s, memory held by the simulation's arrays, the split of a step between kernel
groups, the bytes a step must move per bead (from the arrays each kernel reads and writes)
and the bandwidth this implies against a measured device-to-device copy.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from warpdem.io.provenance import provenance  # noqa: E402
from warpdem.stirring.config import Scenario  # noqa: E402
from warpdem.stirring.progress import configure_logging  # noqa: E402
from warpdem.stirring.runner import Runner  # noqa: E402

PAPER = dict(d=1.5e-3, diameter=0.075, height=0.195, length=0.030, stirrer_d=0.005, depth=0.117, phi=0.63)


def paper_scenario(n: int, E: float, E_fill: float, seed: int = 1) -> dict:
    """The paper's geometry scaled so that the fill holds about n beads."""
    p = PAPER
    v_bead = math.pi * p["d"] ** 3 / 6
    n_paper = p["phi"] * math.pi * (0.5 * p["diameter"]) ** 2 * p["height"] / v_bead
    s = (n / n_paper) ** (1 / 3)
    return {
        "name": f"bench_{n}",
        "seed": seed,
        "beads": {"d": p["d"], "density": 2500.0, "E": E, "nu": 0.45, "e": 0.6, "mu": 0.5},
        "container": {"diameter": p["diameter"] * s, "height": p["height"] * s},
        "stirrer": {
            "length": p["length"] * s,
            "diameter": p["stirrer_d"] * s,
            "facets": 32,
            "segments": 12,
            "depth": p["depth"] * s,
            "rate": 0.5,
            "turns": 20.0,
        },
        "fill": {"count": int(n), "packing_fraction": p["phi"], "mu_during_pour": 0.0, "E_during_fill": E_fill},
        # long enough for the lower lattice to land before the stirrer is placed (fall ~0.3 s at 1M beads)
        "settle": {"max_time": 0.3},
        "output": {
            "timeseries_every": 1000,
            "snapshot_every_turns": 0.0,
            "checkpoint_every_seconds": 1e6,
            "progress_every_seconds": 20.0,
        },
        "engine": {"check_every": 1000},
    }


def settled_runner(n, E, E_fill, device, cache, workdir):
    """A Runner whose sim holds the settled, stiffened packing (from the cache when there)."""
    data = paper_scenario(n, E, E_fill)
    path = os.path.join(workdir, f"bench_{n}.yaml")
    with open(path, "w") as fh:
        json.dump(data, fh)  # JSON is YAML
    run = Runner(Scenario.from_yaml(path), os.path.join(workdir, f"bench_{n}.h5"), device=device, progress_every=20.0)
    key = os.path.join(cache, f"packing_{n}_E{E:.3g}_Ef{E_fill:.3g}.npz") if cache else None
    t0 = time.perf_counter()
    if key and os.path.exists(key):
        with np.load(key) as z:
            st = {k: z[k] for k in z.files}
        run.meta["stage"] = "rotate"
        run.make_sim(st["particle_x"], True, run.app.domain(float(st["particle_x"][:, 2].max())))
        run.sim.load_state(st)
        how = f"loaded {key}"
    else:
        run.write_header()
        for stage in ("pour_below", "place_cylinder", "pour_above", "settle", "stiffen"):
            run.meta.update(stage=stage, entered=False)
            if stage == "stiffen":
                # the bench times stirring steps: after the gravity ramp it does not wait for the
                # kinetic-energy target (up to settle.max_time of stiff steps); --skip steps follow
                run.settle_until = lambda *a, **k: False
            run.run_stage(stage)
        run.meta.update(stage="rotate", entered=False)
        how = f"filled and stiffened in {time.perf_counter() - t0:.0f} s"
        if key:
            os.makedirs(cache, exist_ok=True)
            np.savez(key, **run.sim.get_state())
    return run, how


class Clock:
    """Device-event timer on CUDA, host clock (after a synchronise) on the CPU."""

    def __init__(self, device):
        self.device = wp.get_device(device)

    def __enter__(self):
        if self.device.is_cuda:
            self.a, self.b = wp.Event(self.device, enable_timing=True), wp.Event(self.device, enable_timing=True)
            wp.record_event(self.a)
        else:
            self.t = time.perf_counter()
        return self

    def __exit__(self, *exc):
        if self.device.is_cuda:
            wp.record_event(self.b)
            wp.synchronize_event(self.b)
            self.seconds = wp.get_event_elapsed_time(self.a, self.b) * 1e-3
        else:
            self.seconds = time.perf_counter() - self.t


def kernel_split(sim, reps):
    """Seconds per launch of each kernel group, measured alone on the current state, which is
    restored before each group and afterwards (the integration group alone would drive the
    stirrer into the beads, the force kernels advance the springs)."""
    saved = sim.exact_state()
    forces = sim._forces
    groups = {
        "integration": [sim._clock, sim._vertices, sim._end_begin],  # a step inside a block (Simulation._block)
        "particle contacts": [forces.particles, forces.mirrored],
        "mesh contacts": list(forces.mesh or ()),
    }
    out = {}
    for g, launches in groups.items():
        launches = [a for a in launches if a is not None]
        sim.restore_exact_state(saved)
        with Clock(sim.device) as c:
            for _ in range(reps):
                for launch in launches:
                    launch.launch()
        out[g] = c.seconds / reps
    r = max(1, reps // 10)
    with Clock(sim.device) as c:
        for _ in range(r):
            sim.search.rebuild()
    out["rebuild (per rebuild)"] = c.seconds / r
    sim.restore_exact_state(saved)
    return out


def bytes_per_bead_step(sim, diagnostics):
    """Bytes a step must move per bead on the CUDA walk: every per-bead array each kernel reads
    or writes once (float64 positions, velocities, spins and radii), the neighbour index of every
    slot in use, the spring of every touching slot and the spring and force of every touching
    wall (read and written: the others stay zero and are not rewritten), and the walk's live
    masks; the neighbours' data is assumed to come from cache. `diagnostics`: the simulation's."""
    n = sim.model.particle_count
    nbr = float(sim.contacts.nbr_count.numpy().mean())
    touching = 2.0 * diagnostics["contacts_particle"] / n
    walls = diagnostics["contacts_wall"] / n
    # one pass of integrate_end_begin: inv m, inv I; f t f_ext; near flag; x v w in + out; x_at_build
    integrate = (4 + 4) + 3 * 12 + 4 + (24 + 24 + 24) * 2 + 24
    # radius mat id inv m; x v w; count; pair and wall masks; f t
    pforces = (8 + 4 + 4 + 4) + (24 + 24 + 24) + 4 + (8 + 4) + 12 + 12
    pairs = nbr * 4 + touching * (12 + 12) + walls * (12 + 12 + 12)  # index; spring in + out; wall spring in + out, force
    return integrate + pforces + pairs, nbr


def array_bytes(sim):
    """Bytes held by the simulation's device arrays (model, state, control, contacts, buffers)."""
    seen, total = set(), 0
    for obj in (sim, sim.model, sim.state, sim.control, sim.control.pairs, sim.contacts, sim.search):
        for v in vars(obj).values():
            arrs = [v] if isinstance(v, wp.array) else []
            if isinstance(v, dict):
                arrs = [a for a in v.values() if isinstance(a, wp.array)]
            for a in arrs:
                if a.ptr not in seen and a.ptr is not None:
                    seen.add(a.ptr)
                    total += a.capacity
    return total


def copy_bandwidth(device, nbytes=1 << 30, reps=10):
    """Device-to-device copy bandwidth [B/s] (read + write counted)."""
    a = wp.zeros(nbytes // 4, dtype=wp.float32, device=device)
    b = wp.zeros_like(a)
    wp.copy(b, a)
    with Clock(device) as c:
        for _ in range(reps):
            wp.copy(b, a)
    return 2 * nbytes * reps / c.seconds


def whole_graphs(sim, steps):
    """`steps` rounded up to whole captured graphs, at least one (`Simulation.captures_graphs`),
    else as given."""
    block = sim.config.check_every
    if not sim.captures_graphs:
        return steps
    return max(1, -(-steps // block)) * block


def time_stirring(run, how, skin, args, dev):
    """One table row: start the stirrer on the runner's packing, skip, time, split."""
    sim = run.sim
    n_real = sim.model.particle_count
    print(f"[{n_real} beads, skin {skin:g} d] {how}; dt = {sim.dt.numpy()[0]:.3g} s", flush=True)
    sim.set_mesh_motion(0, omega=run.der.omega)
    skip, steps = whole_graphs(sim, args.skip), whole_graphs(sim, args.steps)
    if (skip, steps) != (args.skip, args.steps):
        print(f"[{n_real} beads] on CUDA: {skip} steps skipped, {steps} timed (whole graphs of {sim.config.check_every})")
    sim.run(skip)
    wp.synchronize_device(dev)
    r0 = sim.rebuilds
    with Clock(dev) as c:
        sim.run(steps)
    el = c.seconds
    dg = sim.diagnostics()
    drag = 4 * abs(sim.mesh_force_torque(0)[1][2]) / run.cfg.stirrer.length  # [N], before the split's extra launches
    split = kernel_split(sim, args.split_reps)
    bpb, nbr = bytes_per_bead_step(sim, dg)
    ps = n_real * steps / el
    rb = 1000 * (sim.rebuilds - r0) / steps
    print(
        f"[{n_real} beads, skin {skin:g} d] {ps:.3e} particle-steps/s, {el / steps * 1e6:.1f} us/step, "
        f"drag {drag:.3g} N; split (us): " + ", ".join(f"{k} {v * 1e6:.1f}" for k, v in split.items()),
        flush=True,
    )
    return {
        "beads": n_real,
        "skin_d": skin,
        "contacts_per_bead": 2 * dg["contacts_particle"] / n_real + (dg["contacts_wall"] + dg["contacts_mesh"]) / n_real,
        "neighbours_per_bead": nbr,
        "rebuilds_per_1000": rb,
        "us_per_step": el / steps * 1e6,
        "steps_timed": steps,
        "particle_steps_per_s": ps,
        "memory_MiB": array_bytes(sim) / 2**20,
        "bytes_per_bead_step": bpb,
        "implied_bandwidth": bpb * ps,
        "split_us": {k: v * 1e6 for k, v in split.items()},
        "turns_timed": steps * sim.dt.numpy()[0] * 0.5,
        "drag_N": drag,
    }


NAIVE_LINE = re.compile(r"naive step\s+beads=\s*(\d+)\s+([\d.]+) us/step\s+([\d.e+-]+) particle-steps/s")


def run_naive(path, sizes, steps):
    """The naive step (../shared/bench/naive_step.py) at the same sizes, in this call, before
    warpdem's rows (a size cut off by a time limit still has its baseline): its output passed
    through, and its rows [{beads, us_per_step, particle_steps_per_s}] parsed from it."""
    print(f"naive step ({path}), same call:", flush=True)
    out = subprocess.run([sys.executable, path, *[f"{n}:{max(1000, steps // 5)}" for n in sizes]], capture_output=True, text=True)
    print(out.stdout + out.stderr, end="", flush=True)
    return [
        {"beads": int(m[1]), "us_per_step": float(m[2]), "particle_steps_per_s": float(m[3])}
        for m in NAIVE_LINE.finditer(out.stdout)
    ]


def _fmt(v, spec):
    return format(v, spec) if v is not None else format("-", ">" + spec.split(".")[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--beads", default="50000,350000,1000000")
    ap.add_argument("--steps", type=int, default=10000, help="timed stirring steps")
    ap.add_argument("--skip", type=int, default=3000, help="stirring steps before timing")
    ap.add_argument("--E", type=float, default=1.5e9, help="Young's modulus of the timed run [Pa]")
    ap.add_argument("--E-fill", type=float, default=2e7, help="Young's modulus of the fill [Pa]")
    ap.add_argument("--cache", default=None, help="directory of settled packings (reused when present)")
    ap.add_argument("--naive", default=None, help="path of naive_step.py, run at the same sizes in the same call")
    ap.add_argument("--skins", default="0.2", help="Verlet skins to time, in bead diameters (one row each, same packing)")
    ap.add_argument("--split-reps", type=int, default=200)
    ap.add_argument(
        "--mesh-stream",
        choices=("on", "off", "both"),
        default="both",
        help="mesh-contact kernel on a second CUDA stream beside the particle contacts (both: one row each)",
    )
    ap.add_argument("--json", default=None, help="also write the table as JSON here")
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    configure_logging(stream=sys.stdout)
    wp.init()
    dev = wp.get_device(args.device)
    wp.set_device(dev)  # events are recorded on the current device's stream
    workdir = tempfile.mkdtemp(prefix="warpdem-bench-")
    bw = copy_bandwidth(dev, nbytes=(1 << 30) if dev.is_cuda else (1 << 26), reps=10 if dev.is_cuda else 3)
    sizes = [int(s) for s in args.beads.split(",")]
    naive = run_naive(args.naive, sizes, args.steps) if args.naive else []
    rows = []
    skins = [float(k) for k in args.skins.split(",")]
    for n in sizes:
        run, how = settled_runner(n, args.E, args.E_fill, dev, args.cache, workdir)
        # the settled state, before any stirring, for the rows with another skin than the
        # runner's default 0.2 d: the same packing and history in a new simulation
        start = run.sim.get_state() if skins != [0.2] else None
        for k, skin in enumerate(skins):
            if k > 0 or skin != 0.2:
                run.cfg.engine.skin = skin * run.d
                x0 = start["particle_x"]
                run.make_sim(x0, True, run.app.domain(float(x0[:, 2].max())))
                run.sim.load_state(start)
            streams = ("off", "on") if args.mesh_stream == "both" else (args.mesh_stream,)
            for stream in streams if dev.is_cuda else ("off",):
                run.sim.set_mesh_stream(stream == "on")
                try:
                    rows.append(time_stirring(run, how, skin, args, dev))
                except Exception as exc:  # a failed capture must not lose the other rows
                    print(f"[{n} beads, skin {skin:g} d, mesh stream {stream}] failed: {exc!r}", flush=True)
                    continue
                rows[-1]["mesh_stream"] = stream if run.sim.device.is_cuda else "n/a"
                rows[-1]["walk"] = run.sim.walk.value
                base = next((r["particle_steps_per_s"] for r in naive if r["beads"] == n), None)
                rows[-1]["naive_particle_steps_per_s"] = base
                rows[-1]["ratio_to_naive"] = rows[-1]["particle_steps_per_s"] / base if base else None
            if args.json:
                with open(args.json, "w") as fh:
                    data = {"device": dev.name, "warp": wp.__version__, **provenance()}
                    json.dump(dict(data, copy_bandwidth=bw, rows=rows, naive_rows=naive, args=vars(args)), fh, indent=1)
    print(
        f"\nwarpdem stirring stage on {dev.name} (warp {wp.__version__}), E = {args.E:g} Pa, "
        f"{args.steps} steps timed after {args.skip}" + (" (rounded up to whole graphs)" if dev.is_cuda else "")
    )
    print(f"device-to-device copy: {bw / 1e9:.0f} GB/s")
    print(
        f"{'beads':>9} {'skin/d':>6} {'stream':>6} {'walk':>8} {'contacts/b':>10} {'nbrs/b':>7} {'rebuild/1k':>10} "
        f"{'us/step':>9} {'p-steps/s':>10} {'naive':>10} {'ratio':>5} {'MiB':>7} {'B/bead':>7} {'GB/s':>6} {'of copy':>7}"
    )
    for r in rows:
        print(
            f"{r['beads']:>9} {r['skin_d']:>6.3g} {r['mesh_stream']:>6} {r['walk']:>8} {r['contacts_per_bead']:>10.2f} "
            f"{r['neighbours_per_bead']:>7.2f} {r['rebuilds_per_1000']:>10.2f} {r['us_per_step']:>9.1f} "
            f"{r['particle_steps_per_s']:>10.3e} {_fmt(r['naive_particle_steps_per_s'], '10.3e')} "
            f"{_fmt(r['ratio_to_naive'], '5.2f')} {r['memory_MiB']:>7.0f} {r['bytes_per_bead_step']:>7.0f} "
            f"{r['implied_bandwidth'] / 1e9:>6.0f} "
            f"{r['implied_bandwidth'] / bw:>7.1%}"
        )
    print("\nkernel split (us per launch; rebuild per rebuild, times rebuilds per step in the share):")
    for r in rows:
        s = r["split_us"]
        per_step = (
            s["integration"]
            + s["particle contacts"]
            + s["mesh contacts"]
            + s["rebuild (per rebuild)"] * r["rebuilds_per_1000"] / 1000
        )
        parts = ", ".join(f"{k} {v:.1f}" for k, v in s.items())
        print(
            f"{r['beads']:>9} (skin {r['skin_d']:g} d, mesh stream {r['mesh_stream']}, {r['walk']} walk): {parts}; "
            f"sum per step {per_step:.1f} us vs measured {r['us_per_step']:.1f} us"
        )


if __name__ == "__main__":
    main()
