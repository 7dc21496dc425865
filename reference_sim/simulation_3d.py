"""Simulation3D: LF-DEM's model for 3D suspensions of spheres (6 dof each), with the API of the 2D Simulation.

Units as in 2D (lengths a, forces F_R, time t0 = 6 pi eta0 a^2 / F_R, printed stress eta0/t0 =
F_R/(6 pi a^2): 6 pi times the internal stress per unit volume, plus the solvent). Axes x flow, y gradient,
z vorticity; the affine flow is u = gamma y e_x with Omega_inf = -gamma/2 e_z. Stresses are 6-vectors
(xx, xy, yy, xz, yz, zz). The time step is LF-DEM's explicit Euler (the 2D ``euler`` integrator); the
2D-only ``implicit_springs`` scheme and the adaptive stiffness (kn_mode 'adaptive') are refused.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import integrator_3d as itg
from .config_3d import Configuration3D
from .forces import G_CONT, G_DASH, G_HYDRO, G_REP, STATE_FRICTIONLESS, STATE_SLIDING, STATE_STATIC
from .forces_3d import loads_3d, update_pairs_3d
from .neighbours import interaction_range
from .neighbours_3d import find_pairs_3d
from .params import Params
from .resistance import MODE_CONTACT, N_STEP, static_table
from .resistance_3d import assemble_3d, solver_pairs
from .simulation import GROUPS, JammedError, SimulationError, Snapshot
from .solver import BlockCholesky
from .stress_3d import contact_stress_3d, gu_stress_3d, me_stress_3d, repulsion_stress_3d

_CHECKPOINT_VERSION = 1
_REORDER_FILL = 1.1  # recompute the fill-reducing order when L grows beyond this factor of its fresh size


@dataclass
class Snapshot3D(Snapshot):
    """A 3D output frame: as Snapshot, with vectors of 3 components (velocities, angular velocities about
    x, y, z, tangential forces), stresses (xx, xy, yy, xz, yz, zz), and the box side ``lz``."""

    lz: float = math.nan


def factor_cost_estimate(chol: BlockCholesky) -> float:
    """A factorisation's cost in PCG iterations, from flop counts: about 27 sum_j c_j (c_j + 1)/2 for the factor
    (c_j the off-diagonal blocks of column j of L) against 36 (matrix blocks + preconditioner blocks + N) for
    one two-lane iteration. The 2D default factor_cost (24) is measured for the 2D fill; in 3D the fill per
    column is 5-10x larger and the measured ratio grows from 18 (N = 100) to 215 (N = 500); this estimate
    gives 26 and 280."""
    c = np.diff(chol.colptr).astype(np.float64)
    return float(27.0 * np.sum(c * (c + 1.0) / 2.0) / (36.0 * (chol.off.shape[0] + chol.pcolptr[-1] + chol.n)))


class Simulation3D:
    """LF-DEM's 3D model: lubrication + contacts + repulsion on spheres, overdamped, Lees-Edwards shear."""

    _ARRAYS = ("radii", "pos", "vel", "omega", "disp", "qp", "qi", "qi2", "sv", "iv", "pi", "pj", "sc", "nvec",
               "rr", "hh", "kimg", "state", "xi", "wrel", "pc", "mode", "frep", "fspring")
    _COUNTERS = ("factorizations", "solves", "pcg_iterations", "last_iterations", "since_factor",
                 "iterations_since_factor")

    def __init__(self, cfg: Configuration3D, params: Params) -> None:
        if params.integrator != "euler":
            raise ValueError(f"3D runs use LF-DEM's explicit Euler scheme: pass integrator='euler' "
                             f"(got {params.integrator!r})")
        if params.kn_mode == "adaptive":
            raise ValueError("kn_mode='adaptive' is implemented for 2D only; use 'fixed' or 'proportional' in 3D")
        self.params = params
        self.radii = cfg.radii.copy()
        self.lx, self.ly, self.lz = cfg.lx, cfg.ly, cfg.lz
        self.pos = cfg.positions % np.array([self.lx, self.ly, self.lz])
        amax = float(self.radii.max())
        if min(self.lx, self.ly, self.lz) <= params.min_box_side(amax):
            raise ValueError(f"box {self.lx} x {self.ly} x {self.lz} too small: every side must exceed "
                             f"2 (r_c + skin) = {params.min_box_side(amax):.3g} for minimum images")
        n = self.n
        self.vel = np.zeros((n, 3))
        self.omega = np.zeros((n, 3))
        self.disp = np.zeros((n, 3))
        self.qp = np.zeros(6 * n)
        self.qi = np.zeros(6 * n)
        self.qi2 = np.zeros(6 * n)  # qi two steps back (the warm start of the next solve)
        self.kn = params.kn_initial
        self.kt = params.kt_ratio * self.kn
        self.sv = np.zeros(itg.N_SV)
        self.iv = np.zeros(itg.N_IV, np.int64)
        self.sv[itg.V_D] = cfg.shear_offset
        self.sv[itg.V_GAMMA] = params.target if params.control == "rate" else 0.0
        self.counters = dict.fromkeys(self._COUNTERS, 0)
        self._refactor = True
        self._n_at_order = 0
        self._steps_at_snapshot = 0
        self._set_pairs(*find_pairs_3d(self.pos, self.radii, self.lx, self.ly, self.lz, self.shear_offset,
                                       params.lub_max_gap, params.skin))
        self._update_pairs_static()  # LF-DEM's first call: the pair update with dt = 0
        self._new_factor(reorder=True)

    # ---------------------------------------------------------------------------------------------- properties
    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.radii.shape[0])

    @property
    def strain(self) -> float:
        """Accumulated strain."""
        return float(self.sv[itg.V_STRAIN])

    @property
    def time(self) -> float:
        """Time in t0."""
        return float(self.sv[itg.V_TIME])

    @property
    def step(self) -> int:
        """Time steps taken."""
        return int(self.iv[itg.I_STEP])

    @property
    def shear_offset(self) -> float:
        """Lees-Edwards offset D in [0, lx)."""
        return float(self.sv[itg.V_D])

    @property
    def volume(self) -> float:
        """Box volume lx ly lz."""
        return self.lx * self.ly * self.lz

    @property
    def stats(self) -> dict[str, int]:
        """Solver counters: factorisations, solves, total and last PCG iterations, candidate pairs, L blocks."""
        keys = ("factorizations", "solves", "pcg_iterations", "last_iterations")
        return {**{k: int(self.counters[k]) for k in keys}, "pairs": int(self.pi.shape[0]),
                "l_blocks": self.chol.nnz_blocks}

    # ---------------------------------------------------------------------------------------------- internals
    def _set_pairs(self, pi: np.ndarray, pj: np.ndarray) -> None:
        m = pi.shape[0]
        self.pi = np.ascontiguousarray(pi, np.int64)
        self.pj = np.ascontiguousarray(pj, np.int64)
        self.sc = static_table(self.radii, self.pi, self.pj)
        self.nvec = np.zeros((m, 3))
        self.rr = np.zeros(m)
        self.hh = np.zeros(m)
        self.kimg = np.zeros(m, np.int64)
        self.state = np.zeros(m, np.int8)
        self.xi = np.zeros((m, 3))
        self.wrel = np.zeros((m, 3))
        self.pc = np.zeros((m, N_STEP))
        self.mode = np.zeros(m, np.int8)
        self.frep = np.zeros(m)
        self.fspring = np.zeros((m, 6))

    def _update_pairs_static(self) -> None:
        p = self.params
        update_pairs_3d(self.pos, self.radii, self.lx, self.ly, self.lz, self.shear_offset, self.pi, self.pj,
                        self.sc, self.nvec, self.rr, self.hh, self.kimg, self.state, self.xi, self.wrel, 0.0,
                        p.lub_max_gap, p.lub_reduce_parameter, p.repulsive_length, self.kn, self.kt, p.mu, p.mu_d,
                        p.contact_relaxation_time, self.pc, self.mode, self.frep, self.fspring)

    def _new_factor(self, reorder: bool) -> None:
        """A BlockCholesky for the node graph of the current pair list (a new fill-reducing order when asked or
        when the old one has grown the factor by more than _REORDER_FILL)."""
        spi, spj = solver_pairs(self.n, self.pi, self.pj)
        chol = BlockCholesky(2 * self.n, spi, spj, None if reorder else self.chol.perm)
        if not reorder and chol.nnz_blocks > _REORDER_FILL * self._n_at_order:
            chol = BlockCholesky(2 * self.n, spi, spj, None)
            reorder = True
        if reorder:
            self._n_at_order = chol.nnz_blocks
        self.chol = chol
        self._lanes = (np.zeros((2 * self.n, 6)), np.zeros((2 * self.n, 6)))
        self._loads = np.zeros((4, 6 * self.n))
        self._refactor = True

    def _rebuild(self) -> None:
        """New candidate list at the current positions; pair states carry over (no pair update is re-run)."""
        old_key = self.pi * self.n + self.pj
        names = ("nvec", "rr", "hh", "kimg", "state", "xi", "wrel", "pc", "mode", "frep", "fspring")
        old = {k: getattr(self, k) for k in names}
        self._set_pairs(*find_pairs_3d(self.pos, self.radii, self.lx, self.ly, self.lz, self.shear_offset,
                                       self.params.lub_max_gap, self.params.skin))
        new_key = self.pi * self.n + self.pj
        if np.setdiff1d(old_key[old["mode"] != 0], new_key).size:
            raise SimulationError("neighbour list lost an interacting pair", self.strain, self.step,
                                  "skin bookkeeping")
        loc = np.minimum(np.searchsorted(old_key, new_key), max(old_key.size - 1, 0))
        hit = old_key[loc] == new_key if old_key.size else np.zeros(new_key.size, bool)
        for k, arr in old.items():
            getattr(self, k)[hit] = arr[loc[hit]]
        self.disp[:] = 0.0
        self.sv[itg.V_STRAIN_LIST] = 0.0
        self._new_factor(reorder=False)

    def _prm(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        prm = np.zeros(itg.N_PRM)
        prm[itg.P_LX], prm[itg.P_LY], prm[itg.P_LZ] = self.lx, self.ly, self.lz
        prm[itg.P_GAP], prm[itg.P_DELTA], prm[itg.P_LAM] = p.lub_max_gap, p.lub_reduce_parameter, p.repulsive_length
        prm[itg.P_KN], prm[itg.P_KT], prm[itg.P_MUS], prm[itg.P_MUD] = self.kn, self.kt, p.mu, p.mu_d
        prm[itg.P_TC], prm[itg.P_DISP] = p.contact_relaxation_time, p.disp_max
        prm[itg.P_TARGET], prm[itg.P_SKIN], prm[itg.P_MAXOV] = p.target, p.skin, p.max_overlap
        amax = float(self.radii.max())
        prm[itg.P_RLIST] = interaction_range(amax, amax, p.lub_max_gap) + p.skin
        prm[itg.P_JAM] = -math.inf if p.jam_rate is None else p.jam_rate
        prm[itg.P_STALL], prm[itg.P_VOLUME] = p.stall_strain_per_step, self.volume
        iprm = np.zeros(itg.N_IPRM, np.int64)
        iprm[itg.I_CONTROL] = 1 if p.control == "stress" else 0
        iprm[itg.I_STALLN] = p.stall_steps
        return prm, iprm

    def _solve(self, nlanes: int) -> None:
        """PCG on the prepared lanes, preconditioned by the current factorisation; refactorise by the 2D rule:
        when a solve was dearer than the running mean per solve since the last factorisation, the
        factorisation counted as ``_factor_cost`` iterations, or needed more than refactor_iter iterations or
        a tenth of a factorisation's cost (at N = 500 a hard cap of 12 iterations forced twice the
        factorisations and cost 30 % more per step than 22)."""
        p = self.params
        c = self.counters
        bw, xw = self._lanes
        for _ in range(2):
            if self._refactor:
                if not self.chol.factor(p.precond_drop):
                    raise SimulationError("resistance matrix not positive definite", self.strain, self.step,
                                          "factorisation")
                self._refactor = False
                self._factor_cost = max(p.factor_cost, factor_cost_estimate(self.chol))
                c["factorizations"] += 1
                c["since_factor"] = c["iterations_since_factor"] = 0
            its = self.chol.solve(bw, xw, nlanes, p.pcg_tol, p.solver_max_iter)
            c["solves"] += 1
            if its >= 0:
                c["last_iterations"] = its
                c["pcg_iterations"] += its
                c["since_factor"] += 1
                c["iterations_since_factor"] += its
                cap = max(p.refactor_iter, 0.1 * self._factor_cost)
                if its > cap or its * c["since_factor"] > self._factor_cost + c["iterations_since_factor"]:
                    self._refactor = True
                return
            self._refactor = True
        raise SimulationError(f"PCG did not reach tolerance {p.pcg_tol:g} in {p.solver_max_iter} iterations "
                              "even after refactorising", self.strain, self.step, "solver")

    def _advance(self, strain_stop: float, prm: np.ndarray, iprm: np.ndarray) -> int:
        """One Euler step; returns integrator_3d's status."""
        p = self.params
        stress_control = p.control == "stress"
        c = self.chol
        bw, xw = self._lanes
        itg.prepare_3d(self.radii, p.sd_coeff, self.pi, self.pj, self.nvec, self.rr, self.pc, self.mode, self.frep,
                       self.fspring, c.perm, c.iperm, c.slot, c.trans, c.diag, c.off, self._loads, self.qp, self.qi2,
                       stress_control, float(self.sv[itg.V_GAMMA]), bw, xw)
        self._solve(2 if stress_control else 1)
        return itg.finish_3d(self.pos, self.radii, self.pi, self.pj, self.sc, self.nvec, self.rr, self.hh,
                             self.kimg, self.state, self.xi, self.wrel, self.pc, self.mode, self.frep, self.fspring,
                             self.disp, c.perm, xw, self.qp, self.qi, self.qi2, self.vel, self.omega, prm, iprm,
                             self.sv, self.iv, float(strain_stop))

    def _raise(self, status: int) -> None:
        g = float(self.sv[itg.V_GAMMA])
        p = self.params
        if status == itg.ST_JAMMED:
            raise JammedError(f"jammed: shear rate {g:.4g} <= {p.jam_rate} at target stress {p.target} "
                              f"(contact/repulsion stress {self.sv[itg.V_SIGMA_I]:.4g})", self.strain, self.step,
                              "shear rate")
        if status == itg.ST_STALLED:
            raise JammedError(f"stalled: mean strain per step below {p.stall_strain_per_step:g} over the last "
                              f"{p.stall_steps} steps (shear rate {g:.4g})", self.strain, self.step,
                              "strain increment")
        if status == itg.ST_OVERLAP:
            raise SimulationError(f"overlap {self.sv[itg.V_OVERLAP]:.4g} a exceeds max_overlap {p.max_overlap}",
                                  self.strain, self.step, "overlap")
        if status == itg.ST_NONFINITE:
            raise SimulationError("non-finite velocity, shear rate or time step", self.strain, self.step, "velocity")
        raise SimulationError(f"unknown status {status}", self.strain, self.step, "internal")

    # ---------------------------------------------------------------------------------------------- public API
    def evaluate(self) -> dict[str, object]:
        """The resistance problem at the current configuration, no motion (LF-DEM's output row).

        Solves the hydro, dashpot, repulsion and contact loads separately to tolerance min(1e-12, solver_tol)
        on a fresh factorisation (the stepping state is untouched). Returns, in printed units: shear_rate,
        viscosity, stress (xx, xy, yy, xz, yz, zz), stress_<group>, viscosity_<group>, n1 = s_xx - s_yy,
        n2 = s_yy - s_zz, pressure = -(s_xx + s_yy + s_zz)/3, velocities and angular_velocities (total, (N, 3)),
        max_velocity and max_angular_velocity (non-affine), interacting_pairs, contacts per state, min_gap
        (reduced), max_overlap (a), pcg_iterations.
        """
        p = self.params
        n = self.n
        c = self.chol.fresh()
        assemble_3d(self.radii, p.sd_coeff, self.pi, self.pj, self.nvec, self.pc, self.mode, c.iperm, c.slot,
                    c.trans, c.diag, c.off)
        fl = np.zeros((4, 6 * n))
        loads_3d(self.radii, self.pi, self.pj, self.nvec, self.rr, self.pc, self.mode, self.frep, self.fspring, fl)
        if not c.factor():
            raise SimulationError("resistance matrix not positive definite", self.strain, self.step, "factorisation")
        q = np.zeros((4, 6 * n))
        its = 0
        for ga, gb in ((G_HYDRO, G_DASH), (G_REP, G_CONT)):  # two lanes per solve, permuted node order
            b = np.concatenate([fl[ga].reshape(2 * n, 3)[c.perm], fl[gb].reshape(2 * n, 3)[c.perm]], axis=1)
            x = np.zeros((2 * n, 6))
            k = c.solve(b, x, 2, min(1e-12, p.pcg_tol), 200)
            if k < 0:
                raise SimulationError("PCG failed on a fresh factorisation", self.strain, self.step, "solver")
            its = max(its, k)
            q[ga].reshape(2 * n, 3)[c.perm] = x[:, :3]
            q[gb].reshape(2 * n, 3)[c.perm] = x[:, 3:]
        s6 = 6.0 * math.pi / self.volume
        sig = {g: np.zeros(6) for g in GROUPS}
        gu_stress_3d(self.pi, self.pj, self.nvec, self.pc, self.mode, q[G_HYDRO], sig["hydro"])
        me_stress_3d(self.pi, self.nvec, self.pc, self.mode, 1.0, sig["hydro"])
        gu_stress_3d(self.pi, self.pj, self.nvec, self.pc, self.mode, q[G_DASH], sig["dashpot"])
        gu_stress_3d(self.pi, self.pj, self.nvec, self.pc, self.mode, q[G_REP], sig["repulsion"])
        repulsion_stress_3d(self.pi, self.nvec, self.rr, self.mode, self.frep, sig["repulsion"])
        gu_stress_3d(self.pi, self.pj, self.nvec, self.pc, self.mode, q[G_CONT], sig["contact"])
        # contact dashpot, split into its rate-proportional (with the affine flow) and rate-independent parts
        dash_p = np.zeros(6)
        contact_stress_3d(self.pos, self.ly, self.pi, self.pj, self.nvec, self.rr, self.kimg, self.pc, self.mode,
                          self.fspring, False, q[G_HYDRO] + q[G_DASH], 1.0, dash_p)
        dash_i = np.zeros(6)
        contact_stress_3d(self.pos, self.ly, self.pi, self.pj, self.nvec, self.rr, self.kimg, self.pc, self.mode,
                          self.fspring, True, q[G_REP] + q[G_CONT], 0.0, dash_i)
        for g in GROUPS:
            sig[g] *= s6
        dash_p *= s6
        dash_i *= s6
        sig["hydro"][1] += 1.0  # solvent 2 E_inf at unit rate
        if p.control == "rate":
            gamma = p.target
        else:
            sig_p = sig["hydro"][1] + sig["dashpot"][1] + dash_p[1]
            sig_i = sig["repulsion"][1] + sig["contact"][1] + dash_i[1]
            gamma = (p.target - sig_i) / sig_p
        sig["hydro"] *= gamma
        sig["dashpot"] *= gamma
        sig["contact"] += gamma * dash_p + dash_i
        total = sum(sig.values())
        una = (gamma * (q[G_HYDRO] + q[G_DASH]) + q[G_REP] + q[G_CONT]).reshape(n, 6)
        vel = una[:, :3].copy()
        vel[:, 0] += gamma * self.pos[:, 1]
        omega = una[:, 3:].copy()
        omega[:, 2] -= 0.5 * gamma
        inter = self.mode != 0
        out: dict[str, object] = {
            "shear_rate": float(gamma),
            "viscosity": float(total[1] / gamma) if gamma != 0.0 else math.nan,
            "stress": total,
            "n1": float(total[0] - total[2]),
            "n2": float(total[2] - total[5]),
            "pressure": float(-(total[0] + total[2] + total[5]) / 3.0),
            "velocities": vel,
            "angular_velocities": omega,
            "max_velocity": float(np.max(np.linalg.norm(una[:, :3], axis=1))) if n else 0.0,
            "max_angular_velocity": float(np.max(np.linalg.norm(una[:, 3:], axis=1))) if n else 0.0,
            "interacting_pairs": int(inter.sum()),
            "contacts": self._contact_counts(),
            "min_gap": float(self.hh[inter].min()) if inter.any() else math.inf,
            "max_overlap": float(max(0.0, np.max(-self.hh * 0.5 * (self.radii[self.pi] + self.radii[self.pj]))))
            if self.pi.size else 0.0,
            "pcg_iterations": int(its),
        }
        for g in GROUPS:
            out[f"stress_{g}"] = sig[g]
            out[f"viscosity_{g}"] = float(sig[g][1] / gamma) if gamma != 0.0 else math.nan
        return out

    def _contact_counts(self) -> dict[str, int]:
        c = self.mode == MODE_CONTACT
        return {"frictionless": int(np.sum(c & (self.state == STATE_FRICTIONLESS))),
                "static": int(np.sum(c & (self.state == STATE_STATIC))),
                "sliding": int(np.sum(c & (self.state == STATE_SLIDING))),
                "total": int(np.sum(c))}

    def snapshot(self) -> Snapshot3D:
        """The current frame with its observables (one evaluate() call)."""
        ev = self.evaluate()
        c = (self.mode == MODE_CONTACT) & (self.state > 0)
        abar = 0.5 * (self.radii[self.pi[c]] + self.radii[self.pj[c]])
        snap = Snapshot3D(
            strain=self.strain, time=self.time, step=self.step, n_steps=self.step - self._steps_at_snapshot,
            positions=self.pos.copy(), radii=self.radii.copy(), lx=self.lx, ly=self.ly, lz=self.lz,
            shear_offset=self.shear_offset, velocities=ev["velocities"], angular_velocities=ev["angular_velocities"],
            contact_pairs=np.column_stack([self.pi[c], self.pj[c]]),
            normal_force=self.kn * abar * abar * np.maximum(-self.hh[c], 0.0),
            tangential_force=self.fspring[c, 3:6].copy(), contact_state=self.state[c].copy(),
            shear_rate=ev["shear_rate"], stress=ev["stress"], stress_groups={g: ev[f"stress_{g}"] for g in GROUPS},
            viscosity=ev["viscosity"], viscosity_groups={g: ev[f"viscosity_{g}"] for g in GROUPS}, n1=ev["n1"],
            n2=ev["n2"], pressure=ev["pressure"], contact_counts=ev["contacts"], min_gap=ev["min_gap"],
            max_overlap=ev["max_overlap"], kn=self.kn, kt=self.kt,
            extra={"max_velocity": ev["max_velocity"], "interacting_pairs": ev["interacting_pairs"]},
        )
        self._steps_at_snapshot = self.step
        return snap

    def advance_to(self, strain_stop: float) -> None:
        """Step until the strain reaches ``strain_stop`` exactly (the last dt is clipped); raises SimulationError."""
        prm, iprm = self._prm()
        while self.strain < strain_stop:
            status = self._advance(strain_stop, prm, iprm)
            if status == itg.ST_OUTPUT:
                return
            if status == itg.ST_REBUILD:
                self._rebuild()
            elif status != itg.ST_OK:
                self._raise(status)

    def run(self, strain: float, output_strain: float = 0.01) -> Iterator[Snapshot3D]:
        """Shear by ``strain`` more, yielding a Snapshot3D at the start and at every multiple of ``output_strain``
        (and at the end). Raises SimulationError (JammedError) with the strain, step and cause if the run stops."""
        if output_strain <= 0.0:
            raise ValueError("output_strain must be > 0")
        start = self.strain
        end = start + float(strain)
        yield self.snapshot()
        k = math.floor(start / output_strain + 1e-9) + 1
        while True:
            target = min(k * output_strain, end)
            if target <= self.strain:
                if target >= end:
                    return
                k += 1
                continue
            self.advance_to(target)
            yield self.snapshot()
            if target >= end:
                return
            k += 1

    # ---------------------------------------------------------------------------------------------- checkpoints
    def save_checkpoint(self, path: str | os.PathLike[str]) -> None:
        """Everything needed to resume bit-for-bit, as one .npz written atomically (temp file + os.replace)."""
        path = Path(path)
        data = {k: getattr(self, k) for k in self._ARRAYS}
        data.update({f"chol_{k}": v for k, v in self.chol.state().items()})
        meta = {"version": _CHECKPOINT_VERSION, "dimension": 3, "params": dataclasses.asdict(self.params),
                "box": [self.lx, self.ly, self.lz], "kn": self.kn, "kt": self.kt, "n_at_order": self._n_at_order,
                "steps_at_snapshot": self._steps_at_snapshot, "refactor": self._refactor, "counters": self.counters}
        data["meta"] = np.array(json.dumps(meta))
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load_checkpoint(cls, path: str | os.PathLike[str]) -> Simulation3D:
        """Restore a Simulation3D saved by save_checkpoint."""
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            if meta.get("version") != _CHECKPOINT_VERSION or meta.get("dimension") != 3:
                raise ValueError(f"{path}: not a version-{_CHECKPOINT_VERSION} 3D reference_sim checkpoint")
            sim = cls.__new__(cls)
            sim.params = Params(**meta["params"])
            for k in cls._ARRAYS:
                setattr(sim, k, f[k].copy())
            n = int(sim.radii.shape[0])
            sim.chol = BlockCholesky.from_state(2 * n, {k[5:]: f[k] for k in f.files if k.startswith("chol_")})
        sim.lx, sim.ly, sim.lz = (float(v) for v in meta["box"])
        sim.kn, sim.kt = float(meta["kn"]), float(meta["kt"])
        sim._n_at_order = int(meta["n_at_order"])
        sim._steps_at_snapshot = int(meta["steps_at_snapshot"])
        sim._refactor = bool(meta["refactor"])
        sim._factor_cost = max(sim.params.factor_cost, factor_cost_estimate(sim.chol))
        sim.counters = {k: int(v) for k, v in meta["counters"].items()}
        sim._lanes = (np.zeros((2 * n, 6)), np.zeros((2 * n, 6)))
        sim._loads = np.zeros((4, 6 * n))
        return sim

    def configuration(self) -> Configuration3D:
        """The current configuration."""
        return Configuration3D(self.pos.copy(), self.radii.copy(), self.lx, self.ly, self.lz, self.shear_offset)
