"""The stirring experiment, stage by stage, with HDF5 output and checkpoint/restart.

Stages (as in Guillard et al. 2015):
  1 pour_below      beads inserted on a loose jittered lattice fall and settle up to the
                    level of the cylinder bottom
  2 place_cylinder  the stirrer mesh is added at rest; beads that would overlap it are removed
  3 pour_above      the remaining beads are inserted above and fall around the cylinder
  4 settle          until the mean kinetic energy per bead falls below settle.ke_per_bead;
                    then the free surface and packing fraction are measured
    stiffen         (fill.E_during_fill only) back to beads.E under raised gravity, then g
    settle_wall     (fill.side_wall_mu_during_fill only) the side wall gets walls.mu, settle again
  5 rotate          the stirrer turns about the vertical axis; drag F = 4 M / L, time series,
                    snapshots with the contact list
Bead insertion happens between simulations (a new `Simulation` with the added beads, the
state and contact history carried over by persistent id), never inside the step loop.

Checkpoints (`<output>.ckpt`, written to a temporary file and renamed) hold the bit-exact
simulation state, the random-generator state, the stage and the time series so far: a killed
run loses at most one checkpoint interval, and on the CPU a resumed run reproduces the time
series of an uninterrupted one bitwise.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time

import numpy as np
import warp as wp

from warpdem import __version__
from warpdem.analysis.coarse import mesh_distance
from warpdem.errors import ConfigError, SimulationError
from warpdem.engine.mesh import capped_cylinder, load_mesh, segment_distance
from warpdem.engine.model import ModelBuilder
from warpdem.analysis.results import bin_width, binned, windows
from warpdem.stirring.config import SCHEMA, Key, Scenario
from warpdem.engine.simulation import Simulation, SimulationConfig, subset_state

STAGES = ["pour_below", "place_cylinder", "pour_above", "settle", "stiffen", "settle_wall", "rotate", "done"]
FILL_STAGES = ("pour_below", "place_cylinder", "pour_above", "settle")
# the time series' stage column (stiffening and the settling with side-wall friction are part of
# settling; rotate stays 4)
ROW_STAGE = {"pour_below": 0, "place_cylinder": 1, "pour_above": 2, "settle": 3, "stiffen": 3, "settle_wall": 3, "rotate": 4}
TIMESERIES = [
    "step", "stage", "time", "turns", "torque_z", "drag_force", "force_x", "force_y", "force_z", "kinetic_energy",
    "contacts", "contacts_particle", "contacts_wall", "contacts_mesh", "floor_load", "wall_load", "wall_torque_z",
    "angular_momentum_z",
]
# keys a resumed run may change: stop thresholds and reporting cadence, not the physics (a run
# stopped by a transient overlap can go on with a raised engine.max_overlap_fraction)
RESUME_MAY_CHANGE = (("engine", "max_overlap_fraction"), ("engine", "check_every"), ("output", "progress_every_seconds"),
                     ("output", "checkpoint_every_seconds"), ("output", "checkpoint_every_steps"))


def scenario_changes(old_text: str, new_text: str) -> tuple[list[str], list[str]]:
    """(keys that differ and forbid a resume, allowed changes as 'key: old -> new')."""
    old, new = json.loads(old_text), json.loads(new_text)
    # a key added to the schema since the checkpoint was written, at its default, is no change
    for sec, keys in SCHEMA.items():
        if isinstance(keys, dict) and isinstance(old.get(sec), dict) and isinstance(new.get(sec), dict):
            for key, spec in keys.items():
                if key not in old[sec] and isinstance(spec, Key) and new[sec].get(key) == spec.default:
                    old[sec][key] = spec.default
    allowed = []
    for sec, key in RESUME_MAY_CHANGE:
        a, b = old.get(sec, {}).pop(key, None), new.get(sec, {}).pop(key, None)
        if a != b:
            allowed.append(f"{sec}.{key}: {a} -> {b}")
    blocking = []
    for sec in sorted(set(old) | set(new)):
        a, b = old.get(sec), new.get(sec)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            blocking += [f"{sec}.{k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        else:
            blocking.append(sec)
    return blocking, allowed


class _Paused(Exception):
    """The wall-clock budget (max_wall) is spent; raised right after a checkpoint."""


TIMESERIES_UNITS = {
    "step": "-", "stage": "0 pour_below, 1 place_cylinder, 2 pour_above, 3 settle (and stiffen, settle_wall), 4 rotate", "time": "s", "turns": "turn", "torque_z": "N m", "drag_force": "N", "force_x": "N",
    "force_y": "N", "force_z": "N", "kinetic_energy": "J", "contacts": "-", "contacts_particle": "-", "contacts_wall": "-",
    "contacts_mesh": "-", "floor_load": "N", "wall_load": "N", "wall_torque_z": "N m", "angular_momentum_z": "kg m2/s",
}


class Log:
    """Progress to stderr: one rewritten line on a terminal, else a line every few seconds."""

    def __init__(self, every: float, stream=None):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every = every
        self.last = 0.0

    def info(self, msg):
        if self.tty:
            self.stream.write("\r\033[K")
        self.stream.write(msg + "\n")
        self.stream.flush()

    def progress(self, msg, force=False):
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r\033[K" + msg)
            self.stream.flush()
        elif force or now - self.last >= self.every:
            self.stream.write(msg + "\n")
            self.stream.flush()
            self.last = now


class Runner:
    def __init__(self, scenario: Scenario, output: str, device=None, log: Log | None = None, max_wall: float | None = None):
        if max_wall is not None and not max_wall > 0:
            raise ConfigError([f"max_wall = {max_wall!r}: the wall-clock budget must be > 0 s"])
        self.stop_at = None if max_wall is None else time.monotonic() + max_wall
        self.max_wall = max_wall
        self.scn = scenario
        self.r = scenario.resolved
        self.der = self.r["derived"]
        self.output = output
        self.ckpt = output + ".ckpt"
        self.device = wp.get_device(device)
        self.log = log or Log(self.r["output"]["progress_every_seconds"])
        b = self.r["beads"]
        self.d = b["d"]
        self.radius = 0.5 * self.d
        self.mats, self.bead, self.wall, self.cyl, self.floor = scenario.materials()
        self.stirrer = self._stirrer_mesh()
        eng = self.r["engine"]
        self.every = self.r["output"]["timeseries_every"]
        block = min(eng["check_every"], self.every)
        if self.every % block:
            raise ConfigError([f"output.timeseries_every = {self.every}: must be a multiple of engine.check_every = {eng['check_every']}"])
        self.block = block
        self.rng = np.random.default_rng(self.r["seed"])
        self.rows = {k: [] for k in TIMESERIES}
        self.meta = {"stage": "pour_below", "entered": False, "stage_t0": 0.0, "stage_step0": 0, "snapshot_index": 0, "summary": {},
                     "t_rot0": None, "next_snapshot_turn": None}
        self.sim: Simulation | None = None
        self.with_mesh = False
        self.domain = None
        self._last_ckpt_wall = time.monotonic()
        self._last_ckpt_step = 0

    # ------------------------------------------------------------------ geometry and model
    def _stirrer_mesh(self):
        st = self.r["stirrer"]
        z = self.der["axis_height"]
        if st["stl"]:
            m = load_mesh(os.path.join(self.scn.base_dir, st["stl"]), scale=st["stl_scale"], name="stirrer")
            return m.transformed(translation=(0.0, 0.0, z))
        return capped_cylinder(0.5 * st["diameter"], st["length"], st["facets"], st["segments"], center=(0, 0, z), axis=(1, 0, 0), name="stirrer")

    def _make_sim(self, positions, with_mesh, domain, restoring=False):
        b = ModelBuilder(self.mats)
        b.add_plane((0, 0, 0), (0, 0, 1), self.floor)  # wall 0: floor
        b.add_cylinder_wall((0, 0, 0), (0, 0, 1), self.der["container_radius"], self.wall, inside=True)  # wall 1: side
        if with_mesh:
            b.add_mesh(self.stirrer, self.cyl, pivot=(0, 0, self.der["axis_height"]), axis=(0, 0, 1), omega=0.0)
        b.add_particles(positions, self.radius, self.bead)
        eng = self.r["engine"]
        cfg = SimulationConfig(skin=eng["skin"] or 0.2 * self.d, max_neighbors=eng["max_neighbors"], max_mesh_candidates=eng["max_mesh_candidates"],
                               max_mesh_contacts=eng["max_mesh_contacts"], max_overlap_fraction=eng["max_overlap_fraction"],
                               domain=domain, check_every=self.block, pair_once=eng["pair_once"],
                               pair_slots=eng["pair_slots"])
        self.with_mesh = with_mesh
        self.domain = domain
        self._scale_materials(self._stage_softness())
        sim = Simulation(b.finalize(self.device), dt=self._stage_dt(), config=cfg, check_initial=not restoring)
        if self._pour_friction():
            sim.set_pair(self.bead, self.bead, mu=self.r["fill"]["mu_during_pour"])
        if self._fill_wall_friction():
            sim.set_pair(self.bead, self.wall, mu=self.r["fill"]["side_wall_mu_during_fill"])
        return sim

    def _fill_wall_friction(self) -> bool:
        """Whether the side wall's friction is fill.side_wall_mu_during_fill now (pouring, settling, stiffening)."""
        # FILL_STAGES and stiffen: settle_wall, the stage after them, sets walls.mu
        return self.r["fill"]["side_wall_mu_during_fill"] is not None and self.meta["stage"] in FILL_STAGES + ("stiffen",)

    def _pour_friction(self) -> bool:
        """Whether bead-bead friction is fill.mu_during_pour now (stages 1-3). With a soft fill,
        friction is back for the soft settle and the gravity ramp too: a frictionless bed never
        comes to rest (measured: KE/bead still 5e-10 J after 0.4 s, scenarios/small/tiny.yaml)."""
        if self.r["fill"]["mu_during_pour"] is None:
            return False
        return self.meta["stage"] in ("pour_below", "place_cylinder", "pour_above")

    def _stage_softness(self) -> float:
        """Factor on every Young's modulus in the current stage (fill.E_during_fill / beads.E while filling)."""
        return self.der["fill_stiffness_factor"] if self.meta["stage"] in FILL_STAGES else 1.0

    def _stage_dt(self) -> float:
        return self.der["dt_fill"] if self.meta["stage"] in FILL_STAGES else self.der["dt"]

    def _scale_materials(self, factor, sim=None):
        """Set beads, walls and cylinder to their scenario E times `factor` (rigid stays rigid),
        in the host table and, with `sim`, in its device tables."""
        for k, key in ((self.bead, "beads"), (self.wall, "walls"), (self.floor, "walls"), (self.cyl, "cylinder")):
            E = self.r[key]["E"] * factor
            if sim is not None:
                sim.set_material(k, E=E)
            else:
                self.mats.replace(k, dataclasses.replace(self.mats.materials[k], E=E))

    def _stiffen_time(self) -> float:
        """Default gravity-ramp duration [s]: 10 times the time a sound wave takes to cross the
        bed, c = d sqrt(k_n / m) with the Hertz stiffness k_n of a contact carrying the bottom
        pressure rho g phi H over d^2 (an order-of-magnitude estimate)."""
        b = self.r["beads"]
        H = self.r["container"]["height"]
        F = b["density"] * 9.81 * self.r["fill"]["packing_fraction"] * H * self.d**2
        y_eff = b["E"] / (2 * (1 - b["nu"] ** 2))
        r_eff = 0.25 * self.d
        delta = (3 * F / (4 * y_eff * math.sqrt(r_eff))) ** (2 / 3)
        k_n = 2 * y_eff * math.sqrt(r_eff * delta)
        c = self.d * math.sqrt(k_n / self.der["bead_mass"])
        return 10 * H / c

    def _domain(self, top):
        R = self.der["container_radius"]
        zmax = max(top, self.r["container"]["height"]) + 10 * self.d
        return ((-R - self.d, -R - self.d, -self.d), (R + self.d, R + self.d, zmax))

    def _lattice(self, count, z0):
        """`count` bead centres on a jittered square lattice, layer by layer from z0 upwards,
        inside the container and clear of the stirrer, without overlaps (spacing - 2 jitter >= 1.01 d)."""
        f = self.r["fill"]
        s = f["lattice_spacing"] * self.d
        jit = f["jitter"] * self.d
        R = self.der["container_radius"] - self.radius - jit - 0.01 * self.d
        n = int(2 * R / s) + 1
        g = (np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2) - 0.5 * (n - 1)) * s
        g = g[np.hypot(g[:, 0], g[:, 1]) <= R]
        st = self.r["stirrer"]
        L, D, za = st["length"], st["diameter"], self.der["axis_height"]
        reach = math.hypot(0.5 * L, 0.5 * D) + self.radius + jit + 0.05 * self.d
        out = []
        z = z0
        total = 0
        while total < count:
            layer = np.column_stack([g, np.full(len(g), z)])
            if self.with_mesh and abs(z - za) < reach:
                if st["stl"]:
                    clear = mesh_distance(layer, self.stirrer.vertices, self.stirrer.triangles) > self.radius + jit + 0.05 * self.d
                else:
                    a, b = np.array([-L / 2, 0, za]), np.array([L / 2, 0, za])
                    clear = segment_distance(layer, a, b) > 0.5 * D + self.radius + jit + 0.05 * self.d
                layer = layer[clear]
            layer = layer + np.column_stack([self.rng.uniform(-jit, jit, (len(layer), 3))])
            out.append(layer[: count - total])
            total += len(out[-1])
            z += s
        return np.vstack(out) if out else np.zeros((0, 3))

    # ------------------------------------------------------------------ measurement
    def free_surface(self, x):
        """Mean over 2 d x 2 d columns (inside 0.8 R) of the highest bead top [m]."""
        R = self.der["container_radius"]
        sel = np.hypot(x[:, 0], x[:, 1]) < 0.8 * R
        cell = 2 * self.d
        ij = np.floor(x[sel, :2] / cell).astype(np.int64)
        key = ij[:, 0] * 100003 + ij[:, 1]
        order = np.argsort(key)
        key, top = key[order], x[sel, 2][order] + self.radius
        starts = np.r_[0, np.nonzero(np.diff(key))[0] + 1]
        return float(np.maximum.reduceat(top, starts).mean())

    def packing_fraction(self, x, z_surface):
        """Bead volume (by centres) over the volume of r < 0.8 R, 3 d < z < z_s - 3 d, leaving out
        the horizontal band |z - z_axis| < D/2 + 3 d that the stirrer sweeps."""
        R = self.der["container_radius"]
        za = self.der["axis_height"]
        band = 0.5 * self.r["stirrer"]["diameter"] + 3 * self.d
        lo, hi = 3 * self.d, z_surface - 3 * self.d
        sel = (np.hypot(x[:, 0], x[:, 1]) < 0.8 * R) & (x[:, 2] > lo) & (x[:, 2] < hi) & (np.abs(x[:, 2] - za) >= band)
        height = (hi - lo) - max(0.0, min(hi, za + band) - max(lo, za - band))
        vol = math.pi * (0.8 * R) ** 2 * height
        return float(np.sum(sel) * math.pi * self.d**3 / 6 / vol) if height > 4 * self.d else float("nan")

    def global_packing_fraction(self, n, z_surface):
        """Bead volume over the container volume below the free surface minus the stirrer's."""
        st = self.r["stirrer"]
        vol = math.pi * self.der["container_radius"] ** 2 * z_surface - math.pi * (0.5 * st["diameter"]) ** 2 * st["length"]
        return n * math.pi * self.d**3 / 6 / vol

    # ------------------------------------------------------------------ time series and output
    def _row(self, stage_index):
        sim = self.sim
        dg = sim.diagnostics()
        omega = self.der["omega"]
        if self.with_mesh:
            f, tq = sim.mesh_force_torque(0)
        else:
            f, tq = np.zeros(3), np.zeros(3)
        wf, wt = sim.wall_forces_and_torques()
        turns = 0.0
        if self.meta["t_rot0"] is not None:
            turns = float(sim.state.mesh_angle.numpy()[0]) / (2 * math.pi)
        torque = -float(tq[2]) * math.copysign(1.0, omega)  # resisting the rotation: positive
        vals = {
            "step": sim.step_count, "stage": stage_index, "time": sim.time, "turns": turns, "torque_z": torque,
            "drag_force": 4 * torque / self.r["stirrer"]["length"], "force_x": float(f[0]), "force_y": float(f[1]), "force_z": float(f[2]),
            "kinetic_energy": dg["kinetic_energy"], "contacts": dg["contacts_particle"] + dg["contacts_wall"] + dg["contacts_mesh"],
            "contacts_particle": dg["contacts_particle"], "contacts_wall": dg["contacts_wall"], "contacts_mesh": dg["contacts_mesh"],
            "floor_load": -float(wf[0, 2]), "wall_load": -float(wf[1, 2]), "wall_torque_z": float(wt[:, 2].sum()),
            "angular_momentum_z": float(dg["angular_momentum"][2]),
        }
        for k in TIMESERIES:
            self.rows[k].append(vals[k])
        return vals

    def _h5(self, mode="a"):
        import h5py  # noqa: PLC0415

        return h5py.File(self.output, mode)

    def _write_header(self):
        import h5py  # noqa: PLC0415

        with self._h5("w") as h:
            h.attrs["scenario"] = self.scn.to_text()
            h.attrs["warpdem_version"] = __version__
            h.attrs["warp_version"] = wp.__version__
            h.attrs["device"] = f"{self.device} ({self.device.name})"
            h.attrs["dt"] = self.der["dt"]
            h.attrs["status"] = "running"
            h.attrs["drag_dimensionless_rho"] = "grain density rho_g: F / (rho_g g L^2 D); *_bulk use the bulk density phi rho_g"
            g = h.create_group("timeseries")
            for k, u in TIMESERIES_UNITS.items():
                g.attrs[f"unit_{k}"] = u
            h.create_group("snapshots")
        del h5py

    def _flush(self, status=None):
        with self._h5() as h:
            g = h["timeseries"]
            for k in TIMESERIES:
                if k in g:
                    del g[k]
                g.create_dataset(k, data=np.asarray(self.rows[k], dtype=np.float64 if k not in ("step", "stage", "contacts", "contacts_particle", "contacts_wall", "contacts_mesh") else np.int64))
            for k, v in self.meta["summary"].items():
                h.attrs[k] = v
            h.attrs["stage"] = self.meta["stage"]
            if status is not None:
                h.attrs["status"] = status

    def _snapshot(self, contacts):
        sim = self.sim
        k = self.meta["snapshot_index"]
        x, v, w = sim.positions(), sim.velocities(), sim.angular_velocities()
        with self._h5() as h:
            g = h["snapshots"].create_group(str(k))
            g.attrs["time"] = sim.time
            g.attrs["step"] = sim.step_count
            g.attrs["turns"] = float(sim.state.mesh_angle.numpy()[0]) / (2 * math.pi) if self.with_mesh else 0.0
            g.attrs["mesh_angle"] = float(sim.state.mesh_angle.numpy()[0]) if self.with_mesh else 0.0
            g.create_dataset("positions", data=x)
            g.create_dataset("velocities", data=v.astype(np.float32))
            g.create_dataset("angular_velocities", data=w.astype(np.float32))
            g.create_dataset("radius", data=sim.model.particle_radius_host.astype(np.float32))
            if self.with_mesh:
                g.create_dataset("stirrer_vertices", data=sim.mesh_vertices(0))
                g.create_dataset("stirrer_triangles", data=self.stirrer.triangles)
            c = g.create_group("contacts")
            c.attrs["kind"] = "0 particle-particle (id_j particle id), 1 wall (id_j 0 floor, 1 side wall), 2 stirrer"
            c.attrs["force"] = "force on id_i from id_j [N]"
            c.attrs["branch"] = "from the partner's centre (particle) or the contact point (wall, stirrer) to the centre of id_i [m]"
            for key in ("kind", "id_i", "id_j", "force", "branch"):
                c.create_dataset(key, data=contacts[key])
        if self.r["output"]["vtk"]:
            from warpdem.viz.vtk import write_mesh_vtp, write_particles_vtp  # noqa: PLC0415

            folder = os.path.splitext(self.output)[0] + "_vtk"
            os.makedirs(folder, exist_ok=True)
            write_particles_vtp(os.path.join(folder, f"particles_{k:05d}.vtp"), x, sim.model.particle_radius_host, velocity=v, angular_velocity=w,
                                ids=np.arange(len(x)))
            if self.with_mesh:
                write_mesh_vtp(os.path.join(folder, f"stirrer_{k:05d}.vtp"), sim.mesh_vertices(0), self.stirrer.triangles)
        self.meta["snapshot_index"] = k + 1

    # ------------------------------------------------------------------ checkpoints
    def _checkpoint(self):
        sim = self.sim
        sim.check()  # never checkpoint a state the device has flagged: the last good one stays
        order = np.argsort(sim.model.particle_id.numpy())
        meta = dict(self.meta, rng=self.rng.bit_generator.state, with_mesh=self.with_mesh, domain=self.domain,
                    n_beads=sim.model.particle_count, scenario=self.scn.to_text())
        arrays = {"x_by_id": sim.state.particle_x.numpy()[order]}
        arrays.update({"exact/" + k: v for k, v in sim.exact_state().items()})
        arrays.update({"ts/" + k: np.asarray(v) for k, v in self.rows.items()})
        tmp = self.ckpt + ".tmp"
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta, default=_json_default)), **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.ckpt)
        self._flush()
        self._last_ckpt_wall = time.monotonic()
        self._last_ckpt_step = sim.step_count

    def _maybe_checkpoint(self):
        out = self.r["output"]
        due = time.monotonic() - self._last_ckpt_wall >= out["checkpoint_every_seconds"]
        if out["checkpoint_every_steps"]:
            due |= self.sim.step_count - self._last_ckpt_step >= out["checkpoint_every_steps"]
        pause = self.stop_at is not None and time.monotonic() >= self.stop_at
        if due or pause:
            self._checkpoint()
        if pause:
            raise _Paused()

    def _resume(self):
        if not os.path.exists(self.ckpt):
            raise ConfigError([f"--resume: no checkpoint {self.ckpt!r} next to the output; start without --resume"])
        with np.load(self.ckpt, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            blocking, allowed = scenario_changes(meta["scenario"], self.scn.to_text())
            if blocking:
                raise ConfigError([f"--resume: the scenario differs from the one in {self.ckpt!r} in {', '.join(blocking[:8])}; "
                                   f"resume with the same file (only {', '.join('.'.join(k) for k in RESUME_MAY_CHANGE)} may change) or start anew"])
            for change in allowed:
                self.log.info(f"resuming with {change}")
            # the stage first: _make_sim sets the pour friction from it
            self.meta = {k: meta[k] for k in ("stage", "entered", "stage_t0", "stage_step0", "snapshot_index", "summary", "t_rot0", "next_snapshot_turn")}
            self.sim = self._make_sim(z["x_by_id"], meta["with_mesh"], tuple(tuple(c) for c in meta["domain"]), restoring=True)
            self.sim.restore_exact_state({k[6:]: z[k] for k in z.files if k.startswith("exact/")})
            self.rows = {k: z["ts/" + k].tolist() for k in TIMESERIES}
        self.rng.bit_generator.state = meta["rng"]
        try:
            with self._h5() as h:
                for name in list(h["snapshots"].keys()):
                    if int(name) >= self.meta["snapshot_index"]:
                        del h["snapshots"][name]
                here = f"{self.device} ({self.device.name})"
                if h.attrs.get("device") != here:  # resumed elsewhere: say where each part ran
                    h.attrs["resumed_on"] = json.dumps(json.loads(h.attrs.get("resumed_on", "[]")) + [f"step {self.sim.step_count}: {here}"])
                    h.attrs["device"] = here
                if allowed:  # the output records the settings it now runs with, and what changed
                    h.attrs["scenario"] = self.scn.to_text()
                    h.attrs["resume_changes"] = json.dumps(json.loads(h.attrs.get("resume_changes", "[]")) + allowed)
        except OSError:
            self.log.info(f"output {self.output!r} was unreadable: rewritten from the checkpoint (its snapshots are lost)")
            self._write_header()
        self._flush()
        self._last_ckpt_step = self.sim.step_count
        self.log.info(f"resumed from {self.ckpt} at step {self.sim.step_count} (stage {self.meta['stage']}, t = {self.sim.time:.4g} s)")

    # ------------------------------------------------------------------ stages
    def _advance(self, steps, stage_index):
        """Run `steps` steps in time-series chunks: a row per chunk, checkpoints when due."""
        done = 0
        while done < steps:
            k = min(self.every, steps - done)
            self.sim.run(k)
            done += k
            if self.sim.step_count % self.every == 0:
                self._row(stage_index)
            self._maybe_checkpoint()

    def _enter(self):
        """Mark the current stage as set up (its insertion done) and checkpoint, so that a
        resume continues the stage's loop instead of setting it up again."""
        self.meta.update(entered=True, stage_t0=self.sim.time, stage_step0=self.sim.step_count)
        self._checkpoint()

    def _settle_until(self, stage_index, min_time, label):
        """Run until the mean kinetic energy per bead < threshold (after min_time) or max_time,
        checked every ~0.01 s counted from the stage start (so a resumed run checks at the
        same steps)."""
        sim = self.sim
        t0, s0 = self.meta["stage_t0"], self.meta["stage_step0"]
        thr = self.der["settle_ke_per_bead"]
        n = sim.model.particle_count
        chunk = max(self.every, int(round(0.01 / self._stage_dt() / self.every)) * self.every)
        t_wall = time.perf_counter()
        s_wall = sim.step_count
        # a run paused (or killed after a checkpoint) right at a check point resumes there with
        # that check still to make: it is made before stepping on
        on_check_point = sim.step_count > s0 and (sim.step_count - s0) % chunk == 0
        while True:
            done = sim.step_count - s0
            if not on_check_point:
                self._advance((done // chunk + 1) * chunk - done, stage_index)
            on_check_point = False
            ke = sim.diagnostics()["kinetic_energy"] / n
            el = sim.time - t0
            rate = n * (sim.step_count - s_wall) / max(time.perf_counter() - t_wall, 1e-9)
            self.log.progress(f"[{label}] t = {sim.time:.4f} s, KE/bead = {ke:.3e} J (target {thr:.1e}), {rate:.3e} particle-steps/s")
            if el >= min_time and ke < thr:
                return True
            if el >= self.r["settle"]["max_time"]:
                self.log.info(f"[{label}] not settled after settle.max_time = {self.r['settle']['max_time']} s (KE/bead {ke:.3e} J > {thr:.1e}); going on")
                return False

    def run(self, resume=False):
        if resume:
            self._resume()
        else:
            for p in (self.output, self.ckpt):
                if os.path.exists(p):
                    os.remove(p)
            self._write_header()
        n_total = self.der["bead_count"]
        self.log.info(f"warpdem {self.r['name']}: {n_total} beads, d = {self.d:g} m, E = {self.r['beads']['E']:g} Pa, dt = {self.der['dt']:.4g} s "
                      f"({self.der['dt'] / self.der['rayleigh_time']:.3f} T_R) on {self.device} ({self.device.name})")
        try:
            while self.meta["stage"] != "done":
                stage = self.meta["stage"]
                getattr(self, "_stage_" + stage)()
                self.meta.update(stage=STAGES[STAGES.index(stage) + 1], entered=False)
                self._checkpoint()
        except SimulationError as exc:
            if self.sim is not None:
                self._flush(status=f"failed: {exc}")
            self.log.info(f"stopped: the last checkpoint ({self.ckpt}) is kept; output so far in {self.output}")
            raise
        except _Paused:
            self._flush(status="paused")
            self.log.info(f"paused after the wall-clock budget of {self.max_wall:g} s at step {self.sim.step_count} (stage {self.meta['stage']}): "
                          f"checkpoint {self.ckpt} written, --resume continues from it")
            return dict(self.meta["summary"], paused=True)
        except KeyboardInterrupt:
            # the interrupt may land between two launches of a step: no checkpoint of this state,
            # the time series so far goes to the output and --resume starts from the last checkpoint
            if self.sim is not None:
                self._flush(status="interrupted")
            self.log.info(f"interrupted: the last checkpoint ({self.ckpt}) is kept (--resume continues from it); output so far in {self.output}")
            raise
        self._flush(status="complete")
        return dict(self.meta["summary"])

    def _stage_pour_below(self):
        if not self.meta["entered"]:
            n1 = self.der["beads_below_cylinder"]
            x = self._lattice(n1, self.radius + self.r["fill"]["jitter"] * self.d + 0.01 * self.d)
            self.sim = self._make_sim(x, False, self._domain(float(x[:, 2].max())))
            self.meta["summary"]["pour_below_top"] = float(x[:, 2].max())
            self.log.info(f"[1 pour_below] {len(x)} beads from a {float(x[:, 2].max()):.4g} m high lattice")
            self._enter()
        fall = math.sqrt(2 * self.meta["summary"]["pour_below_top"] / 9.81)
        self._settle_until(0, 1.2 * fall, "1 pour_below")

    def _stage_place_cylinder(self):
        st = self.sim.get_state()
        x = st["particle_x"]
        if self.r["stirrer"]["stl"]:
            dist = mesh_distance(x, self.stirrer.vertices, self.stirrer.triangles)
        else:
            s = self.r["stirrer"]
            za = self.der["axis_height"]
            a, b = np.array([-s["length"] / 2, 0, za]), np.array([s["length"] / 2, 0, za])
            dist = segment_distance(x, a, b) - 0.5 * s["diameter"]
        keep = np.nonzero(dist > self.radius + 0.01 * self.d)[0]
        removed = len(x) - len(keep)
        self.sim = self._make_sim(x[keep], True, self.domain)
        self.sim.load_state(subset_state(st, keep))
        self.meta["summary"]["beads_removed_at_placement"] = removed
        self.log.info(f"[2 place_cylinder] stirrer placed ({len(self.stirrer.triangles)} triangles); {removed} beads in its way removed")

    def _stage_pour_above(self):
        if not self.meta["entered"]:
            st = self.sim.get_state()
            x = st["particle_x"]
            n_new = self.der["bead_count"] - len(x)
            top = float(x[:, 2].max())
            new = self._lattice(n_new, top + self.r["fill"]["lattice_spacing"] * self.d)
            allx = np.vstack([x, new])
            self.sim = self._make_sim(allx, True, self._domain(float(allx[:, 2].max())))
            self.sim.load_state(st)
            fall = math.sqrt(2 * (float(new[:, 2].max()) - top + self.d) / 9.81) if len(new) else 0.0
            self.meta["summary"]["pour_above_steps"] = int(round(1.2 * fall / self._stage_dt() / self.every)) * self.every
            self.log.info(f"[3 pour_above] {len(new)} beads from up to {float(allx[:, 2].max()):.4g} m")
            self._enter()
        done = self.sim.step_count - self.meta["stage_step0"]
        self._advance(self.meta["summary"]["pour_above_steps"] - done, 2)

    def _stage_settle(self):
        if not self.meta["entered"]:
            if not self._pour_friction():
                self.sim.set_pair(self.bead, self.bead, mu=self.r["beads"]["mu"])  # friction back after the pour
            self._enter()
        settled = self._settle_until(3, 0.0, "4 settle")
        summ = self.meta["summary"]
        summ.update(self._measure_bed(), settled=bool(settled), depth_requested=self.r["stirrer"]["depth"])
        bulk = summ["packing_fraction"]
        bulk = f"{bulk:.3f} (bulk)" if math.isfinite(bulk) else "n/a in bulk (less than 4 d of bed outside the stirrer's band)"
        self.log.info(f"[4 settle] free surface at {summ['free_surface_height']:.4g} m, packing fraction {bulk}, "
                      f"{summ['packing_fraction_global']:.3f} (global), axis depth h = {summ['depth']:.4g} m "
                      f"(requested {self.r['stirrer']['depth']:g}), h/L = {summ['depth_over_L']:.2f}")

    def _measure_bed(self) -> dict:
        """Bead count, free surface [m], packing fractions (bulk, global) and axis depth [m], h/L."""
        x = self.sim.positions()
        zs = self.free_surface(x)
        depth = zs - self.der["axis_height"]
        return {"bead_count": int(len(x)), "free_surface_height": zs, "packing_fraction": self.packing_fraction(x, zs),
                "packing_fraction_global": self.global_packing_fraction(len(x), zs), "depth": depth,
                "depth_over_L": depth / self.r["stirrer"]["length"]}

    def _stage_stiffen(self):
        """Soft fill -> target stiffness. Scaling every modulus and gravity by the same factor
        leaves a static packing in equilibrium (Hertz forces, the tangential springs' forces and
        the Coulomb limit are all linear in E at fixed overlaps and spring lengths), so E is
        restored with gravity raised by E / E_during_fill, and gravity is then lowered
        geometrically to g over fill.stiffen_time, slowly enough for the bed to follow."""
        soft = self.der["fill_stiffness_factor"]
        if soft == 1.0:
            return
        sim = self.sim
        g0 = 9.81
        if not self.meta["entered"]:
            self._scale_materials(1.0, sim)
            sim.set_dt(self.der["dt"])
            sim.set_gravity((0.0, 0.0, -g0 / soft))
            ramp = self.r["fill"]["stiffen_time"] or self._stiffen_time()
            self.meta["summary"]["stiffen_steps"] = max(1, int(math.ceil(ramp / self.der["dt"] / self.every))) * self.every
            self.log.info(f"[5 stiffen] E x {1 / soft:.4g}, gravity {g0 / soft:.4g} -> {g0} m/s2 over {self.meta['summary']['stiffen_steps']} steps "
                          f"({self.meta['summary']['stiffen_steps'] * self.der['dt']:.3g} s), dt {self.der['dt_fill']:.3g} -> {self.der['dt']:.3g} s")
            self._enter()
        n_ramp = self.meta["summary"]["stiffen_steps"]
        while (done := sim.step_count - self.meta["stage_step0"]) < n_ramp:
            s_next = min(done + self.every, n_ramp)
            sim.set_gravity((0.0, 0.0, -g0 * soft ** (-(1.0 - s_next / n_ramp))))
            self._advance(s_next - done, ROW_STAGE["stiffen"])
        sim.set_gravity((0.0, 0.0, -g0))
        settled = self._settle_until(ROW_STAGE["stiffen"], 0.0, "5 stiffen")
        summ = self.meta["summary"]
        summ.update(settled=bool(settled), free_surface_height_soft=summ["free_surface_height"], packing_fraction_soft=summ["packing_fraction"])
        summ.update(self._measure_bed())
        self.log.info(f"[5 stiffen] free surface {summ['free_surface_height_soft']:.5g} -> {summ['free_surface_height']:.5g} m, packing fraction "
                      f"{summ['packing_fraction_soft']:.4f} -> {summ['packing_fraction']:.4f}, h/L = {summ['depth_over_L']:.3f}")

    def _stage_settle_wall(self):
        """With fill.side_wall_mu_during_fill: the side wall gets walls.mu and the bed settles
        again. The friction starts from unstretched springs on a bed that is nearly at rest, so
        what the side wall carries afterwards comes from the last of the settling, not from the
        pour's rebound."""
        if self.r["fill"]["side_wall_mu_during_fill"] is None:
            return
        sim = self.sim
        if not self.meta["entered"]:
            self.log.info(f"[4 settle] side-wall friction {self.r['fill']['side_wall_mu_during_fill']:g} -> {self.r['walls']['mu']:g} (walls.mu); "
                          + self._load_shares())
            sim.set_pair(self.bead, self.wall, mu=self.r["walls"]["mu"])
            self.meta["summary"]["side_wall_friction_from_step"] = sim.step_count
            self._enter()
        settled = self._settle_until(ROW_STAGE["settle_wall"], 0.0, "4 settle, side-wall friction on")
        self.meta["summary"].update(settled_with_side_wall_friction=bool(settled))
        self.meta["summary"].update(self._measure_bed())
        self.log.info(f"[4 settle] with side-wall friction: h/L = {self.meta['summary']['depth_over_L']:.3f}; " + self._load_shares())

    def _load_shares(self) -> str:
        """The vertical loads of the floor, side wall and stirrer over the beads' weight, last step."""
        sim = self.sim
        wf = sim.wall_forces()
        fm = sim.mesh_force_torque(0)[0] if self.with_mesh else np.zeros(3)
        weight = sim.model.particle_count * self.der["bead_mass"] * 9.81
        return f"the floor carries {-wf[0, 2] / weight:.3f} W, the side wall {-wf[1, 2] / weight:.3f} W, the stirrer {-fm[2] / weight:.3f} W"

    def _stage_rotate(self):
        sim = self.sim
        omega = self.der["omega"]
        turns = self.r["stirrer"]["turns"]
        if self.meta["t_rot0"] is None:
            sim.set_mesh_motion(0, omega=omega)
            self.meta["t_rot0"] = sim.time
            self.meta["next_snapshot_turn"] = 0.0
        total_steps = int(round(turns / self.r["stirrer"]["rate"] / self.der["dt"] / self.every)) * self.every
        start_step = int(round((sim.time - self.meta["t_rot0"]) / self.der["dt"]))
        snap = self.r["output"]["snapshot_every_turns"]
        n = sim.model.particle_count
        t_wall = time.perf_counter()
        s0 = sim.step_count
        step_in_stage = start_step
        while step_in_stage < total_steps:
            k = min(self.every, total_steps - step_in_stage)
            cur_turns = float(sim.state.mesh_angle.numpy()[0]) / (2 * math.pi)
            if snap > 0 and cur_turns + 1e-9 >= self.meta["next_snapshot_turn"]:
                self._snapshot(sim.record_step())
                self.meta["next_snapshot_turn"] += snap
                k -= 1
            if k > 0:
                sim.run(k)
            step_in_stage = int(round((sim.time - self.meta["t_rot0"]) / self.der["dt"]))
            if sim.step_count % self.every == 0:
                row = self._row(4)
                el = time.perf_counter() - t_wall
                rate = n * (sim.step_count - s0) / max(el, 1e-9)
                eta = (total_steps - step_in_stage) * n / max(rate, 1e-9)
                self.log.progress(f"[5 rotate] {row['turns']:.3f}/{turns:g} turns, t = {sim.time:.4f} s, drag {row['drag_force']:.4g} N, "
                                  f"{rate:.3e} particle-steps/s, ETA {eta:.0f} s")
            self._maybe_checkpoint()
        if snap > 0:
            self._snapshot(sim.record_step())
        self._summarise()

    def _summarise(self):
        t = np.asarray(self.rows["turns"])
        drag = np.asarray(self.rows["drag_force"])
        stage = np.asarray(self.rows["stage"])
        rot = stage == ROW_STAGE["rotate"]
        t, drag = t[rot], drag[rot]
        sels = windows(self.r["stirrer"]["turns"], self.der["stationary_turns"], t)
        summ = self.meta["summary"]
        scale = self.der["drag_scale_grain"]
        phi = summ.get("packing_fraction", float("nan"))
        if not math.isfinite(phi):
            phi = summ.get("packing_fraction_global", float("nan"))
        for window in ("first_half_turn", "stationary"):
            name, sel = "drag_" + window, sels[window]
            val = float(drag[sel].mean()) if sel.any() else float("nan")
            summ[name] = val
            summ[name + "_dimensionless"] = val / scale
            summ[name + "_dimensionless_bulk"] = val / (scale * phi)
            # the uncertainty of the mean: standard error of the means over the window's bins
            w = bin_width(window, self.der["stationary_turns"])
            _, per = binned(t, drag, w, sel)
            summ[name + "_spread"] = float(np.std(per) / math.sqrt(len(per))) if len(per) > 1 else float("nan")
            summ[name + "_spread_bin_turns"] = w
        self.log.info(f"[5 rotate] drag first half turn {summ['drag_first_half_turn']:.4g} N ({summ['drag_first_half_turn_dimensionless']:.3g} rho_g g L^2 D), "
                      f"stationary {summ['drag_stationary']:.4g} N ({summ['drag_stationary_dimensionless']:.3g})")


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def run_scenario(scenario: Scenario, output: str, device=None, resume=False, log=None, max_wall=None) -> dict:
    """Run a scenario to the end, or until `max_wall` seconds of wall clock have passed (then it
    checkpoints and returns with summary["paused"] = True), writing `output` (HDF5). Returns the
    summary numbers."""
    return Runner(scenario, output, device=device, log=log, max_wall=max_wall).run(resume=resume)


def open_output(path: str, mode: str = "r"):
    """Open a warpdem output file (h5py.File), or raise ConfigError saying why it is not one."""
    import h5py  # noqa: PLC0415

    try:
        h = h5py.File(path, mode)
    except OSError as exc:
        raise ConfigError([f"{path!r}: not a readable warpdem HDF5 file ({exc})"]) from None
    if "scenario" not in h.attrs:
        h.close()
        raise ConfigError([f"{path!r}: not a warpdem output (no 'scenario' attribute)"])
    return h


def info(path: str) -> str:
    """A human summary of an output file: scenario, progress, summary numbers."""
    with open_output(path) as h:
        scn = json.loads(h.attrs["scenario"])
        ts = h["timeseries"]
        lines = [f"{path}: {scn.get('name')}  status: {h.attrs.get('status')}  stage: {h.attrs.get('stage')}",
                 f"  warpdem {h.attrs.get('warpdem_version')}, warp {h.attrs.get('warp_version')}, device {h.attrs.get('device')}, dt = {h.attrs.get('dt'):.4g} s"]
        if "time" in ts and len(ts["time"]):
            lines.append(f"  {len(ts['time'])} time-series rows, t = {ts['time'][-1]:.4g} s, turns = {ts['turns'][-1]:.3f} of {scn['stirrer']['turns']:g}")
        dropped = h["snapshots"].attrs.get("dropped")
        lines.append(f"  snapshots: {len(h['snapshots'])}" + (f" ({dropped} dropped by warpdem reduce)" if dropped is not None else ""))
        for k in ("bead_count", "packing_fraction", "free_surface_height", "depth", "depth_over_L", "beads_removed_at_placement",
                  "drag_first_half_turn", "drag_first_half_turn_dimensionless", "drag_stationary", "drag_stationary_dimensionless", "settled",
                  "side_wall_friction_from_step", "settled_with_side_wall_friction"):
            if k in h.attrs:
                v = h.attrs[k]
                lines.append(f"  {k} = {v:.5g}" if isinstance(v, (float, np.floating)) else f"  {k} = {v}")
        return "\n".join(lines)
