"""Run the turntable system on the CPU with each walk for 1500 steps (rebuilds, walls, mesh),
a get_state/load_state round trip midway, and save every state array: run once in each tree,
then compare the two files bitwise."""

import sys

import numpy as np
import warp as wp

sys.path.insert(0, "tests")
from util import beads_on_turntable  # noqa: E402

from warpdem.kernels import particle_contacts  # noqa: E402
from warpdem.kernels.particle_contacts import Walk  # noqa: E402

wp.config.quiet = True
wp.config.enable_cpu_blocks = True
out = {}
for name, walk in (("lower", None), ("balanced", Walk.BALANCED), ("twopass", Walk.TWO_PASS)):
    if walk is not None:
        particle_contacts.walk_for = lambda is_cuda, m, w=walk: w
    sim = beads_on_turntable("cpu", alternate_sort=True)
    sim.run(700)
    st = sim.get_state()
    sim2 = beads_on_turntable("cpu", alternate_sort=True)
    sim2.load_state(st)
    sim2.run(800)
    sim.run(800)
    for tag, s in (("run", sim), ("loaded", sim2)):
        g = s.get_state()
        for k, v in g.items():
            if isinstance(v, np.ndarray):
                out[f"{name}_{tag}_{k}"] = v
    print(name, sim.walk, sim.rebuilds, len(sim.get_state()["pair_ids"]))
np.savez(sys.argv[1], **out)
