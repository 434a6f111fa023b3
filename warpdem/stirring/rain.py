"""The rain fill (`fill.method: rain`), as the paper's "grains are first released from the top"
and LIGGGHTS' `fix insert/rate/region`: beads enter during the run, in batches, at random
non-overlapping positions in a horizontal slab above the container's height, at
`fill.rain_rate` beads per second, all with the downward speed `fill.rain_velocity`.

Everything is scheduled on the host before a stage runs (numpy, from the run's seeded random
generator): each bead of the stage gets its insertion step, position and velocity, and the
simulation is built once with all of them parked at their positions
(`warpdem.engine.insertion`); the device activates each batch at its step.

No overlap at insertion: within a batch the positions are drawn without overlap (random
sequential addition on a cell grid); batches come `period` apart, long enough for the previous
batch, which falls as one rigid body (the same velocity, no contacts in flight), to clear the
slab by one diameter: v0 T + g T^2 / 2 >= (z_top - z_bot) + d. The bed and the beads that
bounce off it stay below the slab (`fill.rain_clearance` above the container's height).

This module takes the scenario's sections and the runner duck-typed (it must not import
warpdem.stirring.config, which imports it for `problems`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from warpdem.engine import STANDARD_GRAVITY, subset_state
from warpdem.engine.insertion import InsertionSchedule
from warpdem.errors import ConfigError
from warpdem.stirring import measure
from warpdem.stirring.progress import Throughput

METHODS = ("lattice", "rain")
SLAB_FRACTION = 0.2  # the default slab is the thinnest that one batch fills to this volume fraction
SLAB_MAX_FRACTION = 0.3  # refused above: random sequential addition stalls towards its limit, 0.38
WALL_GAP = 0.05  # [d] between an inserted bead and the side wall
MAX_SLAB_D = 1000.0  # [d] the thickest slab the default looks for


@dataclasses.dataclass
class Slab:
    """Where and how often a batch is inserted: centres in z_bot <= z <= z_top [m] and
    r <= r_max [m]; one batch every `period` [s] (`steps` time steps), `batch` beads on
    average, filling the slab's volume pi (r_max + d/2)^2 (z_top - z_bot + d) to `fraction`."""

    z_bot: float
    z_top: float
    r_max: float
    period: float
    steps: int
    batch: float
    fraction: float
    fall: float  # [m] how far a batch falls in one period


def slab(fill, d: float, container_radius: float, height: float, dt: float) -> Slab:
    """The slab and batch period of `fill` (the `fill` section's rain keys) for beads of
    diameter d [m] in a container of radius [m] filled to `height` [m], time step dt [s]."""
    r_max = container_radius - 0.5 * d - WALL_GAP * d
    area = math.pi * (r_max + 0.5 * d) ** 2
    v_bead = math.pi * d**3 / 6
    rate, v0 = fill.rain_rate, fill.rain_velocity
    z_bot = height + fill.rain_clearance * d

    def make(thickness):
        # the shortest batch period: a batch falls thickness + d
        steps = max(1, math.ceil(fall_time(thickness + d, v0) / dt))
        period = steps * dt
        batch = rate * period
        fall = v0 * period + 0.5 * STANDARD_GRAVITY * period**2
        return Slab(z_bot, z_bot + thickness, r_max, period, steps, batch, batch * v_bead / (area * (thickness + d)), fall)

    if fill.rain_slab_thickness is not None:
        return make(fill.rain_slab_thickness * d)
    t = d  # at least one diameter: the heights are random too
    while (s := make(t)).fraction > SLAB_FRACTION and t < MAX_SLAB_D * d:
        t += 0.5 * d
    return s


