"""The DEM engine: materials, meshes, the model, its state and the step loop.

It knows nothing of stirrers, scenarios or files; it imports warp and numpy alone."""

from warpdem.engine.materials import Material, MaterialTable, hertz_coefficients, rayleigh_time
from warpdem.engine.mesh import TriMesh, capped_cylinder, cylinder_container, disc, load_mesh, rectangle
from warpdem.engine.model import Model, ModelBuilder
from warpdem.engine.simulation import Simulation, SimulationConfig, State

__all__ = [
    "Material", "MaterialTable", "hertz_coefficients", "rayleigh_time",
    "TriMesh", "capped_cylinder", "cylinder_container", "disc", "load_mesh", "rectangle",
    "Model", "ModelBuilder", "Simulation", "SimulationConfig", "State",
]
