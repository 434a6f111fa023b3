"""How much a block of consecutive beads shares its partners (bench/RESULTS.md, profile findings).

A kernel that stages a block's partners in shared memory before the walk loads each distinct
partner once; it pays where the block's slots name few distinct beads in few contiguous
storage runs. Counted on the 10k-bead bench packing (bench/stirring.py's cache) stirred 200
steps at 1.5 GPa, for blocks of 32 to 256 beads in storage order (sorted along the cell grid
at each rebuild): the slots a block, its distinct partners, the share of them inside the block,
and the contiguous index runs they form.

    python docs/journal/2026-12-25-gpu-calls/partner-union-count.py
"""

import os
import sys
import tempfile

import numpy as np
import warp as wp

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..")
sys.path.insert(0, os.path.join(ROOT, "bench"))
from stirring import settled_runner  # noqa: E402


def main():
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    with tempfile.TemporaryDirectory() as workdir:
        run, _how = settled_runner(10000, 1.5e9, 2e7, "cpu", os.path.join(ROOT, "bench", ".cache"), workdir)
        sim = run.sim
        sim.set_mesh_motion(0, omega=run.der.omega)
        sim.run(200)
        count = sim.contacts.nbr_count.numpy()
        index = sim.contacts.nbr_index.numpy()
    n = len(count)
    for block in (32, 64, 128, 256):
        slots, distinct, inside, runs = [], [], [], []
        for b0 in range(0, n - block + 1, block):
            ids = np.concatenate([index[: count[i], i] for i in range(b0, b0 + block)])
            union = np.unique(ids)
            slots.append(len(ids))
            distinct.append(len(union))
            inside.append(np.mean((union >= b0) & (union < b0 + block)))
            runs.append(1 + np.count_nonzero(np.diff(union) > 1))
        print(
            f"blocks of {block}: {np.mean(slots):.0f} slots, {np.mean(distinct):.0f} distinct partners "
            f"({np.mean(slots) / np.mean(distinct):.2f} slots each), {np.mean(inside):.2f} of them in the block, "
            f"{np.mean(runs):.1f} contiguous runs"
        )


if __name__ == "__main__":
    main()
