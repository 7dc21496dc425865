"""reference_sim: a numba re-implementation of LF-DEM (lubrication + DEM contacts + repulsion) for 2D monolayers.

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
    from .simulation import JammedError, Simulation, SimulationError, Snapshot

__all__ = ["Configuration", "JammedError", "Params", "Simulation", "SimulationError", "Snapshot",
           "random_configuration", "read_lfdem_config", "write_lfdem_config"]

_LAZY = {"Configuration": "config", "random_configuration": "config", "read_lfdem_config": "config",
         "write_lfdem_config": "config", "Simulation": "simulation", "SimulationError": "simulation",
         "JammedError": "simulation", "Snapshot": "simulation"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