def problems(fill, d: float, container_radius: float, height: float, dt: float) -> list[str]:
    """The rain keys' problems, one line each (empty for the lattice fill)."""
    if fill.method not in METHODS:
        return [f"fill.method = {fill.method!r}: allowed values are {', '.join(METHODS)}"]
    if fill.method != "rain":
        return []
    if fill.rain_rate is None:
        return ["fill.rain_rate: required with fill.method: rain [beads/s]"]
    s = slab(fill, d, container_radius, height, dt)
    if s.fraction > SLAB_MAX_FRACTION:
        key = "fill.rain_slab_thickness" if fill.rain_slab_thickness is not None else "fill.rain_rate"
        value = fill.rain_slab_thickness if fill.rain_slab_thickness is not None else fill.rain_rate
        return [
            f"{key} = {value!r}: a batch of {s.batch:.0f} beads (every {s.period:.3g} s) fills the "
            f"{(s.z_top - s.z_bot) / d:.3g} d thick slab to a volume fraction {s.fraction:.3f}, above {SLAB_MAX_FRACTION}; "
            "lower fill.rain_rate, raise fill.rain_velocity or thicken the slab (fill.rain_slab_thickness)"
        ]
    return []


def random_positions(rng: np.random.Generator, n: int, s: Slab, d: float, max_rounds: int = 1000) -> np.ndarray:
    """`n` centres [m] drawn uniformly in the slab, no two closer than d: rounds of candidates
    in random empty cells of edge d / sqrt(3) (a cell holds one centre at most), each kept when
    it clears the kept centres and the candidates drawn before it in the round."""
    if n <= 0:
        return np.zeros((0, 3))
    a = d / math.sqrt(3.0) * (1 - 1e-12)
    R, z0, z1 = s.r_max, s.z_bot, s.z_top
    nx, nz, p = max(1, math.ceil(2 * R / a)), max(1, math.ceil((z1 - z0) / a)), 2
    shape = (nx + 2 * p, nx + 2 * p, nz + 2 * p)
    occ = np.full(shape, -1, dtype=np.int64)  # index of the kept centre in each cell
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(nx), np.arange(nz), indexing="ij")
    lo = np.column_stack([ii.ravel() * a - R, jj.ravel() * a - R, kk.ravel() * a + z0])
    near = np.hypot(np.maximum(np.abs(lo[:, 0] + 0.5 * a) - 0.5 * a, 0), np.maximum(np.abs(lo[:, 1] + 0.5 * a) - 0.5 * a, 0))
    cells = np.ravel_multi_index((ii.ravel() + p, jj.ravel() + p, kk.ravel() + p), shape)[near <= R]
    lo = lo[near <= R]
    off = np.array(
        [(i, j, k) for i in range(-p, p + 1) for j in range(-p, p + 1) for k in range(-p, p + 1) if (i, j, k) != (0, 0, 0)]
    )
    strides = np.array(occ.strides) // occ.itemsize
    off = off @ strides
    pts = np.zeros((n, 3))
    have = 0
    flat = occ.reshape(-1)
    cand_grid = np.full(flat.shape, -1, dtype=np.int64)
    stalled = 0
    for _ in range(max_rounds):
        free = np.nonzero(flat[cells] < 0)[0]
        if not len(free):
            break
        m = min(len(free), 2 * (n - have) + 64)
        pick = rng.choice(free, m, replace=False)
        c = lo[pick] + rng.uniform(0.0, a, (m, 3))
        if z1 == z0:
            c[:, 2] = z0
        ok = (np.hypot(c[:, 0], c[:, 1]) <= R) & (c[:, 2] <= z1)
        cid = cells[pick]
        cand_grid[cid] = np.arange(m)
        for o in off:
            q = flat[cid + o]
            hit = q >= 0
            if hit.any():
                dd = np.sum((c[hit] - pts[q[hit]]) ** 2, axis=1) < d * d
                ok[np.nonzero(hit)[0][dd]] = False
            q = cand_grid[cid + o]
            hit = (q >= 0) & (q < np.arange(m))
            if hit.any():
                dd = np.sum((c[hit] - c[q[hit]]) ** 2, axis=1) < d * d
                ok[np.nonzero(hit)[0][dd]] = False
        cand_grid[cid] = -1
        new = np.nonzero(ok)[0][: n - have]
        pts[have : have + len(new)] = c[new]
        flat[cid[new]] = np.arange(have, have + len(new))
        have += len(new)
        stalled = stalled + 1 if len(new) == 0 else 0
        if have == n or stalled > 20:
            break
    if have < n:
        raise ConfigError(
            [f"fill.rain_slab_thickness: only {have} of a batch's {n} beads fit the slab without overlap; thicken it"]
        )
    return pts[rng.permutation(n)]


