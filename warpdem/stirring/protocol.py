"""The stages of the stirring experiment (Guillard et al. 2015), one class each.

  1 pour_below      beads inserted on a loose jittered lattice fall and settle up to the
                    level of the cylinder bottom (fill.method: rain: they rain in during the
                    run from a slab above the container, warpdem.stirring.rain)
  2 place_cylinder  the stirrer mesh is added at rest; beads that would overlap it are removed
  3 pour_above      the remaining beads are inserted above and fall around the cylinder (or rain)
  4 settle          until the mean kinetic energy per bead falls below settle.ke_per_bead;
                    then the free surface and packing fraction are measured
    stiffen         (fill.E_during_fill only) back to beads.E under raised gravity, then g
    settle_wall     (fill.side_wall_mu_during_fill only) the side wall gets walls.mu, settle again
  5 rotate          the stirrer turns about the vertical axis; drag F = 4 M / L, time series,
                    snapshots with the contact list

A stage's `run(runner)` sets the stage up once (bead insertion, a new simulation, a change of
material or gravity), marks it entered with a checkpoint (`runner.enter()`), then steps; a run
resumed inside a stage skips the set-up and continues the stepping.
"""

from __future__ import annotations

import math

import numpy as np

from warpdem.engine import STANDARD_GRAVITY, subset_state
from warpdem.stirring import measure, rain
from warpdem.stirring.progress import Throughput


class Stage:
    """One stage: `name` (the stage key in checkpoints), `row` (the time series' stage column);
    `run(r)` takes the warpdem.stirring.runner.Runner and works through its public methods."""

    name = ""
    row = 0

    def run(self, r) -> None:
        raise NotImplementedError


class PourBelow(Stage):
    name, row = "pour_below", 0

    def run(self, r):
        if r.cfg.fill.method == "rain":
            return rain.pour_below(r, self)
        if not r.meta["entered"]:
            x = r.lattice(r.der.beads_below_cylinder, r.app.radius + r.cfg.fill.jitter * r.d + 0.01 * r.d)
            top = float(x[:, 2].max())
            r.make_sim(x, False, r.app.domain(top))
            r.summary["pour_below_top"] = top
            r.log.info(f"[1 pour_below] {len(x)} beads from a {top:.4g} m high lattice")
            r.enter()
        fall = math.sqrt(2 * r.summary["pour_below_top"] / STANDARD_GRAVITY)
        r.settle_until(self.row, 1.2 * fall, "1 pour_below")


class PlaceCylinder(Stage):
    name, row = "place_cylinder", 1

    def run(self, r):
        if r.cfg.fill.method == "rain":
            removed = rain.place_cylinder(r)
        else:
            st = r.sim.get_state()
            x = st["particle_x"]
            keep = np.nonzero(r.app.stirrer_clear(x, r.app.radius + 0.01 * r.d))[0]
            removed = len(x) - len(keep)
            r.make_sim(x[keep], True, r.domain)
            r.sim.load_state(subset_state(st, keep))
        r.summary["beads_removed_at_placement"] = removed
        r.log.info(
            f"[2 place_cylinder] stirrer placed ({len(r.app.stirrer.triangles)} triangles); {removed} beads in its way removed"
        )


class PourAbove(Stage):
    name, row = "pour_above", 2

    def run(self, r):
        if r.cfg.fill.method == "rain":
            return rain.pour_above(r, self)
        if not r.meta["entered"]:
            st = r.sim.get_state()
            x = st["particle_x"]
            top = float(x[:, 2].max())
            new = r.lattice(r.der.bead_count - len(x), top + r.cfg.fill.lattice_spacing * r.d)
            allx = np.vstack([x, new])
            r.make_sim(allx, True, r.app.domain(float(allx[:, 2].max())))
            r.sim.load_state(st)
            fall = math.sqrt(2 * (float(new[:, 2].max()) - top + r.d) / STANDARD_GRAVITY) if len(new) else 0.0
            r.summary["pour_above_steps"] = int(round(1.2 * fall / r.stage_dt() / r.every)) * r.every
            r.log.info(f"[3 pour_above] {len(new)} beads from up to {float(allx[:, 2].max()):.4g} m")
            r.enter()
        done = r.sim.step_count - r.meta["stage_step0"]
        r.advance(r.summary["pour_above_steps"] - done, self.row)


class Settle(Stage):
    name, row = "settle", 3

    def run(self, r):
        if not r.meta["entered"]:
            if not r.app.pour_friction(self.name):
                r.sim.set_pair(r.app.bead, r.app.bead, mu=r.cfg.beads.mu)  # friction back after the pour
            r.enter()
        settled = r.settle_until(self.row, 0.0, "4 settle")
        summ = r.summary
        summ.update(r.measure_bed(), settled=bool(settled), depth_requested=r.cfg.stirrer.depth)
        bulk = measure.packing_fraction_text(summ["packing_fraction"])
        r.log.info(
            f"[4 settle] free surface at {summ['free_surface_height']:.4g} m, packing fraction {bulk}, "
            f"{summ['packing_fraction_global']:.3f} (global), axis depth h = {summ['depth']:.4g} m "
            f"(requested {r.cfg.stirrer.depth:g}), h/L = {summ['depth_over_L']:.2f}"
        )


