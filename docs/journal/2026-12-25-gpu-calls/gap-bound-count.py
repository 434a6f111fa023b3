"""How many overlap tests a bound on the gap would save (bench/RESULTS.md, "not built").

A slot's pair cannot touch while g0 - |dx_i| - max_j |dx_j| > 0, where g0 is the pair's gap
[m] at the last rebuild and dx the displacements since it. Counted on the 10k-bead bench
packing (bench/stirring.py's cache) stirred at 1.5 GPa, every 250 steps over about one
rebuild interval: the slots still to test a bead, and a warp's longest list of them (a warp
of the one-thread-per-bead overlap pass lasts as long as its longest list).

    python docs/journal/2026-12-25-gpu-calls/gap-bound-count.py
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


def main():
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    with tempfile.TemporaryDirectory() as workdir:
        run, _how = settled_runner(10000, 1.5e9, 2e7, "cpu", os.path.join(ROOT, "bench", ".cache"), workdir)
        sim = run.sim
        sim.set_mesh_motion(0, omega=run.der.omega)
        c, st = sim.contacts, sim.state
        rebuilds0 = int(c.rebuild_count.numpy()[0])
        for sample in range(12):
            sim.run(250)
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
                f"step {250 * (sample + 1)}: rebuilds {int(c.rebuild_count.numpy()[0]) - rebuilds0}, "
                f"largest displacement {dmax / (2 * r.mean()):.4f} d; a bead: slots {count.mean():.2f}, "
                f"touching {touch.mean():.2f}, to test {test.mean():.2f}; a warp's longest: "
                f"slots {warp_longest(count):.2f}, to test {warp_longest(test):.2f}"
            )


if __name__ == "__main__":
    main()