def schedule(rng: np.random.Generator, count: int, step0: int, dt: float, s: Slab, rate: float, v0: float, d: float):
    """(positions (count, 3) [m], InsertionSchedule for ids 0..count-1 counted from the stage's
    first new bead) of `count` beads from step step0 + 1 on: batch j at step step0 + 1 + j
    s.steps brings the count to round(rate (j + 1) s.period) (the last batch to `count`)."""
    assert s.fall >= (s.z_top - s.z_bot) + d * (1 - 1e-9), "the batch period must let a batch clear the slab"
    pos, steps = [], []
    done, j = 0, 0
    while done < count:
        upto = min(count, int(round(rate * (j + 1) * s.period)))
        k = upto - done
        if k > 0:
            pos.append(random_positions(rng, k, s, d))
            steps.append(np.full(k, step0 + 1 + j * s.steps, dtype=np.int64))
        done, j = upto, j + 1
    x = np.vstack(pos) if pos else np.zeros((0, 3))
    st = np.concatenate(steps) if steps else np.zeros(0, dtype=np.int64)
    vel = np.tile([0.0, 0.0, -v0], (count, 1))
    return x, InsertionSchedule(np.arange(count), st, vel)


def fall_time(height: float, v0: float) -> float:
    """Time [s] to fall `height` [m] from the downward speed v0 [m/s]."""
    g = STANDARD_GRAVITY
    return (-v0 + math.sqrt(v0 * v0 + 2 * g * max(height, 0.0))) / g


# ---------------------------------------------------------------------------- the stages
def _slab_of(r) -> Slab:
    der = r.der
    return slab(r.cfg.fill, r.d, der.container_radius, r.cfg.container.height, r.stage_dt())


def start(r, count: int, existing: np.ndarray, with_mesh: bool, label: str) -> None:
    """A new simulation for a rain stage: the `existing` beads (ids 0..) and `count` parked
    ones after them, scheduled from the current step on."""
    f, s = r.cfg.fill, _slab_of(r)
    step0 = r.sim.step_count if r.sim is not None else 0
    x, sched = schedule(r.rng, count, step0, r.stage_dt(), s, f.rain_rate, f.rain_velocity, r.d)
    sched.ids += len(existing)
    r.make_sim(np.vstack([existing, x]), with_mesh, r.app.domain(s.z_top + r.d), insertion=sched)
    m = r.der.bead_mass
    area = math.pi * r.der.container_radius**2
    summ = r.summary
    summ.update(
        rain_rate=f.rain_rate,
        rain_mass_flow=f.rain_rate * m,
        rain_rise_speed=f.rain_rate * math.pi * r.d**3 / 6 / (f.packing_fraction * area),
        rain_velocity=f.rain_velocity,
        rain_slab_bottom=s.z_bot,
        rain_slab_top=s.z_top,
        rain_batch_period=s.period,
        rain_batch_beads=s.batch,
        rain_slab_fraction=s.fraction,
        rain_batch_fall=s.fall,
    )
    summ[f"rain_{label}_beads"] = count
    summ[f"rain_{label}_first_id"] = len(existing)
    summ[f"rain_{label}_first_step"] = step0 + 1
    summ[f"rain_{label}_last_step"] = sched.last_step
    r.log.info(
        f"[rain {label}] {count} beads at {f.rain_rate:g} beads/s ({f.rain_rate * m:.3g} kg/s, surface rising "
        f"~{summ['rain_rise_speed']:.3g} m/s), {s.batch:.1f} per batch every {s.period:.4g} s ({s.steps} steps), "
        f"slab {s.z_bot:.4g}-{s.z_top:.4g} m (volume fraction {s.fraction:.3f}), v0 = {f.rain_velocity:g} m/s down"
    )


