"""warpdem: discrete element method for granular media on CPU and CUDA with NVIDIA Warp."""

import importlib.util as _ilu
import os as _os
import sys as _sys

__version__ = "0.1.0"

# Installed, `warpdem.kernels` is the top-level `kernels/` folder mapped into the package
# (pyproject's package-dir). Run from a source checkout (repo root on sys.path, as on the GPU
# machine), load that folder under the same name so that Warp's kernel cache keys agree.
if _ilu.find_spec("warpdem.kernels") is None:  # pragma: no cover - depends on how it is run
    _src = _os.path.join(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__))), "kernels")
    _spec = _ilu.spec_from_file_location("warpdem.kernels", _os.path.join(_src, "__init__.py"), submodule_search_locations=[_src])
    _mod = _ilu.module_from_spec(_spec)
    _sys.modules["warpdem.kernels"] = _mod
    _spec.loader.exec_module(_mod)
    kernels = _mod  # the import system binds a submodule to its package; sys.modules alone does not

from .engine import (  # noqa: E402
    STANDARD_GRAVITY,
    InsertionSchedule,
    Material,
    MaterialTable,
    Model,
    ModelBuilder,
    Simulation,
    SimulationConfig,
    State,
    TriMesh,
    capped_cylinder,
    cylinder_container,
    disc,
    hertz_coefficients,
    load_mesh,
    rayleigh_time,
    rectangle,
)
from .errors import ConfigError, SimulationError  # noqa: E402

# The experiment layer needs pydantic, PyYAML and h5py; the engine needs warp and numpy alone,
# so these two names load their modules on first use.
_LAZY = {"Scenario": "warpdem.stirring.config", "run_scenario": "warpdem.stirring.runner"}


def __getattr__(name):
    if name in _LAZY:
        import importlib  # noqa: PLC0415  (stdlib; only on first use of a lazy name)

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'warpdem' has no attribute {name!r}")


__all__ = [
    "STANDARD_GRAVITY",
    "ConfigError",
    "SimulationError",
    "Material",
    "MaterialTable",
    "hertz_coefficients",
    "rayleigh_time",
    "TriMesh",
    "capped_cylinder",
    "cylinder_container",
    "disc",
    "load_mesh",
    "rectangle",
    "Model",
    "ModelBuilder",
    "Scenario",
    "Simulation",
    "InsertionSchedule",
    "SimulationConfig",
    "State",
    "run_scenario",
]
