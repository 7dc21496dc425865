"""The 2D Simulation: LF-DEM's monolayer model on the shared driver (simulation_base: state, stress or rate
control, the compiled loop's driver, Lees-Edwards bookkeeping, contact states, snapshots and checkpoints), with
the 2D kernels.

Units as simulation_base says; stresses are (xx, xy, yy), per area.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from . import integrator as itg
from .config import Configuration
from .forces import loads, update_pairs
from .neighbours import find_pairs
from .params import Params
from .resistance import assemble
from .simulation_base import SimulationBase
from .stress import contact_stress, gu_stress, me_stress, repulsion_stress


class Simulation(SimulationBase):
    """LF-DEM's 2D monolayer model: lubrication + contacts + repulsion, overdamped, Lees-Edwards shear."""

    DIM = 2
    DOF = 3
    _find_pairs = staticmethod(find_pairs)
    _update_pairs = staticmethod(update_pairs)
    _run_steps = staticmethod(itg.run_steps)
    _assemble = staticmethod(assemble)
    _stress_kernels = (gu_stress, me_stress, repulsion_stress, contact_stress)
    _ARRAYS = (*SimulationBase._ARRAYS, "angle")
    _READS: ClassVar[tuple[int, ...]] = (5, *SimulationBase._READS)

    def __init__(self, cfg: Configuration, params: Params) -> None:
        super().__init__(cfg, (cfg.lx, cfg.ly), params)
        self.angle = np.zeros(self.n)

    @classmethod
    def _upgrade(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Version 5: the same arrays, the box as lx and ly."""
        meta["box"] = [meta["lx"], meta["ly"]]

    def _moving(self) -> tuple[np.ndarray, ...]:
        return self.pos, self.angle

    def _loads(self, fl: np.ndarray) -> None:
        loads(self.radii, self.pos, self.ly, self.pi, self.pj, self.nvec, self.rr, self.kimg, self.pc, self.mode,
              self.frep, self.fspring, fl)

    def _velocities(self, una: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        vel = una[:, :2].copy()
        vel[:, 0] += gamma * self.pos[:, 1]
        big = self.n > 0
        return (vel, una[:, 2] - 0.5 * gamma, float(np.max(np.hypot(una[:, 0], una[:, 1]))) if big else 0.0,
                float(np.max(np.abs(una[:, 2]))) if big else 0.0)

    def _normal_stresses(self, total: np.ndarray) -> tuple[float, float, float]:
        """n1 = s_xx - s_yy, n2 = s_yy (the vorticity normal stress is 0), pressure = -(s_xx + s_yy)/3 (LF-DEM's
        3D trace)."""
        return float(total[0] - total[2]), float(total[2]), float(-(total[0] + total[2]) / 3.0)

    def configuration(self) -> Configuration:
        """The current configuration."""
        return Configuration(self.pos.copy(), self.radii.copy(), self.lx, self.ly, self.shear_offset)
