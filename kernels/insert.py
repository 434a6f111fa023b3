"""Insertion during a run: parked beads (allocated from the start, fixed, outside the cell grid)
become active at their scheduled step, with their scheduled velocity.

A parked bead has `parked[i] = 1`, inverse mass and inertia 0 (the integrator leaves it where
it is), and the sentinel cell key past the grid's last cell (`neighbors.compute_cell_keys`),
so the sort puts it last and no neighbour search visits it; it has no neighbours of its own.
It sits at its insertion position, which the caller keeps clear of walls and meshes, so it
touches nothing. Activation restores the model's inverse mass and inertia and asks for a
rebuild: the bead enters the grid and the lists at once, in the same step.
"""

import warp as wp

from .types import Flag, record, vec_v

wp.set_module_options({"enable_backward": False})


@wp.kernel
def activate_due(
    # model (persistent-id order)
    model_inv_mass: wp.array(dtype=float),
    model_inv_inertia: wp.array(dtype=float),
    # schedule (persistent-id order)
    insert_step: wp.array(dtype=wp.int64),
    insert_v: wp.array(dtype=wp.vec3d),
    # state in
    step: wp.array(dtype=wp.int64),
    particle_id: wp.array(dtype=wp.int32),
    # state out
    parked: wp.array(dtype=wp.int32),
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
    inv_mass: wp.array(dtype=float),
    inv_inertia: wp.array(dtype=float),
    flags: wp.array(dtype=wp.int32),
):
    """Parked beads whose insertion step has come: active, with the scheduled velocity [m/s],
    no spin, the model's inverse mass [1/kg] and inertia [1/(kg m^2)]; sets Flag.REBUILD."""
    i = wp.tid()
    if parked[i] == 0:
        return
    pid = particle_id[i]
    if step[0] < insert_step[pid]:
        return
    parked[i] = 0
    v[i] = vec_v(insert_v[pid])
    w[i] = vec_v(0.0, 0.0, 0.0)
    inv_mass[i] = model_inv_mass[pid]
    inv_inertia[i] = model_inv_inertia[pid]
    flags[Flag.REBUILD] = 1


# ----------------------------------------------------------------------------------------
# launch wrapper: returns the recorded wp.Launch (None when there is nothing to launch).
# `schedule` holds the device arrays insert_step (int64) and insert_v (vec3d), by persistent id.
# ----------------------------------------------------------------------------------------


def activate(model, state, schedule):
    st = state
    return record(
        activate_due,
        st.particle_count,
        [
            model.particle_inv_mass,
            model.particle_inv_inertia,
            schedule.insert_step,
            schedule.insert_v,
            st.step,
            st.particle_id,
            st.particle_parked,
            st.particle_v,
            st.particle_w,
            st.particle_inv_mass,
            st.particle_inv_inertia,
            st.flags,
        ],
        st.device,
    )
