"""Settings of the step loop (`SimulationConfig`) and the messages of the stop flags, which
name the setting to change."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from warpdem.kernels.mesh_contacts import MESH_LANES
from warpdem.kernels.types import Flag

# the overlap stops: where the limit is set, and that a stopped run can go on
_RAISE_OVERLAP = "; the scenario key is engine.max_overlap_fraction, and a run stopped by it can --resume with a raised value"

STOP_TEXT = {
    Flag.NEIGHBOR_OVERFLOW: (
        "a particle has more neighbours within r_i + r_j + skin than max_neighbors = {max_neighbors}: "
        "raise SimulationConfig.max_neighbors (or lower skin)"
    ),
    Flag.MESH_CANDIDATE_OVERFLOW: (
        "a particle is within r + skin of more triangles than max_mesh_candidates = {max_mesh_candidates}: "
        "raise SimulationConfig.max_mesh_candidates"
    ),
    Flag.NEAR_MESH_OVERFLOW: (
        "more particles are near a mesh than max_near_mesh_particles = {max_near_mesh_particles}: "
        "raise SimulationConfig.max_near_mesh_particles"
    ),
    Flag.MESH_CONTACT_OVERFLOW: (
        "a particle touches more mesh features than max_mesh_contacts = {max_mesh_contacts} "
        "(mesh contact history capacity): raise SimulationConfig.max_mesh_contacts"
    ),
    Flag.NAN: (
        "a position or velocity became NaN or infinite: the time step is probably too large for the stiffness (try a smaller dt)"
    ),
    Flag.LOST: "a particle left the domain {domain}: check the walls, or enlarge SimulationConfig.domain",
    Flag.OVERLAP: (
        "a bead-bead overlap exceeded max_overlap_fraction = {max_overlap_fraction} of the pair's diameter: dt too large for "
        "the impact speeds, beads too soft for the load (soft beads pinched by a moving mesh reach it transiently), or beads "
        "inserted overlapping" + _RAISE_OVERLAP
    ),
    Flag.WALL_OVERLAP: (
        "a bead-wall overlap exceeded max_overlap_fraction = {max_overlap_fraction} of the bead diameter: dt too large, "
        "beads too soft for the load, or a bead pushed through a wall" + _RAISE_OVERLAP
    ),
    Flag.MESH_OVERLAP: (
        "a bead-mesh overlap exceeded max_overlap_fraction = {max_overlap_fraction} of the bead diameter: beads jammed "
        "against the moving mesh (too soft, or the mesh too fast), or a bead pushed through it" + _RAISE_OVERLAP
    ),
    Flag.RECORD_OVERFLOW: (
        "a recorded step found more contacts than max_recorded_contacts = {max_recorded_contacts}: "
        "raise SimulationConfig.max_recorded_contacts"
    ),
}

# the stop flags in the order their messages are listed
STOPS = tuple(f for f in Flag if f != Flag.REBUILD)

# the touching flags of mesh_touching: one 32-bit word per lane
MAX_MESH_CANDIDATES = 32 * MESH_LANES


@dataclass
class SimulationConfig:
    """Settings of the step loop. Lengths in metres, rates in 1/s.

    skin: Verlet skin [m]; the list holds pairs closer than r_i + r_j + skin and is rebuilt
        when something moved more than skin/2 (default 0.2 x the largest diameter).
    max_neighbors: neighbour (and pair-history) slots per particle. Up to 64 use the device's
        walk (`kernels.particle_contacts`: balanced on CUDA, lower-id on the CPU), more the
        two-pass walk.
    max_mesh_candidates: triangles remembered per near-mesh particle between rebuilds.
    max_mesh_contacts: mesh-contact history slots per particle (distinct features touched).
    max_near_mesh_particles: particles that may be near a mesh at once (default: all).
    max_overlap_fraction: an overlap above this fraction of the pair's diameter stops the run.
    max_recorded_contacts: capacity of the contact list of a recorded step (default 8 N + 1024).
    domain: ((x0, y0, z0), (x1, y1, z1)) [m]; a particle leaving it stops the run. Also the
        box of the cell grid. Default: no check, grid over the initial bounding box.
    damping: global viscous damping rate [1/s] on v and w (0: off).
    check_every: steps between host reads of the error flags (= steps per captured graph).
    force_rebuild_every: also rebuild every this many steps (0: only on displacement).
    alternate_sort: reverse the cell order at every rebuild, so storage slots change even
        when particles keep their cells (a test aid for history keyed by slot).
    use_graph: capture steps into a CUDA graph on CUDA devices.
    mesh_stream: on CUDA, run the mesh-contact kernel on a second stream beside the particle
        contacts (the same results bitwise; off: one after the other). Default (None): on, on
        CUDA: the mesh kernel's few long threads leave most of the GPU idle on their own.
    """

    skin: float | None = None
    max_neighbors: int = 32
    max_mesh_candidates: int = 64
    max_mesh_contacts: int = 6
    max_near_mesh_particles: int | None = None
    max_overlap_fraction: float = 0.1
    max_recorded_contacts: int | None = None
    domain: tuple | None = None
    damping: float = 0.0
    check_every: int = 100
    force_rebuild_every: int = 0
    alternate_sort: bool = False
    use_graph: bool = True
    mesh_stream: bool | None = None

    def problems(self, d_max: float) -> list[str]:
        p = []
        if self.skin is not None and not (0 < self.skin <= 2 * d_max):
            p.append(f"skin = {self.skin!r}: allowed range is (0, {2 * d_max:g}] m (twice the largest diameter)")
        for name, lo in (
            ("max_neighbors", 1),
            ("max_mesh_candidates", 1),
            ("max_mesh_contacts", 1),
            ("check_every", 1),
            ("force_rebuild_every", 0),
        ):
            val = getattr(self, name)
            if not isinstance(val, (int, np.integer)) or val < lo:
                p.append(f"{name} = {val!r}: must be an integer >= {lo}")
        if isinstance(self.max_mesh_candidates, (int, np.integer)) and self.max_mesh_candidates > MAX_MESH_CANDIDATES:
            p.append(
                f"max_mesh_candidates = {self.max_mesh_candidates!r}: allowed range is [1, {MAX_MESH_CANDIDATES}] "
                "(CUDA's mesh_touching flags hold 32 candidates a lane; the same limit on every device)"
            )
        for name in ("max_near_mesh_particles", "max_recorded_contacts"):
            val = getattr(self, name)
            if val is not None and not (isinstance(val, (int, np.integer)) and val >= 1):
                p.append(f"{name} = {val!r}: must be an integer >= 1")
        if not (0 < self.max_overlap_fraction <= 0.5):
            p.append(f"max_overlap_fraction = {self.max_overlap_fraction!r}: allowed range is (0, 0.5]")
        if not (self.damping >= 0 and math.isfinite(self.damping)):
            p.append(f"damping = {self.damping!r}: must be >= 0 [1/s]")
        if self.domain is not None:
            lo, hi = (np.asarray(c, dtype=np.float64) for c in self.domain)
            if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
                p.append(f"domain = {self.domain!r}: must be ((x0, y0, z0), (x1, y1, z1)) with x1 > x0 etc. [m]")
        return p

    def stop_messages(self, flags, **actual) -> list[str]:
        """The messages of the stop flags set in `flags` (the host copy of the flag array), with
        the settings' values; `actual` overrides the ones the simulation resolved (defaults)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(actual)
        return [STOP_TEXT[f].format(**values) for f in STOPS if flags[f]]