def pour_below(r, stage) -> None:
    """Stage 1 with the rain: the beads below the cylinder rain in, fall and settle."""
    if not r.meta["entered"]:
        start(r, r.der.beads_below_cylinder, np.zeros((0, 3)), False, "below")
        r.enter()
    s = _slab_of(r)
    last = r.summary["rain_below_last_step"]
    min_time = (last - r.meta["stage_step0"]) * r.stage_dt() + 1.2 * fall_time(s.z_top, r.cfg.fill.rain_velocity)
    # the settling, and settle.max_time, start when the last batch has landed
    r.settle_until(stage.row, min_time, "1 pour_below (rain)", max_time=min_time + r.cfg.settle.max_time)
    x = r.sim.positions()
    zs = measure.free_surface(x, r.d, r.der.container_radius)
    phi = measure.packing_fraction(x, zs, r.d, r.der.container_radius, -1e9, 0.0)
    r.summary.update(rain_below_inserted=r.sim.model.particle_count - r.sim.parked_count(), rain_below_packing_fraction=phi)
    r.sim.end_insertion()
    r.log.info(f"[1 pour_below] rained column: free surface {zs:.4g} m, packing fraction {measure.packing_fraction_text(phi)}")


def place_cylinder(r) -> int:
    """Stage 2 with the rain: the stirrer placed, the beads in its way removed, the rest of the
    charge parked for the rain above. Returns the number removed."""
    st = r.sim.get_state()
    x = st["particle_x"]
    keep = np.nonzero(r.app.stirrer_clear(x, r.app.radius + 0.01 * r.d))[0]
    start(r, r.der.bead_count - len(keep), x[keep], True, "above")
    r.sim.load_state(subset_state(st, keep))
    return len(x) - len(keep)


def pour_above(r, stage) -> None:
    """Stage 3 with the rain: the rest rains in, onto the bed and around the cylinder, and falls
    (the settle stage follows)."""
    if not r.meta["entered"]:
        s = _slab_of(r)
        surface = r.der.axis_height
        fall = 1.2 * fall_time(s.z_top - surface, r.cfg.fill.rain_velocity)
        steps = r.summary["rain_above_last_step"] - r.sim.step_count + int(math.ceil(fall / r.stage_dt()))
        r.summary["pour_above_steps"] = max(1, int(math.ceil(steps / r.every))) * r.every
        r.enter()
    total, count, first = r.summary["pour_above_steps"], r.summary["rain_above_beads"], r.summary["rain_above_first_id"]
    n = r.sim.model.particle_count
    speed = Throughput(r.sim)
    try:
        # in time-series chunks, as one advance() would run them, with a progress line: the
        # stage lasts the whole rain (count / rain_rate of simulated time)
        done = r.sim.step_count - r.meta["stage_step0"]
        while done < total:
            r.advance(min(r.every, total - done), stage.row)
            done = r.sim.step_count - r.meta["stage_step0"]
            rained = n - first - r.sim.parked_count()
            rate = speed.rate()
            eta = speed.eta(total - done, rate)
            r.progress.update(
                "3 pour_above (rain)",
                f"t = {r.sim.time:.4f} s, {rained:,} of {count:,} beads rained in, {speed.text(rate)}, ETA {eta:.0f} s",
                done=done,
                total=total,
            )
    finally:
        r.progress.close()
    r.summary["rain_above_inserted"] = n - first - r.sim.parked_count()
    r.sim.end_insertion()
