"""Host views of a simulation: numpy copies in persistent-id order (row k = the particle with
id k), whatever the storage order of the device arrays."""

from __future__ import annotations

import numpy as np


class HostViews:
    """The read-only host side of `Simulation` (it provides model, state, contacts and
    `_sum_wall_forces`)."""

    @property
    def step_count(self) -> int:
        return int(self.state.step.numpy()[0])

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.state.time.numpy()[0])

    @property
    def rebuilds(self) -> int:
        """Neighbour-list builds so far (including the initial one)."""
        return int(self.contacts.rebuild_count.numpy()[0])

    def mesh_angle(self, mesh: int = 0) -> float:
        """The rotation angle [rad] of a mesh about its axis since t = 0."""
        return float(self.state.mesh_angle.numpy()[mesh])

    def _order(self) -> np.ndarray:
        """The storage slot of each persistent id."""
        return np.argsort(self.state.particle_id.numpy())

    def _by_id(self, arr) -> np.ndarray:
        return np.asarray(arr.numpy())[self._order()]

    def parked_count(self) -> int:
        """Particles still parked, waiting for their insertion step (one device read)."""
        return int(np.count_nonzero(self.state.particle_parked.numpy()))

    def parked(self) -> np.ndarray:
        """(N,) bool, row k = particle id k: still parked (not yet inserted)."""
        return self._by_id(self.state.particle_parked) != 0

    def positions(self) -> np.ndarray:
        """(N, 3) positions [m], float64, row k = particle with persistent id k."""
        return self._by_id(self.state.particle_x)

    def velocities(self) -> np.ndarray:
        return self._by_id(self.state.particle_v).astype(np.float64)

    def angular_velocities(self) -> np.ndarray:
        return self._by_id(self.state.particle_w).astype(np.float64)

    def forces(self) -> np.ndarray:
        """(N, 3) contact forces [N] at the last step (gravity and external forces excluded)."""
        return self._by_id(self.state.particle_f).astype(np.float64)

    def torques(self) -> np.ndarray:
        return self._by_id(self.state.particle_t).astype(np.float64)

    def mesh_force_torque(self, mesh: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Force [N] on the mesh and torque [N m] about its axis point (pivot + offset), last step."""
        return self.state.mesh_force.numpy()[mesh].copy(), self.state.mesh_torque.numpy()[mesh].copy()

    def wall_forces(self) -> np.ndarray:
        """(W, 3) force [N] on each analytic wall, last step."""
        return self._sum_wall_forces()[0]

    def wall_torques(self) -> np.ndarray:
        """(W, 3) torque [N m] about the world origin on each analytic wall, last step."""
        return self._sum_wall_forces()[1]

    def wall_forces_and_torques(self) -> tuple[np.ndarray, np.ndarray]:
        """`wall_forces()` and `wall_torques()` from one summation."""
        return self._sum_wall_forces()

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy [J] (float64 sum on the host)."""
        m = self.model.particle_mass_host
        r = self.model.particle_radius_host
        v = self.velocities()
        w = self.angular_velocities()
        return float(0.5 * np.sum(m * np.sum(v * v, axis=1)) + 0.5 * np.sum(0.4 * m * r * r * np.sum(w * w, axis=1)))

    def mesh_vertices(self, mesh: int = 0) -> np.ndarray:
        """Current world positions [m] of a mesh's vertices."""
        s = self.model.mesh_vertex_start.numpy()
        return self.state.vertex_world.numpy()[s[mesh] : s[mesh + 1]].copy()

    def neighbor_pairs(self) -> np.ndarray:
        """(P, 2) persistent-id pairs (i < j) in the current Verlet list (diagnostics)."""
        cnt = self.contacts.nbr_count.numpy()
        idx = self.contacts.nbr_index.numpy()
        pid = self.state.particle_id.numpy()
        out = []
        for i in range(len(cnt)):
            for s in range(cnt[i]):
                a, b = pid[i], pid[idx[s, i]]
                if a < b:
                    out.append((a, b))
        return np.array(sorted(out), dtype=np.int64).reshape(-1, 2)
