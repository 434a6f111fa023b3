"""Small builders shared by the tests."""

import math

import numpy as np

import warpdem as wd


def one_material(E, nu, rho, e, mu, wall_E=None):
    """A particle material 'p' and a wall material 'w' (rigid unless wall_E is given)."""
    mats = wd.MaterialTable()
    p = mats.add(wd.Material("p", E, nu, rho))
    w = mats.add(wd.Material("w", math.inf if wall_E is None else wall_E, nu))
    mats.set_pair(p, p, e=e, mu=mu)
    mats.set_pair(p, w, e=e, mu=mu)
    return mats, p, w


EPS_32 = 6e-8  # float32 rounding, relative


def paths_agree(first, second, device, steps, keys, exact, k_max):
    """Two simulations of one system taking different kernel paths. CPU: `steps` steps of each,
    then `keys` of their states bitwise. CUDA, where the two kernels may contract multiply-adds
    into FMAs differently: `steps` of `second`, then one step of each from that state; the
    `exact` keys bitwise (positions drift with the step's start forces), the others to the
    rounding of a sum of at most k_max float32 terms, k_max * EPS_32 * max|value|."""
    if device == "cpu":
        for sim in (first, second):
            sim.run(steps)
    else:
        second.run(steps)
        start = second.get_state()
        for sim in (first, second):
            sim.load_state(start)
            sim.run(1)
    a, b = first.get_state(), second.get_state()
    for key in keys:
        if device == "cpu" or key in exact:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=k_max * EPS_32 * np.abs(b[key]).max(), err_msg=key)


def overlap_history(sim, steps, fn):
    """Run `steps` single steps and return an array of fn(sim) after each."""
    out = []
    for _ in range(steps):
        sim.run(1)
        out.append(fn(sim))
    return np.array(out)


def pair_overlap(sim, r0, r1):
    x = sim.positions()
    return r0 + r1 - np.linalg.norm(x[0] - x[1])


def add_box(builder, half, wall_material):
    """Floor z = 0 (wall 0) and four side planes |x|, |y| = half [m] (walls 1-4)."""
    builder.add_plane((0, 0, 0), (0, 0, 1), wall_material)
    for axis in range(2):
        for sgn in (1, -1):
            nrm = np.zeros(3)
            nrm[axis] = sgn
            builder.add_plane(-half * nrm, nrm, wall_material)


def box_column(
    device, n_side=5, layers=12, d=2e-3, E=1e7, e=0.3, mu=0.5, mu_wall=0.3, seed=0, config=None, dt=None, lift=0.0, extra=None
):
    """Beads on a jittered lattice above the floor of a square box (4 planes + floor, all
    frictional walls), ready to be poured; the lattice raised by `lift` [m], and
    extra(builder, wall_material, half) adds to the model before it is finalised. Returns
    (sim, builder, box half-width)."""
    mats = wd.MaterialTable()
    p = mats.add(wd.Material("bead", E, 0.3, 2500.0))
    w = mats.add(wd.Material("wall", math.inf, 0.3))
    mats.set_pair(p, p, e=e, mu=mu)
    mats.set_pair(p, w, e=e, mu=mu_wall)
    b = wd.ModelBuilder(mats)
    half = 0.5 * n_side * d * 1.05
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(n_side), np.arange(n_side), np.arange(layers), indexing="ij"), -1).reshape(-1, 3)
    x = (g + 0.5) * d * 1.05 - [half, half, -lift] + rng.uniform(-0.02, 0.02, g.shape) * d
    b.add_particles(x, 0.5 * d, p)
    add_box(b, half, w)
    if extra is not None:
        extra(b, w, half)
    dt = dt or 0.1 * wd.rayleigh_time(0.5 * d, 2500.0, E, 0.3)
    domain = ((-2 * half, -2 * half, -d), (2 * half, 2 * half, layers * d * 2))
    cfg = config or wd.SimulationConfig(damping=0.0)
    cfg.domain = domain
    sim = wd.Simulation(b.finalize(device), dt=dt, config=cfg)
    return sim, b, half


def beads_on_turntable(device, check_every=100, **cfg):
    """The box column (6 x 6 x 6 beads of 2 mm, E = 10 MPa) poured onto a turntable mesh (a
    disc turning at 20 rad/s 0.2 mm above the floor), so that the particle, wall and mesh force
    kernels all have work in every step. cfg: further SimulationConfig settings."""
    lift = 0.2e-3

    def turntable(b, wall, half):
        b.add_mesh(wd.disc(half, 48), wall, pivot=(0, 0, lift), axis=(0, 0, 1), omega=20.0)

    sim, _, _ = box_column(
        device, n_side=6, layers=6, seed=3, lift=lift, extra=turntable, config=wd.SimulationConfig(check_every=check_every, **cfg)
    )
    return sim


def pausing_runner(scenario, output, pause_step, **kw):
    """A stirring Runner that pauses (as --max-wall does) at its first checkpoint chance at or
    after step `pause_step`; `kw` go to Runner."""
    from warpdem.stirring.runner import Runner  # noqa: PLC0415  (the stirring layer needs pydantic; the engine tests do not)

    class PauseAtStep(Runner):
        def maybe_checkpoint(self):
            if self.sim.step_count >= pause_step:
                self.stop_at = 0.0  # the budget is spent now
            super().maybe_checkpoint()

    return PauseAtStep(scenario, output, max_wall=1e9, **kw)
