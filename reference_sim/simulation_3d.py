"""Simulation3D: LF-DEM's model for 3D suspensions of spheres (6 dof each) on the shared driver
(simulation_base), with the API of the 2D Simulation.

Units as in 2D (lengths a, forces F_R, time t0 = 6 pi eta0 a^2 / F_R, printed stress eta0/t0 =
F_R/(6 pi a^2): 6 pi times the internal stress per unit volume, plus the solvent). Axes x flow, y gradient,
z vorticity; the affine flow is u = gamma y e_x with Omega_inf = -gamma/2 e_z. Stresses are 6-vectors
(xx, xy, yy, xz, yz, zz). Both time-stepping schemes of 2D (Params.integrator: ``implicit_springs``, the
default, and LF-DEM's explicit ``euler``); the adaptive stiffness (kn_mode 'adaptive') is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from . import integrator as itg
from .config_3d import Configuration3D
from .forces_3d import loads_3d, update_pairs_3d
from .integrator_3d import run_steps_3d
from .neighbours_3d import find_pairs_3d
from .params import Params
from .resistance_3d import assemble_3d, solver_pairs
from .simulation_base import SimulationBase, Snapshot
from .stress_3d import contact_stress_3d, gu_stress_3d, me_stress_3d, repulsion_stress_3d


@dataclass
class Snapshot3D(Snapshot):
    """A 3D output frame: as Snapshot, with vectors of 3 components (velocities, angular velocities about
    x, y, z, tangential forces), stresses (xx, xy, yy, xz, yz, zz), and the box side ``lz``."""

    lz: float = math.nan


# version 1 (3D only) kept the solver counters in the meta and a shorter state; its sv indices in the current sv
_V1_SV = (itg.V_STRAIN, itg.V_TIME, itg.V_D, itg.V_GAMMA, itg.V_STRAIN_LIST, itg.V_SIGMA_P, itg.V_SIGMA_I,
          itg.V_OVERLAP, itg.V_STALL0)
_V1_COUNTERS = {"factorizations": itg.I_NFACTOR, "solves": itg.I_NSOLVE, "pcg_iterations": itg.I_TOTIT,
                "last_iterations": itg.I_LASTIT, "since_factor": itg.I_SINCE_F,
                "iterations_since_factor": itg.I_ITS_SINCE_F}


class Simulation3D(SimulationBase):
    """LF-DEM's 3D model: lubrication + contacts + repulsion on spheres, overdamped, Lees-Edwards shear."""

    DIM = 3
    DOF = 6
    _find_pairs = staticmethod(find_pairs_3d)
    _update_pairs = staticmethod(update_pairs_3d)
    _run_steps = staticmethod(run_steps_3d)
    _assemble = staticmethod(assemble_3d)
    _stress_kernels = (gu_stress_3d, me_stress_3d, repulsion_stress_3d, contact_stress_3d)
    _snapshot_type = Snapshot3D
    # the thinned factor: a factorisation costs 5-10x more iterations than in 2D (integrator.factor_cost_estimate);
    # with the 2D hard cap of 12 iterations N = 500 factorised twice as often and cost 30 % more per step than 22
    _COST_FROM_PATTERN = True
    _EVALUATE_INCOMPLETE = True
    _READS: ClassVar[tuple[int, ...]] = (1, *SimulationBase._READS)

    def __init__(self, cfg: Configuration3D, params: Params) -> None:
        if params.kn_mode == "adaptive":
            raise ValueError("kn_mode='adaptive' is implemented for 2D only; use 'fixed' or 'proportional' in 3D")
        super().__init__(cfg, (cfg.lx, cfg.ly, cfg.lz), params)

    @property
    def lz(self) -> float:
        """Box side along the vorticity."""
        return self.box[2]

    @property
    def volume(self) -> float:
        """Box volume lx ly lz."""
        return math.prod(self.box)

    @classmethod
    def _upgrade(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Version 1: sv in its own order, iv (step, stall counter), the counters and the refactorisation flag in
        the meta (the window maxima and dt_a start at 0: version 1 ran Euler, without kn_mode 'adaptive')."""
        sv = np.zeros(itg.N_SV)
        sv[list(_V1_SV)] = arrays["sv"]
        iv = np.zeros(itg.N_IV, np.int64)
        iv[itg.I_STEP], iv[itg.I_STALLC] = arrays["iv"]
        for name, k in _V1_COUNTERS.items():
            iv[k] = meta["counters"][name]
        iv[itg.I_REFACTOR] = int(meta["refactor"])
        arrays["sv"], arrays["iv"] = sv, iv

    def _solver_graph(self) -> tuple[int, np.ndarray, np.ndarray]:
        """The graph of 2N particle halves (resistance_3d.solver_pairs)."""
        return (2 * self.n, *solver_pairs(self.n, self.pi, self.pj))

    def _loads(self, fl: np.ndarray) -> None:
        loads_3d(self.radii, self.pi, self.pj, self.nvec, self.rr, self.pc, self.mode, self.frep, self.fspring, fl)

    def _velocities(self, una: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        vel = una[:, :3].copy()
        vel[:, 0] += gamma * self.pos[:, 1]
        omega = una[:, 3:].copy()
        omega[:, 2] -= 0.5 * gamma
        big = self.n > 0
        return (vel, omega, float(np.max(np.linalg.norm(una[:, :3], axis=1))) if big else 0.0,
                float(np.max(np.linalg.norm(una[:, 3:], axis=1))) if big else 0.0)

    def _normal_stresses(self, total: np.ndarray) -> tuple[float, float, float]:
        """n1 = s_xx - s_yy, n2 = s_yy - s_zz, pressure = -(s_xx + s_yy + s_zz)/3."""
        return (float(total[0] - total[2]), float(total[2] - total[5]),
                float(-(total[0] + total[2] + total[5]) / 3.0))

    def _box_fields(self) -> dict[str, float]:
        return {"lz": self.lz}

    def configuration(self) -> Configuration3D:
        """The current configuration."""
        return Configuration3D(self.pos.copy(), self.radii.copy(), self.lx, self.ly, self.lz, self.shear_offset)
