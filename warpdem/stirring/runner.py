"""The stirring experiment run from its scenario: the stages of warpdem.stirring.protocol in
order, the time series, snapshots and summary written to HDF5 (warpdem.io.output), and
checkpoints to resume from (warpdem.io.checkpoint).

Checkpoints (`<output>.ckpt`) hold the bit-exact simulation state, the random-generator state,
the stage and the time series so far: a killed run loses at most one checkpoint interval, and
on the CPU a resumed run reproduces the time series of an uninterrupted one bitwise. A new run
refuses an existing output unless asked to overwrite it, and a failure, an interrupt or a pause
leaves the output's status saying which (docs/reliability.md).
"""

from __future__ import annotations

import copy
import logging
import math
import os
import time

import numpy as np

from warpdem.engine import Simulation
from warpdem.errors import ConfigError, SimulationError
from warpdem.io.checkpoint import write_checkpoint
from warpdem.io.output import TIMESERIES
from warpdem.stirring import measure, restart
from warpdem.stirring.apparatus import Apparatus
from warpdem.stirring.config import Scenario
from warpdem.stirring.guards import check_memory, refuse_writing_over_the_input, resolve_device, scenario_names
from warpdem.stirring.progress import Progress, Throughput
from warpdem.stirring.protocol import PROTOCOL, ROW_STAGE, STAGES
from warpdem.stirring.record import Record
from warpdem.stirring.restart import NEW_META, RESUME_MAY_CHANGE, scenario_changes

__all__ = [
    "Runner",
    "SIGTERM",
    "Terminated",
    "check_memory",
    "run_scenario",
    "scenario_changes",
    "ROW_STAGE",
    "STAGES",
    "TIMESERIES",
    "RESUME_MAY_CHANGE",
]


class _Paused(Exception):
    """The wall-clock budget (max_wall) is spent; raised right after a checkpoint."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (`SIGTERM`, the handler `warpdem run` installs): handled as an interrupt (Ctrl-C)."""


class SigtermFlag:
    """The SIGTERM handler `warpdem run` installs: it only notes the signal, and the step loop's
    next check (`Runner.maybe_checkpoint`, after every chunk of steps) raises Terminated. Raised
    in the handler itself, the exception could land in a finalizer or a weakref callback, where
    Python prints it and carries on."""

    def __init__(self):
        self.pending = False

    def __call__(self, signum, frame):
        self.pending = True


SIGTERM = SigtermFlag()


