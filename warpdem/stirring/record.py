"""What a stirring run records: the time series (in memory and appended to the output file),
the snapshots, the header and the drag summary, in the layout of warpdem.io.output."""

from __future__ import annotations

import math
import os

import numpy as np
import warp as wp

from warpdem import __version__
from warpdem.engine import Simulation
from warpdem.io.output import TIMESERIES, Output
from warpdem.io.provenance import provenance
from warpdem.io.vtk import write_mesh_vtp, write_particles_vtp
from warpdem.stirring import measure
from warpdem.stirring.config import Scenario
from warpdem.stirring.protocol import ROW_STAGE


class Record:
    """The rows of the time series (`rows[column]`, one list each) and the output file."""

    def __init__(self, scenario: Scenario, output: str):
        self.scn = scenario
        self.cfg = scenario.config
        self.der = scenario.derived
        self.output = output
        self.out = Output(output)
        self.rows = {k: [] for k in TIMESERIES}

    def header(self, device: str) -> dict:
        """A new output file with the resolved scenario, the versions, the source
        (warpdem.io.provenance, returned) and the device."""
        source = provenance()
        self.out.create(
            {
                "scenario": self.scn.to_text(),
                "warpdem_version": __version__,
                "warp_version": wp.__version__,
                **source,
                "device": device,
                "dt": self.der.dt,
                "drag_dimensionless_rho": "grain density rho_g: F / (rho_g g L^2 D); *_bulk use the bulk density phi rho_g",
            }
        )
        return source

    def flush(self, summary: dict, stage: str, status: str | None = None) -> None:
        """The rows so far, the summary and the stage (and `status`) to the output."""
        self.out.write(self.rows, dict(summary, stage=stage), status=status)

    def row(self, sim: Simulation, stage_index: int, with_mesh: bool, turns: float) -> dict:
        """Append one row of the current step; `turns`: the stirrer's angle [turn] (0 before the rotation)."""
        dg = sim.diagnostics()
        f, tq = sim.mesh_force_torque(0) if with_mesh else (np.zeros(3), np.zeros(3))
        wf, wt = sim.wall_forces_and_torques()
        torque = -float(tq[2]) * math.copysign(1.0, self.der.omega)  # resisting the rotation: positive
        vals = {
            "step": sim.step_count,
            "stage": stage_index,
            "time": sim.time,
            "turns": turns,
            "torque_z": torque,
            "drag_force": 4 * torque / self.cfg.stirrer.length,
            "force_x": float(f[0]),
            "force_y": float(f[1]),
            "force_z": float(f[2]),
            "kinetic_energy": dg["kinetic_energy"],
            "contacts": dg["contacts_particle"] + dg["contacts_wall"] + dg["contacts_mesh"],
            "contacts_particle": dg["contacts_particle"],
            "contacts_wall": dg["contacts_wall"],
            "contacts_mesh": dg["contacts_mesh"],
            "floor_load": -float(wf[0, 2]),
            "wall_load": -float(wf[1, 2]),
            "wall_torque_z": float(wt[:, 2].sum()),
            "angular_momentum_z": float(dg["angular_momentum"][2]),
        }
        for k in TIMESERIES:
            self.rows[k].append(vals[k])
        return vals

    def snapshot(self, sim: Simulation, index: int, contacts: dict, angle: float, triangles: np.ndarray | None) -> None:
        """snapshots/<index> of the current step (and the VTK files with output.vtk); `angle`:
        the stirrer's [rad]; `triangles`: the stirrer's, None before it is placed."""
        x, v, w = sim.positions(), sim.velocities(), sim.angular_velocities()
        attrs = {"time": sim.time, "step": sim.step_count, "turns": angle / (2 * math.pi), "mesh_angle": angle}
        arrays = {
            "positions": x,
            "velocities": v.astype(np.float32),
            "angular_velocities": w.astype(np.float32),
            "radius": sim.model.particle_radius_host.astype(np.float32),
        }
        if triangles is not None:
            arrays.update(stirrer_vertices=sim.mesh_vertices(0), stirrer_triangles=triangles)
        self.out.write_snapshot(index, attrs, arrays, contacts)
        if self.cfg.output.vtk:
            folder = os.path.splitext(self.output)[0] + "_vtk"
            os.makedirs(folder, exist_ok=True)
            r = sim.model.particle_radius_host
            write_particles_vtp(
                os.path.join(folder, f"particles_{index:05d}.vtp"), x, r, velocity=v, angular_velocity=w, ids=np.arange(len(x))
            )
            if triangles is not None:
                write_mesh_vtp(os.path.join(folder, f"stirrer_{index:05d}.vtp"), sim.mesh_vertices(0), triangles)

    def drag_summary(self, summary: dict) -> dict:
        """measure.drag_summary of the rotation rows, the bulk values with the bed's packing
        fraction (bulk, else global)."""
        rot = np.asarray(self.rows["stage"]) == ROW_STAGE["rotate"]
        t, drag = np.asarray(self.rows["turns"])[rot], np.asarray(self.rows["drag_force"])[rot]
        phi = summary.get("packing_fraction", float("nan"))
        if not math.isfinite(phi):
            phi = summary.get("packing_fraction_global", float("nan"))
        return measure.drag_summary(t, drag, self.cfg.stirrer.turns, self.der.stationary_turns, self.der.drag_scale_grain, phi)
