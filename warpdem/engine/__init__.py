"""The DEM engine: materials, meshes, the model, its state and control, and the step loop.

It knows nothing of stirrers, scenarios or files; it imports warp and numpy alone."""

from warpdem.engine.config import SimulationConfig
from warpdem.engine.insertion import InsertionSchedule
from warpdem.engine.materials import STANDARD_GRAVITY, Material, MaterialTable, hertz_coefficients, rayleigh_time
from warpdem.engine.mesh import TriMesh, capped_cylinder, cylinder_container, disc, load_mesh, mesh_distance, rectangle
from warpdem.engine.model import Model, ModelBuilder
from warpdem.engine.simulation import Simulation
from warpdem.engine.snapshot import subset_state
from warpdem.engine.state import Contacts, Control, State

__all__ = [
    "STANDARD_GRAVITY",
    "Material",
    "MaterialTable",
    "hertz_coefficients",
    "rayleigh_time",
    "TriMesh",
    "capped_cylinder",
    "cylinder_container",
    "disc",
    "load_mesh",
    "mesh_distance",
    "rectangle",
    "Model",
    "ModelBuilder",
    "Simulation",
    "SimulationConfig",
    "State",
    "Control",
    "Contacts",
    "subset_state",
    "InsertionSchedule",
]
