"""reference_sim: a numba re-implementation of LF-DEM (lubrication + DEM contacts + repulsion) for 2D monolayers
and 3D suspensions.

Depends on numpy, scipy and numba only. Importing the package is cheap: the compiled kernels load on first use
of Simulation, random_configuration or read_lfdem_config.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._numba_cache import clear_stale_numba_cache
from .params import Params

clear_stale_numba_cache(Path(__file__).parent)  # before any kernel is loaded

if TYPE_CHECKING:
    from .config import Configuration, random_configuration, read_lfdem_config, write_lfdem_config
    from .config_3d import Configuration3D, random_configuration_3d, read_lfdem_config_3d, write_lfdem_config_3d
    from .dimension import load_checkpoint, new_simulation
    from .simulation import Simulation
    from .simulation_3d import Simulation3D, Snapshot3D
    from .simulation_base import JammedError, SimulationError, Snapshot

__all__ = ["Configuration", "Configuration3D", "JammedError", "Params", "Simulation", "Simulation3D",
           "SimulationError", "Snapshot", "Snapshot3D", "load_checkpoint", "new_simulation", "random_configuration",
           "random_configuration_3d", "read_lfdem_config", "read_lfdem_config_3d", "write_lfdem_config",
           "write_lfdem_config_3d"]

_LAZY = {"Configuration": "config", "random_configuration": "config", "read_lfdem_config": "config",
         "write_lfdem_config": "config", "Simulation": "simulation", "SimulationError": "simulation_base",
         "JammedError": "simulation_base", "Snapshot": "simulation_base", "Configuration3D": "config_3d",
         "random_configuration_3d": "config_3d", "read_lfdem_config_3d": "config_3d",
         "write_lfdem_config_3d": "config_3d", "Simulation3D": "simulation_3d", "Snapshot3D": "simulation_3d",
         "new_simulation": "dimension", "load_checkpoint": "dimension"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
