"""Lane use of a one-thread-per-bead particle walk, counted on the host from a stirred packing:
why CUDA's walk deals a warp's contacts out to its threads (`particle_forces_balanced`).

`particle_forces_two_pass` runs one thread per bead, 32 beads (in storage order, sorted along
the cell grid at each rebuild) to a warp. A warp's overlap pass lasts as long as its longest
neighbour list, its law pass as long as its bead with most contacts; the other lanes idle.
This counts, on the state of a stirred bench packing (`bench/stirring.py`'s, from its cache):

- the lane use of each pass: sum over a warp's beads / (32 x the warp's maximum);
- what a warp-balanced law pass would use: the warp's contacts dealt out 32 at a time,
  sum / (32 x ceil(sum / 32));
- the lane use of the mesh kernel's walk over each near bead's candidate triangles.

Nsight Compute's "threads active per warp" of the particle kernel (bench/RESULTS.md) is
the measured counterpart; this says which pass the idle lanes sit in. Runs on any device
(the counting is numpy).

    python bench/divergence.py --device cpu --beads 10000 --skip 200 --cache bench/.cache
"""

import argparse
import json
import os
import sys
import tempfile

import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from stirring import settled_runner  # noqa: E402

from warpdem.stirring.progress import configure_logging  # noqa: E402

WARP = 32


def lane_use(per_bead):
    """(sum / (32 x max) over all warps, the mean per-warp maximum) of a per-bead work count
    in storage order; the last partial warp counts its own lanes only."""
    n = len(per_bead)
    pad = (-n) % WARP
    a = np.concatenate([per_bead, np.zeros(pad, dtype=per_bead.dtype)]).reshape(-1, WARP)
    lanes = np.full(a.shape[0], WARP)
    if pad:
        lanes[-1] = WARP - pad
    busy = a.sum(axis=1)
    longest = a.max(axis=1)
    return float(busy.sum() / max(1, (lanes * longest).sum())), float(longest.mean())


def balanced_use(per_bead):
    """Lane use if each warp's work items were dealt out to its 32 lanes in rounds."""
    n = len(per_bead)
    pad = (-n) % WARP
    a = np.concatenate([per_bead, np.zeros(pad, dtype=per_bead.dtype)]).reshape(-1, WARP)
    busy = a.sum(axis=1)
    rounds = -(-busy // WARP)
    return float(busy.sum() / max(1, WARP * rounds.sum()))


def walk_counts(sim):
    """Per bead: neighbour slots, touching slots (both partners count a pair, as the two-pass
        walk does); and the candidate triangles of each bead near the stirrer (the mesh kernel's
    threads, in their near-slot order)."""
    c, st = sim.contacts, sim.state
    count = c.nbr_count.numpy()
    index = c.nbr_index.numpy()  # (slots, beads)
    x = st.particle_x.numpy()
    r = st.particle_radius.numpy().astype(np.float64)
    touching = np.zeros(len(count), dtype=np.int64)
    for s in range(int(count.max(initial=0))):
        live = count > s
        i = np.nonzero(live)[0]
        j = index[s, i]
        d = x[i] - x[j]
        touching[i] += (np.einsum("ij,ij->i", d, d) < (r[i] + r[j]) ** 2).astype(np.int64)
    near_ntris = c.near_ntris.numpy()[: int(c.near_count.numpy()[0])].astype(np.int64)
    return count.astype(np.int64), touching, near_ntris


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--beads", type=int, default=10000)
    ap.add_argument("--skip", type=int, default=200, help="stirring steps before counting")
    ap.add_argument("--E", type=float, default=1.5e9, help="Young's modulus [Pa]")
    ap.add_argument("--E-fill", type=float, default=2e7, help="Young's modulus of the fill [Pa]")
    ap.add_argument("--cache", default=None, help="directory of settled packings (bench/stirring.py's)")
    ap.add_argument("--json", default=None, help="also write the counts as JSON here")
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    configure_logging(stream=sys.stdout)
    wp.init()
    with tempfile.TemporaryDirectory() as workdir:
        run, how = settled_runner(args.beads, args.E, args.E_fill, args.device, args.cache, workdir)
        sim = run.sim
        sim.set_mesh_motion(0, omega=run.der.omega)
        sim.run(args.skip)
        count, touching, near = walk_counts(sim)
    overlap_use, overlap_longest = lane_use(count)
    law_use, law_longest = lane_use(touching)
    out = {
        "beads": int(len(count)),
        "packing": how,
        "skip": args.skip,
        "slots_per_bead": float(count.mean()),
        "contacts_per_bead": float(touching.mean()),
        "overlap_pass_lane_use": overlap_use,
        "overlap_pass_longest_per_warp": overlap_longest,
        "law_pass_lane_use": law_use,
        "law_pass_longest_per_warp": law_longest,
        "law_pass_balanced_lane_use": balanced_use(touching),
        "contacts_histogram": np.bincount(touching).tolist(),
        "slots_histogram": np.bincount(count).tolist(),
    }
    out["near_stirrer_beads"] = int(len(near))
    out["candidates_per_near_bead"] = float(near.mean()) if len(near) else 0.0
    out["mesh_walk_lane_use"], out["mesh_walk_longest_per_warp"] = lane_use(near) if len(near) else (0.0, 0.0)
    for k, v in out.items():
        print(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
