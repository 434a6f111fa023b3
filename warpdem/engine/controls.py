"""The runtime parameters of a simulation, changed between or during runs: the time step,
material and pair properties, gravity, mesh motion and external forces. Each setter writes the
Control's (or State's) device arrays in place, so a captured graph sees the change."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from warpdem.errors import ConfigError


class RuntimeParameters:
    """The setters of `Simulation` (it provides model, state and control)."""

    @property
    def dt(self) -> wp.array:
        """The time step [s]: the control's one-element device array (`set_dt` changes it)."""
        return self.control.dt

    def set_dt(self, dt: float):
        """Change the time step [s]; takes effect at the next step (also inside a captured graph)."""
        self.control.set_dt(dt)

    def set_pair(self, a, b, e: float | None = None, mu: float | None = None):
        """Change the restitution and/or friction of a material pair during a run (validated
        like MaterialTable.set_pair); the device tables are rewritten, graphs see the change."""
        mats = self.control.materials
        e0, mu0 = mats.pair(a, b)
        mats.set_pair(a, b, e=e0 if e is None else e, mu=mu0 if mu is None else mu)
        self.control.update_pairs()

    def set_material(self, index, E: float | None = None, nu: float | None = None):
        """Change a material's Young's modulus E [Pa] and/or Poisson ratio nu [-] during a run
        (contact history is kept: springs are displacements [m]). The time step is not changed:
        stiffening beads may need a smaller dt (`set_dt`, see materials.rayleigh_time)."""
        mats = self.control.materials
        k = mats.index(index)
        old = mats.materials[k]
        if old.density is not None and E == math.inf:
            raise ConfigError([f"material '{old.name}' E = inf: only walls and meshes can be rigid"])
        mats.replace(k, dataclasses.replace(old, E=old.E if E is None else float(E), nu=old.nu if nu is None else float(nu)))
        self.control.update_pairs()

    def set_gravity(self, g):
        """Set the gravitational acceleration vector [m/s2]; takes effect at the next step."""
        self.control.set_gravity(g)

    @property
    def gravity(self) -> np.ndarray:
        """The gravitational acceleration vector [m/s2]."""
        return self.control.gravity.numpy()[0].astype(np.float64)

    def set_mesh_motion(self, mesh: int, omega: float | None = None, velocity=None):
        """Set a mesh's angular velocity [rad/s] about its axis and/or its velocity [m/s]."""
        self.control.set_mesh_motion(mesh, omega, velocity)

    def set_external_forces(self, f):
        """Constant external forces [N], (N, 3) in persistent-id order (or (3,) for all)."""
        n = self.model.particle_count
        f = np.broadcast_to(np.asarray(f, dtype=np.float64), (n, 3))
        self.state.particle_f_ext.assign(f[self.state.particle_id.numpy()].astype(np.float32))