class Stiffen(Stage):
    """Soft fill -> target stiffness. Scaling every modulus and gravity by the same factor
    leaves a static packing in equilibrium (Hertz forces, the tangential springs' forces and
    the Coulomb limit are all linear in E at fixed overlaps and spring lengths), so E is
    restored with gravity raised by E / E_during_fill, and gravity is then lowered
    geometrically to g over fill.stiffen_time, slowly enough for the bed to follow."""

    name, row = "stiffen", 3

    def run(self, r):
        soft = r.der.fill_stiffness_factor
        if soft == 1.0:
            return
        sim, summ, g0 = r.sim, r.summary, STANDARD_GRAVITY
        if not r.meta["entered"]:
            r.app.scale_materials(1.0, sim)
            sim.set_dt(r.der.dt)
            sim.set_gravity((0.0, 0.0, -g0 / soft))
            ramp = r.cfg.fill.stiffen_time or r.app.stiffen_time()
            summ["stiffen_steps"] = max(1, int(math.ceil(ramp / r.der.dt / r.every))) * r.every
            r.log.info(
                f"[5 stiffen] E x {1 / soft:.4g}, gravity {g0 / soft:.4g} -> {g0} m/s2 over {summ['stiffen_steps']} steps "
                f"({summ['stiffen_steps'] * r.der.dt:.3g} s), dt {r.der.dt_fill:.3g} -> {r.der.dt:.3g} s"
            )
            r.enter()
        n_ramp = summ["stiffen_steps"]
        while (done := sim.step_count - r.meta["stage_step0"]) < n_ramp:
            s_next = min(done + r.every, n_ramp)
            sim.set_gravity((0.0, 0.0, -g0 * soft ** (-(1.0 - s_next / n_ramp))))
            r.advance(s_next - done, self.row)
        sim.set_gravity((0.0, 0.0, -g0))
        settled = r.settle_until(self.row, 0.0, "5 stiffen")
        summ.update(
            settled=bool(settled),
            free_surface_height_soft=summ["free_surface_height"],
            packing_fraction_soft=summ["packing_fraction"],
        )
        summ.update(r.measure_bed())
        r.log.info(
            f"[5 stiffen] free surface {summ['free_surface_height_soft']:.5g} -> {summ['free_surface_height']:.5g} m, packing "
            f"fraction {summ['packing_fraction_soft']:.4f} -> {summ['packing_fraction']:.4f}, h/L = {summ['depth_over_L']:.3f}"
        )


class SettleWall(Stage):
    """With fill.side_wall_mu_during_fill: the side wall gets walls.mu and the bed settles
    again. The friction starts from unstretched springs on a bed that is nearly at rest, so
    what the side wall carries afterwards comes from the last of the settling, not from the
    pour's rebound."""

    name, row = "settle_wall", 3

    def run(self, r):
        fill_mu = r.cfg.fill.side_wall_mu_during_fill
        if fill_mu is None:
            return
        if not r.meta["entered"]:
            r.log.info(f"[4 settle] side-wall friction {fill_mu:g} -> {r.cfg.walls.mu:g} (walls.mu); " + load_shares(r))
            r.sim.set_pair(r.app.bead, r.app.wall, mu=r.cfg.walls.mu)
            r.summary["side_wall_friction_from_step"] = r.sim.step_count
            r.enter()
        settled = r.settle_until(self.row, 0.0, "4 settle, side-wall friction on")
        r.summary.update(settled_with_side_wall_friction=bool(settled))
        r.summary.update(r.measure_bed())
        r.log.info(f"[4 settle] with side-wall friction: h/L = {r.summary['depth_over_L']:.3f}; " + load_shares(r))


def load_shares(r) -> str:
    """The vertical loads of the floor, side wall and stirrer over the beads' weight, last step."""
    sim = r.sim
    wf = sim.wall_forces()
    fm = sim.mesh_force_torque(0)[0] if r.with_mesh else np.zeros(3)
    weight = sim.model.particle_count * r.der.bead_mass * STANDARD_GRAVITY
    return (
        f"the floor carries {-wf[0, 2] / weight:.3f} W, the side wall {-wf[1, 2] / weight:.3f} W, "
        f"the stirrer {-fm[2] / weight:.3f} W"
    )


class Rotate(Stage):
    name, row = "rotate", 4

    def run(self, r):
        sim, der, meta = r.sim, r.der, r.meta
        turns = r.cfg.stirrer.turns
        if meta["t_rot0"] is None:
            sim.set_mesh_motion(0, omega=der.omega)
            meta["t_rot0"] = sim.time
            meta["next_snapshot_turn"] = 0.0
        total_steps = der.rotation_steps
        step_in_stage = int(round((sim.time - meta["t_rot0"]) / der.dt))
        snap = r.cfg.output.snapshot_every_turns
        speed = Throughput(sim)
        while step_in_stage < total_steps:
            k = min(r.every, total_steps - step_in_stage)
            if snap > 0 and r.mesh_turns() + 1e-9 >= meta["next_snapshot_turn"]:
                r.snapshot(sim.record_step())
                meta["next_snapshot_turn"] += snap
                k -= 1
            if k > 0:
                sim.run(k)
            step_in_stage = int(round((sim.time - meta["t_rot0"]) / der.dt))
            if sim.step_count % r.every == 0:
                row = r.row(self.row)
                rate = speed.rate()
                eta = speed.eta(total_steps - step_in_stage, rate)
                r.progress.update(
                    "5 rotate",
                    f"{row['turns']:.3f}/{turns:g} turns, t = {sim.time:.4f} s, drag {row['drag_force']:.4g} N, "
                    f"{speed.text(rate)}, ETA {eta:.0f} s",
                    done=step_in_stage,
                    total=total_steps,
                )
            r.maybe_checkpoint()
        r.progress.close()
        if snap > 0:
            r.snapshot(sim.record_step())
        r.summarise()


PROTOCOL: tuple[Stage, ...] = (PourBelow(), PlaceCylinder(), PourAbove(), Settle(), Stiffen(), SettleWall(), Rotate())
STAGES = [s.name for s in PROTOCOL] + ["done"]
ROW_STAGE = {s.name: s.row for s in PROTOCOL}
