"""The step loop: construction, CUDA-graph capture, the run, and the setters a user needs.

    sim = Simulation(model, dt=1e-6, config=SimulationConfig(skin=0.3e-3))
    sim.run(10_000)                 # steps; checks device error flags every `check_every`
    x = sim.positions()             # (N, 3) [m], in persistent-id order

One step (velocity Verlet, as LIGGGHTS `nve/sphere`) is the list of physics terms in `_step`.
Nothing in a step allocates or reads device memory from the host; on CUDA a block of
`check_every` steps is captured once into a graph and replayed, and the rebuild is a
conditional node of it. Every launch is recorded once, at construction, by the wrappers beside
its kernel (`warpdem.kernels`), and replayed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

import warpdem.engine.snapshot as snapshot
from warpdem.engine.config import SimulationConfig
from warpdem.engine.controls import RuntimeParameters
from warpdem.engine.insertion import Insertion, InsertionSchedule
from warpdem.engine.model import Model
from warpdem.engine.neighbors import NeighborSearch
from warpdem.engine.snapshot import subset_state
from warpdem.engine.state import Contacts, Control, State
from warpdem.engine.views import HostViews
from warpdem.errors import ConfigError, SimulationError
from warpdem.kernels import diagnostics, insert, integrate, mesh_contacts, particle_contacts, walls
from warpdem.kernels.types import Flag, contact_record


@dataclasses.dataclass
class _ContactForces:
    """The recorded launches of one contact-force evaluation (with or without a contact record)."""

    particles: wp.Launch
    mirrored: wp.Launch | None
    mesh: tuple[wp.Launch, ...] | None  # the candidates' tests (CUDA), then the forces


class Simulation(HostViews, RuntimeParameters):
    """Runs a `Model` forward in time with a fixed time step dt [s] (changeable: `set_dt`).

    model (immutable), state (State), control (Control), contacts (Contacts) and search
    (NeighborSearch) are the pieces every kernel wrapper takes."""

    def __init__(
        self,
        model: Model,
        dt: float,
        config: SimulationConfig | None = None,
        check_initial: bool = True,
        insertion: InsertionSchedule | None = None,
    ):
        """`check_initial=False` skips the error check of the set-up evaluation at t = 0, for a
        simulation whose state `restore_exact_state` replaces next (a resume mid-rotation: the
        beads lie where the mesh, still at its initial pose here, was long ago). `insertion`:
        particles parked at their model positions until their scheduled step
        (`warpdem.engine.insertion`)."""
        cfg = config or SimulationConfig()
        d_max = 2.0 * float(model.particle_radius_host.max())
        problems = cfg.problems(d_max)
        if not (isinstance(dt, (float, int)) and dt > 0 and math.isfinite(dt)):
            problems.append(f"dt = {dt!r}: must be a positive number of seconds")
        if problems:
            raise ConfigError(problems)
        self.model = model
        self.config = cfg
        self.device = dev = model.device
        self.skin = float(cfg.skin if cfg.skin is not None else 0.2 * d_max)
        # the particle-force walk of the device and slot count (kernels.particle_contacts)
        self.walk = particle_contacts.walk_for(dev.is_cuda, cfg.max_neighbors)
        self.state = State(model)
        self._insertion = Insertion(insertion, model.particle_count, dev) if insertion is not None else None
        if self._insertion is not None:
            self._insertion.park(self.state)
        self.control = Control(model, dt, cfg.damping, cfg.max_overlap_fraction)
        self.contacts = Contacts(model, cfg, self.walk is particle_contacts.Walk.LOWER_ID)
        self.search = NeighborSearch(model, self.state, self.contacts, cfg, self.skin)
        # capture_if takes a one-element condition; outside a graph on CUDA it reads it back
        self._rebuild_flag = self.state.flags[Flag.REBUILD : Flag.REBUILD + 1]
        # per-wall sums of contacts.wall_contact_force, made on demand (wall_forces)
        self.wall_force = wp.zeros(model.wall_count, dtype=wp.vec3d, device=dev)
        self.wall_torque = wp.zeros(model.wall_count, dtype=wp.vec3d, device=dev)
        self.diag_ke = wp.zeros(1, dtype=wp.float64, device=dev)
        self.diag_l = wp.zeros(1, dtype=wp.vec3d, device=dev)
        self.diag_contacts = wp.zeros(3, dtype=wp.int32, device=dev)
        self._rec_on = None
        self._recorded_forces = None
        # particle-steps launched by this object (particle count times steps), for throughput reports
        self.particle_steps_run = 0
        self._record_launches()
        self._graph = None
        self.set_mesh_stream(cfg.mesh_stream is None or cfg.mesh_stream)
        # t = 0: mesh pose, first list, and forces without advancing the springs
        self._advance_mesh_pose()
        self.search.rebuild()
        self._initial_forces()
        if check_initial:
            self.check()

    def _record_launches(self):
        m, st, ctl, c = self.model, self.state, self.control, self.contacts
        half_skin_sq = (0.5 * self.skin) ** 2
        self._clock = integrate.clock(st, ctl, self.config.force_rebuild_every)
        self._vertices = integrate.mesh_vertices(m, st, c, half_skin_sq)
        verlet = integrate.integrator(st, ctl, c, half_skin_sq, self.config.domain)
        self._begin = integrate.begin(st, c, verlet)
        self._end = integrate.end(st, c, verlet)
        self._end_begin = integrate.end_begin(st, c, verlet)
        self._forces = self._contact_force_launches(contact_record(1, False, self.device))
        self._apply_mesh = mesh_contacts.apply_forces(m, st, c)
        self._wall_sums = walls.wall_sums(m, st, c, self.wall_force, self.wall_torque)
        self._diagnostics = diagnostics.diagnostics(m, st, c, self.diag_ke, self.diag_l, self.diag_contacts)
        self._insert = insert.activate(m, st, self._insertion) if self._insertion is not None else None

    def _contact_force_launches(self, rec) -> _ContactForces:
        m, st, ctl, c = self.model, self.state, self.control, self.contacts
        return _ContactForces(
            particle_contacts.particle_forces(m, st, ctl, c, rec, self.walk),
            particle_contacts.mirrored_forces(st, c) if c.lower_side else None,
            mesh_contacts.forces(m, st, ctl, c, rec),
        )

    # ------------------------------------------------------------------ step
    def _step(self, forces: _ContactForces | None = None):
        """One velocity-Verlet step; `forces`: the launches of a recorded step's evaluation."""
        self._advance_clock()  # time, prescribed mesh motion, mesh pose
        self._kick_and_drift()  # v += a dt/2, w += alpha dt/2, x += v dt
        _launch(self._insert)  # parked particles due at this step become active (and ask for a rebuild)
        self._rebuild_if_moved()  # Verlet list and mesh candidates, when something moved skin/2
        self._contact_forces(forces)  # particle-particle, particle-wall, particle-mesh
        self._kick()  # v += a dt/2, w += alpha dt/2 with the new forces

    def _block(self, steps: int):
        """`steps` steps, bitwise the same as `_step` repeated: inside the block, the second
        half kick of one step and the first of the next run as one kernel (after the next
        step's clock and mesh pose, which it does not read)."""
        self._advance_clock()
        self._kick_and_drift()
        for k in range(steps):
            _launch(self._insert)
            self._rebuild_if_moved()
            self._contact_forces()
            if k < steps - 1:
                self._advance_clock()
                self._kick_kick_and_drift()
        self._kick()

    def _advance_clock(self):
        _launch(self._clock)
        self._advance_mesh_pose()

    def _advance_mesh_pose(self):
        """World vertex positions from the mesh angles and offsets."""
        _launch(self._vertices)

    def _kick_and_drift(self):
        _launch(self._begin)

    def _kick(self):
        _launch(self._end)

    def _kick_kick_and_drift(self):
        _launch(self._end_begin)

    def _rebuild_if_moved(self):
        wp.capture_if(self._rebuild_flag, on_true=self.search.rebuild)

    def _contact_forces(self, forces: _ContactForces | None = None):
        """The contact forces, from `forces` eagerly when given. Otherwise on CUDA (config.mesh_stream)
        the mesh kernel runs on a second stream beside the particle kernel (a fork and join
        inside the graph): it works on the few beads near the stirrer, each walking its
        candidate triangles, so on its own it leaves the GPU mostly idle. It is launched first,
        so that its long threads start before the particle kernel fills the multiprocessors."""
        side = self._mesh_stream
        if forces is not None or side is None:
            _evaluate(forces or self._forces)
            return
        main = wp.get_stream(self.device)
        side.wait_stream(main)
        for launch in self._forces.mesh:
            launch.launch(stream=side)
        _evaluate(self._forces, mesh=False)
        main.wait_stream(side)

    def _initial_forces(self):
        self.control.dt.fill_(0.0)  # springs do not advance during the set-up evaluation
        _evaluate(self._forces)
        _launch(self._apply_mesh)  # in a step integrate_end adds them
        self.control.dt.fill_(self.control.dt_host)

    @property
    def captures_graphs(self) -> bool:
        """Whether `run` replays blocks of check_every steps as one captured CUDA graph (CUDA with
        config.use_graph): a shorter remainder runs eagerly, and the first whole block captures."""
        return self.device.is_cuda and self.config.use_graph

    def run(self, steps: int):
        """Advance `steps` time steps, checking the device error flags every `check_every`."""
        steps = int(steps)
        block = self.config.check_every
        done = 0
        while done < steps:
            k = min(block, steps - done)
            if self.captures_graphs and k == block:
                if self._graph is None:
                    self.search.warm_sort()
                    with wp.ScopedCapture(device=self.device) as cap:
                        self._block(block)
                    self._graph = cap.graph
                wp.capture_launch(self._graph)
            else:
                self._block(k)
            done += k
            self.particle_steps_run += self.model.particle_count * k
            self.check()

    def record_step(self) -> dict:
        """Advance one step (eagerly) and return its contact list, in persistent ids:
        kind (`kernels.types.ContactKind`: 0 particle, 1 wall, 2 mesh), id_i, id_j (particle
        id, wall or mesh index), force on id_i from id_j [N], branch vector towards the centre
        of id_i [m]. The step is bitwise the same as an unrecorded one."""
        if self._rec_on is None:
            cap = self.config.max_recorded_contacts or 8 * self.model.particle_count + 1024
            self._rec_on = contact_record(cap, True, self.device)
            self._recorded_forces = self._contact_force_launches(self._rec_on)
        self._rec_on.count.zero_()
        self._step(self._recorded_forces)
        self.particle_steps_run += self.model.particle_count
        self.check()
        r = self._rec_on
        k = min(int(r.count.numpy()[0]), r.kind.shape[0])
        return {
            "kind": r.kind.numpy()[:k].copy(),
            "id_i": r.id_i.numpy()[:k].copy(),
            "id_j": r.id_j.numpy()[:k].copy(),
            "force": r.force.numpy()[:k].astype(np.float64),
            "branch": r.branch.numpy()[:k].copy(),
        }

    def diagnostics(self) -> dict:
        """Kinetic energy [J], angular momentum about the origin [kg m^2/s] and the numbers of
        particle-particle, wall and mesh contacts, reduced on the device (one small read)."""
        self.diag_ke.zero_()
        self.diag_l.zero_()
        self.diag_contacts.zero_()
        _launch(self._diagnostics)
        c = self.diag_contacts.numpy()
        return {
            "kinetic_energy": float(self.diag_ke.numpy()[0]),
            "angular_momentum": self.diag_l.numpy()[0].copy(),
            "contacts_particle": int(c[0]),
            "contacts_wall": int(c[1]),
            "contacts_mesh": int(c[2]),
        }

    @property
    def insertion(self) -> InsertionSchedule | None:
        """The insertion schedule this simulation activates (None: none, or ended)."""
        return self._insertion.schedule if self._insert is not None else None

    def end_insertion(self):
        """Stop launching the activation once every scheduled particle is active (the step
        loses that launch; re-captures). Refused while particles are still parked."""
        left = self.parked_count()
        if left:
            raise ConfigError([f"end_insertion: {left} particles are still parked; run past their insertion steps first"])
        self._insert = None
        self._graph = None

    def check(self):
        """Raise SimulationError if any device stop flag is set (one small device read)."""
        flags = self.state.flags.numpy()
        if np.any(flags[1:]):
            rec = self._rec_on.kind.shape[0] if self._rec_on is not None else None
            raise SimulationError(
                self.config.stop_messages(flags, max_near_mesh_particles=self.contacts.near_capacity, max_recorded_contacts=rec),
                step=self.step_count,
            )

    def _sum_wall_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """The walls' forces [N] and torques [N m] of the last evaluation, summed now from the
        per-bead wall forces (kept out of the step, where its atomics would cost)."""
        self.wall_force.zero_()
        self.wall_torque.zero_()
        _launch(self._wall_sums)
        return self.wall_force.numpy().copy(), self.wall_torque.numpy().copy()

    # ------------------------------------------------------------------ runtime parameters
    def set_mesh_stream(self, on: bool):
        """Mesh contacts on a second CUDA stream beside the particle contacts, or after them
        (SimulationConfig.mesh_stream; no effect on the CPU or without a mesh). Re-captures."""
        self._mesh_stream = wp.Stream(self.device) if (on and self.device.is_cuda and self._forces.mesh is not None) else None
        self._graph = None

    # ------------------------------------------------------------------ saved states (snapshot.py)
    def get_state(self) -> dict:
        """The complete dynamic state as numpy arrays in persistent-id order, contact history
        included (`snapshot.get_state`); `load_state` restores it, on this or another device."""
        return snapshot.get_state(self)

    def load_state(self, d: dict):
        """Restore a state from `get_state` (same model: same particles, walls and meshes)."""
        snapshot.load_state(self, d)

    def exact_state(self) -> dict:
        """A bit-exact copy of the simulation in its storage order (numpy arrays by name): restoring
        it with `restore_exact_state` on the same device continues bitwise as if never stopped."""
        return snapshot.exact_state(self)

    def restore_exact_state(self, d: dict):
        snapshot.restore_exact_state(self, d)


def _launch(launch):
    """Replay a recorded launch (None: an empty one, nothing to do)."""
    if launch is not None:
        launch.launch()


def _evaluate(forces: _ContactForces, mesh: bool = True):
    """The contact forces: the particle walk (with the lower-id walk's second kernel), then the mesh."""
    forces.particles.launch()
    _launch(forces.mirrored)
    if mesh:
        for launch in forces.mesh or ():
            launch.launch()


__all__ = ["Simulation", "SimulationConfig", "State", "Control", "Contacts", "subset_state"]
