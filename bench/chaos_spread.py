"""Spread of a scenario's drag over runs resumed from one checkpoint, each with one bead
displaced by 1e-9 d: the yardstick for comparing two devices. A sheared granular bed is
chaotic, so runs that differ in the last bits (CPU vs GPU arithmetic) soon follow different
paths, and their mean drags can only agree within this spread.

    python bench/chaos_spread.py scenarios/small/stir_deep.yaml RUN_DIR --seed 1 [--device cpu]

RUN_DIR holds <name>.h5 and <name>.h5.ckpt (any file names: the first *.h5 with a .ckpt);
they are copied, never changed. Prints one JSON line: seed, drag over the turn [N], first
half turn and stationary means [N] and their dimensionless values.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import sys
import tempfile

import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from warpdem.stirring.config import Scenario  # noqa: E402
from warpdem.stirring.protocol import ROW_STAGE  # noqa: E402
from warpdem.stirring.runner import Runner  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("run_dir")
    ap.add_argument("--seed", type=int, default=0, help="0: no perturbation (the plain resume)")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    src = next(p for p in sorted(glob.glob(os.path.join(args.run_dir, "*.h5"))) if os.path.exists(p + ".ckpt"))
    work = tempfile.mkdtemp(prefix="warpdem-chaos-")
    out = os.path.join(work, "run.h5")
    shutil.copy(src, out)
    shutil.copy(src + ".ckpt", out + ".ckpt")
    os.chmod(out, 0o644)
    os.chmod(out + ".ckpt", 0o644)
    run = Runner(Scenario.from_yaml(args.scenario), out, device=args.device, progress_every=1e6)
    resume = run.resume

    def perturbed():
        resume()
        if args.seed:
            rng = np.random.default_rng(args.seed)
            x = run.sim.state.particle_x.numpy()
            k = int(rng.integers(len(x)))
            u = rng.normal(size=3)
            x[k] += 1e-9 * run.d * u / np.linalg.norm(u)
            run.sim.state.particle_x.assign(x)

    run.resume = perturbed
    summ = run.run(resume=True)
    turns = np.asarray(run.rows["turns"])
    drag = np.asarray(run.rows["drag_force"])
    rot = np.asarray(run.rows["stage"]) == ROW_STAGE["rotate"]
    print(
        json.dumps(
            {
                "seed": args.seed,
                "device": args.device,
                "drag_turn_mean": float(drag[rot].mean()),
                "drag_first_half_turn": summ["drag_first_half_turn"],
                "drag_stationary": summ["drag_stationary"],
                "drag_first_half_turn_dimensionless": summ["drag_first_half_turn_dimensionless"],
                "drag_stationary_dimensionless": summ["drag_stationary_dimensionless"],
                "turns": float(turns[rot].max()),
            }
        )
    )
    shutil.rmtree(work)


if __name__ == "__main__":
    main()
