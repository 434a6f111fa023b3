"""The experiment's hardware: container, stirrer and materials, bead insertion, and the
simulations built from them for each stage.

The lattice pour inserts beads between simulations (a new `Simulation` with the added beads,
the state and contact history carried over by persistent id); the rain fill
(warpdem.stirring.rain) builds a simulation with its beads parked until their step.
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from warpdem.engine import STANDARD_GRAVITY, ModelBuilder, Simulation, SimulationConfig, capped_cylinder, load_mesh
from warpdem.engine.mesh import segment_distance
from warpdem.stirring.config import Scenario
from warpdem.stirring.mesh_checks import clear_of_mesh

FILL_STAGES = ("pour_below", "place_cylinder", "pour_above", "settle")
POUR_STAGES = ("pour_below", "place_cylinder", "pour_above")


class Apparatus:
    """The container (wall 0 the floor, wall 1 the side wall), the stirrer (mesh 0) and the
    material table of a scenario; `build` makes the simulation of a stage."""

    def __init__(self, scenario: Scenario, device, check_every: int):
        self.scn = scenario
        self.cfg = scenario.config
        self.der = scenario.derived
        self.device = device
        self.check_every = check_every
        self.d = self.cfg.beads.d
        self.radius = 0.5 * self.d
        self.mats, self.bead, self.wall, self.cyl, self.floor = scenario.materials()
        self.stirrer = self._stirrer_mesh()

    def _stirrer_mesh(self):
        st = self.cfg.stirrer
        z = self.der.axis_height
        if st.stl:
            m = load_mesh(os.path.join(self.scn.base_dir, st.stl), scale=st.stl_scale, name="stirrer")
            return m.transformed(translation=(0.0, 0.0, z))
        return capped_cylinder(
            0.5 * st.diameter, st.length, st.facets, st.segments, center=(0, 0, z), axis=(1, 0, 0), name="stirrer"
        )

    # ------------------------------------------------------------------ what each stage runs with
    def softness(self, stage: str) -> float:
        """Factor on every Young's modulus in `stage` (fill.E_during_fill / beads.E while filling)."""
        return self.der.fill_stiffness_factor if stage in FILL_STAGES else 1.0

    def dt(self, stage: str) -> float:
        return self.der.dt_fill if stage in FILL_STAGES else self.der.dt

    def pour_friction(self, stage: str) -> bool:
        """Whether bead-bead friction is fill.mu_during_pour in `stage` (stages 1-3). With a soft
        fill, friction is back for the soft settle and the gravity ramp too: a frictionless bed
        never comes to rest."""
        return self.cfg.fill.mu_during_pour is not None and stage in POUR_STAGES

    def fill_wall_friction(self, stage: str) -> bool:
        """Whether the side wall's friction is fill.side_wall_mu_during_fill in `stage` (pouring,
        settling, stiffening; settle_wall, the stage after them, sets walls.mu)."""
        return self.cfg.fill.side_wall_mu_during_fill is not None and stage in FILL_STAGES + ("stiffen",)

    def scale_materials(self, factor: float, sim: Simulation | None = None) -> None:
        """Set beads, walls and cylinder to their scenario E times `factor` (rigid stays rigid),
        in the host table and, with `sim`, in its device tables."""
        c = self.cfg
        for k, mat in ((self.bead, c.beads), (self.wall, c.walls), (self.floor, c.walls), (self.cyl, c.cylinder)):
            E = mat.E * factor
            if sim is not None:
                sim.set_material(k, E=E)
            else:
                self.mats.replace(k, dataclasses.replace(self.mats.materials[k], E=E))

    def build(self, positions, stage: str, with_mesh: bool, domain, restoring: bool = False, insertion=None) -> Simulation:
        """The simulation of `stage`: container, stirrer (with_mesh), beads at `positions`, the
        stage's moduli, time step and fill frictions; `restoring` skips the initial overlap check
        (a checkpoint's state is loaded next); `insertion`: the beads parked until their step
        (an engine InsertionSchedule, the rain fill)."""
        b = ModelBuilder(self.mats, gravity=(0.0, 0.0, -STANDARD_GRAVITY))
        b.add_plane((0, 0, 0), (0, 0, 1), self.floor)
        b.add_cylinder_wall((0, 0, 0), (0, 0, 1), self.der.container_radius, self.wall, inside=True)
        if with_mesh:
            b.add_mesh(self.stirrer, self.cyl, pivot=(0, 0, self.der.axis_height), axis=(0, 0, 1), omega=0.0)
        b.add_particles(positions, self.radius, self.bead)
        eng = self.cfg.engine
        cfg = SimulationConfig(
            skin=eng.skin or 0.2 * self.d,
            max_neighbors=eng.max_neighbors,
            max_mesh_candidates=eng.max_mesh_candidates,
            max_mesh_contacts=eng.max_mesh_contacts,
            max_overlap_fraction=eng.max_overlap_fraction,
            domain=domain,
            check_every=self.check_every,
        )
        self.scale_materials(self.softness(stage))
        sim = Simulation(b.finalize(self.device), dt=self.dt(stage), config=cfg, check_initial=not restoring, insertion=insertion)
        if self.pour_friction(stage):
            sim.set_pair(self.bead, self.bead, mu=self.cfg.fill.mu_during_pour)
        if self.fill_wall_friction(stage):
            sim.set_pair(self.bead, self.wall, mu=self.cfg.fill.side_wall_mu_during_fill)
        return sim

    # ------------------------------------------------------------------ geometry
    def domain(self, top: float):
        """The simulation box: the container and 10 d above the highest of `top` and its height."""
        R = self.der.container_radius
        zmax = max(top, self.cfg.container.height) + 10 * self.d
        return ((-R - self.d, -R - self.d, -self.d), (R + self.d, R + self.d, zmax))

    def stirrer_clear(self, x: np.ndarray, gap: float) -> np.ndarray:
        """Mask of the centres `x` [m] outside the stirrer and farther than `gap` [m] from its surface."""
        st = self.cfg.stirrer
        if st.stl:
            return clear_of_mesh(x, self.stirrer.vertices, self.stirrer.triangles, gap)
        za = self.der.axis_height
        a, b = np.array([-st.length / 2, 0, za]), np.array([st.length / 2, 0, za])
        return segment_distance(x, a, b) > 0.5 * st.diameter + gap

    def stiffen_time(self) -> float:
        """Default gravity-ramp duration [s]: 10 times the time a sound wave takes to cross the
        bed, c = d sqrt(k_n / m) with the Hertz stiffness k_n of a contact carrying the bottom
        pressure rho g phi H over d^2 (an order-of-magnitude estimate)."""
        b = self.cfg.beads
        H = self.cfg.container.height
        F = b.density * STANDARD_GRAVITY * self.cfg.fill.packing_fraction * H * self.d**2
        y_eff = b.E / (2 * (1 - b.nu**2))
        r_eff = 0.25 * self.d
        delta = (3 * F / (4 * y_eff * math.sqrt(r_eff))) ** (2 / 3)
        k_n = 2 * y_eff * math.sqrt(r_eff * delta)
        c = self.d * math.sqrt(k_n / self.der.bead_mass)
        return 10 * H / c

    def lattice(self, rng: np.random.Generator, count: int, z0: float, with_mesh: bool) -> np.ndarray:
        """`count` bead centres on a jittered square lattice, layer by layer from z0 upwards,
        inside the container and (with_mesh) clear of the stirrer, without overlaps
        (spacing - 2 jitter >= 1.01 d)."""
        f = self.cfg.fill
        s = f.lattice_spacing * self.d
        jit = f.jitter * self.d
        R = self.der.container_radius - self.radius - jit - 0.01 * self.d
        n = int(2 * R / s) + 1
        g = (np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2) - 0.5 * (n - 1)) * s
        g = g[np.hypot(g[:, 0], g[:, 1]) <= R]
        za = self.der.axis_height
        # the layers the stirrer can reach: its farthest vertex from the pivot bounds them for any
        # mesh, one larger than stirrer.length x stirrer.diameter included
        far = float(np.max(np.linalg.norm(self.stirrer.vertices - np.array([0.0, 0.0, za]), axis=1)))
        reach = far + self.radius + jit + 0.05 * self.d
        out = []
        z = z0
        total = 0
        while total < count:
            layer = np.column_stack([g, np.full(len(g), z)])
            if with_mesh and abs(z - za) < reach:
                layer = layer[self.stirrer_clear(layer, self.radius + jit + 0.05 * self.d)]
            layer = layer + np.column_stack([rng.uniform(-jit, jit, (len(layer), 3))])
            out.append(layer[: count - total])
            total += len(out[-1])
            z += s
        return np.vstack(out) if out else np.zeros((0, 3))
