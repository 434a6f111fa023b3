"""Two counts on a stirred packing for issue 18's kernel directions (bench/RESULTS.md).

Both on the 10k-bead bench packing (bench/stirring.py's cache) stirred at 1.5 GPa:

- After 200 steps, how much a block of consecutive beads shares its partners: a kernel that
  stages a block's partners in shared memory loads each distinct partner once, and pays where
  the block's slots name few distinct beads in few contiguous storage runs. For blocks of 32 to
  256 beads in storage order (sorted along the cell grid at each rebuild): the slots a block,
  its distinct partners, the share of them inside the block, the contiguous index runs.
- Then every 250 steps over about one rebuild interval, how many overlap tests a gap bound
  would save: a slot's pair cannot touch while g0 - |dx_i| - max_j |dx_j| > 0, with g0 the
  pair's gap [m] at the last rebuild and dx the displacements since it. The slots still to
  test a bead, and a warp's longest list of them (a warp of the one-thread-per-bead overlap
  pass lasts as long as its longest list).

    python docs/journal/2026-12-25-gpu-calls/slot-counts.py
"""

import os
import sys
import tempfile

import numpy as np
import warp as wp

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..")
sys.path.insert(0, os.path.join(ROOT, "bench"))
from stirring import settled_runner  # noqa: E402

WARP = 32


def warp_longest(per_bead):
    """The mean over warps (32 beads in storage order) of a warp's largest count."""
    a = np.concatenate([per_bead, np.zeros((-len(per_bead)) % WARP, per_bead.dtype)]).reshape(-1, WARP)
    return float(a.max(axis=1).mean())


def partner_union(count, index):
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


def gap_bound(sim, step, rebuilds):
    c, st = sim.contacts, sim.state
    count = c.nbr_count.numpy().astype(np.int64)
    index = c.nbr_index.numpy()
    x, xb = st.particle_x.numpy(), c.x_at_build.numpy()
    r = st.particle_radius.numpy().astype(np.float64)
    disp = np.linalg.norm(x - xb, axis=1)
    dmax = disp.max()
    test = np.zeros_like(count)
    touch = np.zeros_like(count)
    for s in range(int(count.max())):
        i = np.nonzero(count > s)[0]
        j = index[s, i]
        g0 = np.linalg.norm(xb[i] - xb[j], axis=1) - r[i] - r[j]
        dq = x[i] - x[j]
        touch[i] += np.einsum("ij,ij->i", dq, dq) < (r[i] + r[j]) ** 2
        test[i] += ~(g0 > disp[i] + dmax)
    print(
        f"step {step}: rebuilds {rebuilds}, largest displacement {dmax / (2 * r.mean()):.4f} d; a bead: slots "
        f"{count.mean():.2f}, touching {touch.mean():.2f}, to test {test.mean():.2f}; a warp's longest: "
        f"slots {warp_longest(count):.2f}, to test {warp_longest(test):.2f}"
    )


def main():
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    with tempfile.TemporaryDirectory() as workdir:
        run, _how = settled_runner(10000, 1.5e9, 2e7, "cpu", os.path.join(ROOT, "bench", ".cache"), workdir)
        sim = run.sim
        sim.set_mesh_motion(0, omega=run.der.omega)
        rebuilds0 = int(sim.contacts.rebuild_count.numpy()[0])
        sim.run(200)
        partner_union(sim.contacts.nbr_count.numpy(), sim.contacts.nbr_index.numpy())
        sim.run(50)
        for sample in range(12):
            if sample:
                sim.run(250)
            gap_bound(sim, 250 * (sample + 1), int(sim.contacts.rebuild_count.numpy()[0]) - rebuilds0)


if __name__ == "__main__":
    main()
