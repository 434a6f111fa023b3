"""Messages and progress of a run through the standard `logging` module (logger "warpdem").

On a terminal, progress is a tqdm bar per stage and messages are printed above it; elsewhere
(CI, a log file) it is one log line every `every` seconds. The library configures no handler:
`configure_logging` (called by the command line) does.
"""

from __future__ import annotations

import logging
import os
import sys
import time

from tqdm import tqdm

LOGGER = "warpdem"


class _TqdmHandler(logging.StreamHandler):
    """Writes records through tqdm.write, so that they appear above an active bar."""

    def emit(self, record):
        try:
            tqdm.write(self.format(record), file=self.stream)
        except Exception:  # noqa: BLE001  (logging's own convention: report, never raise)
            self.handleError(record)


def configure_logging(level: int = logging.INFO, stream=None) -> logging.Logger:
    """Send the "warpdem" logger's messages to `stream` (default stderr), bare text, once."""
    stream = stream or sys.stderr
    log = logging.getLogger(LOGGER)
    for h in list(log.handlers):
        if getattr(h, "_warpdem", False):
            log.removeHandler(h)
    tty = hasattr(stream, "isatty") and stream.isatty()
    handler = _TqdmHandler(stream) if tty else logging.StreamHandler(stream)
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler._warpdem = True
    log.addHandler(handler)
    log.setLevel(level)
    log.propagate = False
    return log


def _width(stream) -> int:
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return 80  # a terminal that does not say its size


def _terminal(log: logging.Logger):
    """The terminal a handler of `log` (or of its parents) writes to, or None (also for a
    terminal of no width, where a bar would not show)."""
    while log is not None:
        for h in log.handlers:
            stream = getattr(h, "stream", None)
            try:
                tty = stream is not None and hasattr(stream, "isatty") and stream.isatty()
            except ValueError:  # a closed stream
                tty = False
            if tty:
                return stream if _width(stream) > 0 else None
        log = log.parent if log.propagate else None
    return None


class Progress:
    """Progress of the current stage: a bar on a terminal, else an INFO line every `every` s."""

    def __init__(self, log: logging.Logger, every: float):
        self.log = log
        self.every = every
        self.last: float | None = None
        self.bar = None
        self.label = None
        self.terminal = _terminal(log) if log.isEnabledFor(logging.INFO) else None

    def update(self, label: str, msg: str, done: int | None = None, total: int | None = None) -> None:
        """Report `msg` for stage `label`; `done` of `total` steps moves the bar."""
        if self.terminal is None:
            now = time.monotonic()
            if self.last is None or now - self.last >= self.every:
                self.log.info(f"[{label}] {msg}")
                self.last = now
            return
        if self.bar is None or self.label != label:
            self.close()
            self.bar = tqdm(
                total=total,
                initial=done or 0,
                desc=f"[{label}]",
                unit="step",
                file=self.terminal,
                leave=False,
                dynamic_ncols=True,
            )
            self.label = label
        if done is not None and done > self.bar.n:
            self.bar.update(done - self.bar.n)
        self.bar.set_postfix_str(msg)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
            self.label = None


class Throughput:
    """A stage loop's speed since it started in this process: particle-steps per second of
    wall-clock time, the wall-clock seconds its remaining steps take at that speed, and the
    neighbour-list rebuilds per 1000 steps (what the Verlet skin, `engine.skin`, costs)."""

    def __init__(self, sim):
        self.sim = sim
        self.n = sim.model.particle_count
        self.t0, self.s0, self.r0 = time.perf_counter(), sim.step_count, sim.rebuilds

    def rate(self) -> float:
        """Particle-steps per second [1/s] so far."""
        return self.n * (self.sim.step_count - self.s0) / max(time.perf_counter() - self.t0, 1e-9)

    def text(self, rate: float) -> str:
        """'R particle-steps/s, B rebuilds/1000 steps' for a progress line."""
        steps = self.sim.step_count - self.s0
        rebuilds = 1000.0 * (self.sim.rebuilds - self.r0) / steps if steps > 0 else 0.0
        return f"{rate:.3e} particle-steps/s, {rebuilds:.2f} rebuilds/1000 steps"

    def eta(self, steps_left: int, rate: float) -> float:
        """Wall-clock seconds [s] of `steps_left` more steps at `rate` particle-steps/s."""
        return steps_left * self.n / max(rate, 1e-9)
