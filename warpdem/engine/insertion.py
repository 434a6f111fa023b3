"""Insertion during a run (LIGGGHTS `fix insert/rate/region` style): every particle that is
to come is in the model from the start, *parked* at its insertion position, and becomes
active at its scheduled step with its scheduled velocity (`kernels.insert`), so the step loop
never waits for the host and no simulation is rebuilt per batch.

    sched = InsertionSchedule(ids, steps, velocities)      # host numpy, by persistent id
    sim = Simulation(model, dt, config, insertion=sched)   # ids parked at their model positions
    sim.run(k)                                             # each step activates the due ones
    sim.parked_count()                                     # how many wait (one device read)

A parked particle is fixed (inverse mass and inertia 0), has the sentinel cell key (no
neighbour search sees it) and no neighbours. The caller places it (the model's position of
the particle) clear of walls and meshes and sets each batch clear of the active particles it
meets; the engine's overlap check (`max_overlap_fraction`) still stops a run in which it is
not. Activation sets the rebuild flag, so the particle enters the lists in that very step;
it has no contact history (none is kept with a parked particle)."""

from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from warpdem.errors import ConfigError


@dataclasses.dataclass
class InsertionSchedule:
    """Host side: `ids` (K,) persistent ids of the parked particles, `steps` (K,) the step
    count at which each becomes active (the step that takes the clock to it), `velocities`
    (K, 3) its velocity [m/s] then."""

    ids: np.ndarray
    steps: np.ndarray
    velocities: np.ndarray

    def __post_init__(self):
        self.ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        self.steps = np.asarray(self.steps, dtype=np.int64).reshape(-1)
        self.velocities = np.asarray(self.velocities, dtype=np.float64).reshape(-1, 3)

    def problems(self, n: int) -> list[str]:
        k = len(self.ids)
        out = []
        if len(self.steps) != k or len(self.velocities) != k:
            out.append(f"insertion: {k} ids, {len(self.steps)} steps, {len(self.velocities)} velocities: must be as many")
        if k and (self.ids.min() < 0 or self.ids.max() >= n):
            out.append(f"insertion ids: allowed range is [0, {n - 1}] (the model's particles)")
        if len(np.unique(self.ids)) != k:
            out.append("insertion ids: each particle at most once")
        if not np.all(np.isfinite(self.velocities)):
            out.append("insertion velocities: must be finite [m/s]")
        return out

    @property
    def last_step(self) -> int:
        """The step of the last activation (-1 without particles)."""
        return int(self.steps.max()) if len(self.steps) else -1

    def to_arrays(self, prefix: str) -> dict:
        """The schedule as named numpy arrays (checkpoints)."""
        return {prefix + "ids": self.ids, prefix + "steps": self.steps, prefix + "velocities": self.velocities}

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str) -> InsertionSchedule | None:
        """The schedule of `to_arrays`, or None when `arrays` has none."""
        if prefix + "ids" not in arrays:
            return None
        return cls(arrays[prefix + "ids"], arrays[prefix + "steps"], arrays[prefix + "velocities"])


class Insertion:
    """Device side, by persistent id: insert_step (int64; -1 for particles not scheduled) and
    insert_v [m/s] (vec3d), read by `kernels.insert.activate_due`."""

    def __init__(self, schedule: InsertionSchedule, n: int, device):
        problems = schedule.problems(n)
        if problems:
            raise ConfigError(problems)
        self.schedule = schedule
        step = np.full(n, -1, dtype=np.int64)
        step[schedule.ids] = schedule.steps
        vel = np.zeros((n, 3), dtype=np.float64)
        vel[schedule.ids] = schedule.velocities
        self.insert_step = wp.array(step, dtype=wp.int64, device=device)
        self.insert_v = wp.array(vel, dtype=wp.vec3d, device=device)

    def park(self, state):
        """Park the scheduled particles of a new State (still in persistent-id order): fixed, at rest."""
        ids = self.schedule.ids
        for name in ("particle_inv_mass", "particle_inv_inertia", "particle_v", "particle_w"):
            a = getattr(state, name)
            h = a.numpy()
            h[ids] = 0
            a.assign(h)
        parked = np.zeros(state.particle_count, dtype=np.int32)
        parked[ids] = 1
        state.particle_parked.assign(parked)