class Runner:
    """Runs one scenario into one output file. `log`: the logger of its messages (default
    "warpdem.stirring.runner"); `progress_every`: seconds between progress lines when not on a
    terminal (default output.progress_every_seconds); `max_wall`: wall-clock budget [s]."""

    def __init__(self, scenario: Scenario, output: str, device=None, log=None, max_wall=None, progress_every=None):
        if max_wall is not None and not max_wall > 0:
            raise ConfigError([f"max_wall = {max_wall!r}: the wall-clock budget must be > 0 s"])
        self.stop_at = None if max_wall is None else time.monotonic() + max_wall
        self.max_wall = max_wall
        self.scn = scenario
        self.cfg = scenario.config
        self.der = scenario.derived
        self.output = output
        self.record = Record(scenario, output)
        self.ckpt = output + ".ckpt"
        self.device = resolve_device(device)
        refuse_writing_over_the_input(scenario, output)
        check_memory(scenario, self.device)
        self.device_text = f"{self.device} ({self.device.name})"
        self.log = log or logging.getLogger(__name__)
        self.progress = Progress(self.log, progress_every or self.cfg.output.progress_every_seconds)
        self.d = self.cfg.beads.d
        self.every = self.cfg.output.timeseries_every
        # the scenario's validation makes timeseries_every a multiple of check_every, or less than it
        self.block = min(self.cfg.engine.check_every, self.every)
        self.app = Apparatus(scenario, self.device, self.block)
        self.rng = np.random.default_rng(self.cfg.seed)
        self.meta = copy.deepcopy(NEW_META)
        self.source = {}  # the output's source attributes (warpdem.io.provenance), checkpointed
        self.sim: Simulation | None = None
        self.with_mesh = False
        self.domain = None
        self._last_ckpt_wall = time.monotonic()
        self._last_ckpt_step = 0
        self._started = time.monotonic()
        self._particle_steps_of_old_sims = 0  # this attempt's, by the simulations of earlier stages

    @property
    def summary(self) -> dict:
        return self.meta["summary"]

    @property
    def rows(self) -> dict:
        """The time series so far: one list per column (warpdem.io.output.TIMESERIES)."""
        return self.record.rows

    # ------------------------------------------------------------------ the simulation
    def make_sim(self, positions, with_mesh: bool, domain, restoring: bool = False, insertion=None) -> Simulation:
        """A new simulation for the current stage (Apparatus.build; `insertion`: the rain's parked
        beads, warpdem.stirring.rain); it becomes `self.sim`."""
        self.with_mesh = with_mesh
        self.domain = domain
        step = self.sim.step_count if self.sim is not None else 0
        if self.sim is not None:
            self._particle_steps_of_old_sims += self.sim.particle_steps_run
        try:
            self.sim = self.app.build(positions, self.meta["stage"], with_mesh, domain, restoring=restoring, insertion=insertion)
        except SimulationError as exc:  # the new simulation's own count starts at 0: the run's step is this one
            raise SimulationError(
                [f"stage {self.meta['stage']}, placing its beads: {p}" for p in exc.problems], step=step
            ) from None
        return self.sim

    def stage_dt(self) -> float:
        return self.app.dt(self.meta["stage"])

    def lattice(self, count: int, z0: float) -> np.ndarray:
        """Insertion positions (Apparatus.lattice) from the run's random generator."""
        return self.app.lattice(self.rng, count, z0, self.with_mesh)

    def mesh_angle(self) -> float:
        """The stirrer's angle [rad] (0 before it is placed)."""
        if not self.with_mesh:
            return 0.0
        return self.sim.mesh_angle(0)

    def mesh_turns(self) -> float:
        """The stirrer's angle [turn]."""
        return self.mesh_angle() / (2 * math.pi)

    # ------------------------------------------------------------------ measurement and output
    def measure_bed(self) -> dict:
        """Bead count, free surface [m], packing fractions (bulk, global) and axis depth [m], h/L."""
        st = self.cfg.stirrer
        return measure.bed(self.sim.positions(), self.d, self.der.container_radius, self.der.axis_height, st.diameter, st.length)

    def row(self, stage_index: int) -> dict:
        """Append one time-series row of the current step."""
        turns = self.mesh_turns() if self.meta["t_rot0"] is not None else 0.0
        return self.record.row(self.sim, stage_index, self.with_mesh, turns)

    def summarise(self) -> None:
        """The drag summary of the rotation into the summary."""
        summ = self.summary
        summ.update(self.record.drag_summary(summ))
        self.log.info(
            f"[5 rotate] drag first half turn {summ['drag_first_half_turn']:.4g} N "
            f"({summ['drag_first_half_turn_dimensionless']:.3g} rho_g g L^2 D), "
            f"stationary {summ['drag_stationary']:.4g} N ({summ['drag_stationary_dimensionless']:.3g})"
        )

    def write_header(self) -> None:
        self.source = self.record.header(self.device_text)

    def attempt(self) -> dict:
        """This process's share of the run (the sweep's throughput report, warpdem.sweep.calls):
        attempt_particle_steps, the particle-steps launched (each simulation's particle count
        times its steps), and attempt_wall_seconds [s] since the runner was made."""
        ps = self._particle_steps_of_old_sims + (self.sim.particle_steps_run if self.sim is not None else 0)
        return {"attempt_particle_steps": int(ps), "attempt_wall_seconds": time.monotonic() - self._started}

    def flush(self, status: str | None = None) -> None:
        """The time series so far, the summary, this attempt's counts and the stage (and
        `status`) to the output."""
        self.record.flush(dict(self.summary, **self.attempt()), self.meta["stage"], status=status)

    def snapshot(self, contacts: dict) -> None:
        """snapshots/<n> of the current step (Record.snapshot)."""
        k = self.meta["snapshot_index"]
        self.record.snapshot(self.sim, k, contacts, self.mesh_angle(), self.app.stirrer.triangles if self.with_mesh else None)
        self.meta["snapshot_index"] = k + 1

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> None:
        sim = self.sim
        sim.check()  # never checkpoint a state the device has flagged: the last good one stays
        meta = dict(
            self.meta,
            rng=self.rng.bit_generator.state,
            with_mesh=self.with_mesh,
            domain=self.domain,
            n_beads=sim.model.particle_count,
            scenario=self.scn.to_text(),
            source=self.source,
        )
        arrays = {"x_by_id": sim.positions()}
        arrays.update({"exact/" + k: v for k, v in sim.exact_state().items()})
        if sim.insertion is not None:  # the rain's schedule: a resume builds the simulation with it
            arrays.update(sim.insertion.to_arrays("insertion/"))
        arrays.update({"ts/" + k: np.asarray(v) for k, v in self.rows.items()})
        write_checkpoint(self.ckpt, meta, arrays)
        self.flush()
        self._last_ckpt_wall = time.monotonic()
        self._last_ckpt_step = sim.step_count

    def maybe_checkpoint(self) -> None:
        """Terminated after a SIGTERM; else a checkpoint when one is due, and after it _Paused when
        the wall-clock budget is spent."""
        if SIGTERM.pending:
            SIGTERM.pending = False
            raise Terminated()
        out = self.cfg.output
        due = time.monotonic() - self._last_ckpt_wall >= out.checkpoint_every_seconds
        if out.checkpoint_every_steps:
            due |= self.sim.step_count - self._last_ckpt_step >= out.checkpoint_every_steps
        pause = self.stop_at is not None and time.monotonic() >= self.stop_at
        if due or pause:
            self.checkpoint()
        if pause:
            raise _Paused()

    def resume(self) -> None:
        """Continue from the checkpoint (warpdem.stirring.restart.resume)."""
        restart.resume(self)

    # ------------------------------------------------------------------ stepping
    def advance(self, steps: int, stage_index: int) -> None:
        """Run `steps` steps in time-series chunks: a row per chunk, checkpoints when due."""
        done = 0
        while done < steps:
            k = min(self.every, steps - done)
            self.sim.run(k)
            done += k
            if self.sim.step_count % self.every == 0:
                self.row(stage_index)
            self.maybe_checkpoint()

    def enter(self) -> None:
        """Mark the current stage as set up (its insertion done) and checkpoint, so that a
        resume continues the stage's loop instead of setting it up again."""
        self.meta.update(entered=True, stage_t0=self.sim.time, stage_step0=self.sim.step_count)
        self.checkpoint()

    def settle_until(self, stage_index: int, min_time: float, label: str, max_time: float | None = None) -> bool:
        """Run until the mean kinetic energy per bead < threshold (after min_time) or max_time
        (default settle.max_time), checked every ~0.01 s counted from the stage start (so a
        resumed run checks at the same steps). True when settled."""
        sim = self.sim
        t0, s0 = self.meta["stage_t0"], self.meta["stage_step0"]
        thr = self.der.settle_ke_per_bead
        max_time = self.cfg.settle.max_time if max_time is None else max_time
        n = sim.model.particle_count
        chunk = max(self.every, int(round(0.01 / self.stage_dt() / self.every)) * self.every)
        speed = Throughput(sim)
        # a run paused (or killed after a checkpoint) right at a check point resumes there with
        # that check still to make: it is made before stepping on
        on_check_point = sim.step_count > s0 and (sim.step_count - s0) % chunk == 0
        try:
            while True:
                done = sim.step_count - s0
                if not on_check_point:
                    self.advance((done // chunk + 1) * chunk - done, stage_index)
                on_check_point = False
                ke = sim.diagnostics()["kinetic_energy"] / n
                el = sim.time - t0
                rate = speed.rate()
                self.progress.update(
                    label,
                    f"t = {sim.time:.4f} s, KE/bead = {ke:.3e} J (target {thr:.1e}), {speed.text(rate)}",
                    done=sim.step_count - s0,
                    total=int(round(max_time / self.stage_dt())),
                )
                if el >= min_time and ke < thr:
                    return True
                if el >= max_time:
                    self.log.info(
                        f"[{label}] not settled after settle.max_time = {max_time} s (KE/bead {ke:.3e} J > {thr:.1e}); going on"
                    )
                    return False
        finally:
            self.progress.close()

    # ------------------------------------------------------------------ the run
    def run_stage(self, name: str) -> None:
        """Set up and run stage `name` from its start (the stage loop of `run` without the checkpoint after it)."""
        self.meta.update(stage=name, entered=False)
        next(s for s in PROTOCOL if s.name == name).run(self)

    def run(self, resume: bool = False, overwrite: bool = False) -> dict:
        """All stages from the start (or from the checkpoint); returns the summary numbers
        (with paused=True when the wall-clock budget ran out). A new run refuses an existing
        output or checkpoint unless `overwrite`."""
        if resume:
            self.resume()
        else:
            self.start_new(overwrite)
        b = self.cfg.beads
        self.log.info(
            f"warpdem {self.cfg.name}: {self.der.bead_count} beads, d = {self.d:g} m, E = {b.E:g} Pa, dt = {self.der.dt:.4g} s "
            f"({self.der.dt / self.der.rayleigh_time:.3f} T_R) on {self.device_text}"
        )
        stages = {s.name: s for s in PROTOCOL}
        try:
            while self.meta["stage"] != "done":
                stage = self.meta["stage"]
                stages[stage].run(self)
                self.meta.update(stage=STAGES[STAGES.index(stage) + 1], entered=False)
                self.checkpoint()
        except SimulationError as exc:
            exc = scenario_names(exc, self.meta["stage"])
            self.stopped(f"failed: {exc}", "stopped")
            raise exc from None
        except _Paused:
            self.flush(status="paused")
            self.log.info(
                f"paused after the wall-clock budget of {self.max_wall:g} s at step {self.sim.step_count} "
                f"(stage {self.meta['stage']}): checkpoint {self.ckpt} written, --resume continues from it"
            )
            return dict(self.summary, paused=True)
        except KeyboardInterrupt as exc:
            # the interrupt may land between two launches of a step: no checkpoint of this state,
            # the time series so far goes to the output and --resume starts from the last checkpoint
            self.stopped("interrupted", "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted")
            raise
        except Exception as exc:  # a full disk, memory, an engine refusal: the output says so
            self.stopped(f"failed: {type(exc).__name__}: {exc}", "stopped")
            raise
        finally:
            self.progress.close()
        self.flush(status="complete")
        return dict(self.summary)

    def start_new(self, overwrite: bool) -> None:
        """A new output after the checks (warpdem.stirring.restart.start_new)."""
        restart.start_new(self, overwrite)

    def stopped(self, status: str, how: str) -> None:
        """The output's status after a run ended early, and a log line saying what is kept."""
        try:
            self.flush(status=status)
        except Exception as exc:  # noqa: BLE001  (the disk may be full: the status is best effort)
            self.log.info(f"the output's status could not be written ({type(exc).__name__}: {exc})")
        if os.path.exists(self.ckpt):
            kept = f"the last checkpoint ({self.ckpt}) is kept (--resume continues from it)"
        else:
            kept = "no checkpoint was written yet (start anew with --overwrite)"
        self.log.info(f"{how}: {kept}; output so far in {self.output}")


def run_scenario(
    scenario: Scenario, output: str, device=None, resume=False, log=None, max_wall=None, progress_every=None, overwrite=False
) -> dict:
    """Run a scenario to the end, or until `max_wall` seconds of wall clock have passed (then it
    checkpoints and returns with summary["paused"] = True), writing `output` (HDF5). An existing
    output is continued with `resume`, replaced with `overwrite`, refused otherwise. Returns the
    summary numbers."""
    runner = Runner(scenario, output, device=device, log=log, max_wall=max_wall, progress_every=progress_every)
    return runner.run(resume=resume, overwrite=overwrite)
