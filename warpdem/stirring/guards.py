"""Checks a run makes before it starts (the device, the output path, the memory the scenario
needs) and the scenario keys its engine errors name."""

from __future__ import annotations

import os

import warp as wp

from warpdem.engine.mesh import load_mesh
from warpdem.errors import ConfigError, SimulationError
from warpdem.stirring.config import Scenario

# engine settings named in SimulationError messages, and the scenario keys that set them
SCENARIO_NAMES = {
    "SimulationConfig.max_neighbors": "engine.max_neighbors",
    "SimulationConfig.max_mesh_candidates": "engine.max_mesh_candidates",
    "SimulationConfig.max_mesh_contacts": "engine.max_mesh_contacts",
    "lower skin)": "lower engine.skin)",
    "(try a smaller dt)": "(try a smaller time_step.dt, or time_step.rayleigh_fraction)",
    "enlarge SimulationConfig.domain": "try a smaller time_step.dt (the domain is the container)",
}
# device bytes per bead (state, model copies, sort and cell buffers, host views) besides the
# per-slot contact storage, and per stirrer triangle (the generator's ~300 B measured, the
# topology, the device's vertices, world copy and feature groups)
BYTES_PER_BEAD = 600
BYTES_PER_NEIGHBOR_SLOT = 40
BYTES_PER_MESH_CANDIDATE = 8
BYTES_PER_MESH_CONTACT = 40
BYTES_PER_TRIANGLE = 1000
MEMORY_SHARE = 0.8  # of the device's memory (the host's available memory for the CPU)


def resolve_device(device):
    try:
        return wp.get_device(device)
    except (RuntimeError, ValueError, TypeError) as exc:
        names = ", ".join(str(d) for d in wp.get_devices())
        raise ConfigError([f"--device = {device!r}: not a device of this machine (available: {names}; {exc})"]) from None


def refuse_writing_over_the_input(scenario: Scenario, output: str) -> None:
    src = getattr(scenario, "path", None)
    if src is None:
        return
    for p in (output, output + ".ckpt"):
        if os.path.realpath(p) == os.path.realpath(src) or (os.path.exists(p) and os.path.samefile(p, src)):
            raise ConfigError([f"output {output!r}: would write over the scenario file {src!r}; choose another -o"])


def device_memory(device) -> int:
    """Bytes a run may use on `device`: the GPU's free memory, or the host's available memory."""
    if device.is_cuda:
        return int(getattr(device, "free_memory", 0) or device.total_memory)
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(scenario: Scenario, device, memory: int | None = None) -> None:
    """ConfigError when the beads or the stirrer's triangles would not fit `memory` bytes
    (default: MEMORY_SHARE of the device's, device_memory), naming the key, the value and the limit."""
    c = scenario.config
    e = c.engine
    per_bead = (
        BYTES_PER_BEAD
        + BYTES_PER_NEIGHBOR_SLOT * e.max_neighbors
        + BYTES_PER_MESH_CANDIDATE * e.max_mesh_candidates
        + BYTES_PER_MESH_CONTACT * e.max_mesh_contacts
    )
    limit = MEMORY_SHARE * (device_memory(device) if memory is None else memory)
    st = c.stirrer
    if st.stl is not None:  # the scenario's validation has read the file already: it exists and loads
        triangles = len(load_mesh(os.path.join(scenario.base_dir, st.stl), scale=st.stl_scale).triangles)
        mesh_key = f"stirrer.stl = {st.stl!r}"
    else:
        triangles = 2 * st.facets * st.segments + 2 * st.facets
        mesh_key = f"stirrer.facets x stirrer.segments = {st.facets} x {st.segments}"
    n = scenario.derived.bead_count
    need = n * per_bead + triangles * BYTES_PER_TRIANGLE
    if need <= limit:
        return
    gib = 2.0**30
    where = f"on {device} ({limit / gib:.3g} GiB usable)"
    problems = []
    if n * per_bead > 0.5 * limit or triangles * BYTES_PER_TRIANGLE <= 0.5 * limit:
        most = int((limit - triangles * BYTES_PER_TRIANGLE) / per_bead)
        key = (
            f"fill.count = {c.fill.count}"
            if c.fill.count is not None
            else f"container.diameter = {c.container.diameter:g}, container.height = {c.container.height:g} "
            f"(fill.packing_fraction {c.fill.packing_fraction:g})"
        )
        problems.append(
            f"{key}: {n} beads need about {n * per_bead / gib:.3g} GiB {where}; at most about {max(most, 0)} beads fit"
        )
    if triangles * BYTES_PER_TRIANGLE > 0.5 * limit:
        problems.append(f"{mesh_key}: {triangles} triangles need about {triangles * BYTES_PER_TRIANGLE / gib:.3g} GiB {where}")
    raise ConfigError(problems)


def scenario_names(exc: SimulationError, stage: str) -> SimulationError:
    """The same error naming the stage, with the engine's setting names replaced by the
    scenario keys that set them."""
    problems = []
    for p in exc.problems:
        for a, b in SCENARIO_NAMES.items():
            p = p.replace(a, b)
        problems.append(p if p.startswith("stage ") else f"stage {stage}: {p}")
    return SimulationError(problems, step=exc.step)
