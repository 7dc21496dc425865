"""The Simulation: state, stress or rate control, the Euler loop driver, Lees-Edwards bookkeeping, contact
states, snapshots and checkpoints.

Units everywhere (LF-DEM repulsive units): lengths in the small radius a, forces in F_R, time in
t0 = 6 pi eta0 a^2 / F_R, rates in 1/t0, velocities in a/t0, printed stress in eta0/t0 = F_R/(6 pi a^2)
(6 pi times the internal stress F_R/a^2, plus the solvent), viscosity in eta0.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import integrator as itg
from .config import Configuration
from .forces import G_CONT, G_DASH, G_HYDRO, G_REP, STATE_FRICTIONLESS, STATE_SLIDING, STATE_STATIC, loads, update_pairs
from .neighbours import find_pairs, interaction_range
from .params import Params
from .resistance import MODE_CONTACT, N_STEP, assemble, static_table
from .solver import BlockCholesky
from .stress import contact_stress, gu_stress, me_stress, repulsion_stress

GROUPS = ("hydro", "dashpot", "repulsion", "contact")
_CHECKPOINT_VERSION = 5
_REORDER_FILL = 1.1  # recompute the fill-reducing order when L grows beyond this factor of its fresh size


class SimulationError(RuntimeError):
    """The run stopped: the message names the strain, the step and what diverged."""

    def __init__(self, message: str, strain: float, step: int, reason: str) -> None:
        super().__init__(f"{message} (strain {strain:.6g}, step {step}, reason: {reason})")
        self.strain = strain
        self.step = step
        self.reason = reason


class JammedError(SimulationError):
    """Stress control: the contact network carries the target stress, the shear rate went to 0 or below."""


@dataclass
class Snapshot:
    """One output frame.

    Units: lengths a; time t0; velocities a/t0 (total: non-affine plus u = gamma y e_x, y in [0, ly), so the
    zero-flow level is y = 0); angular velocities 1/t0, right-handed about +z (counter-clockwise positive;
    the affine part is -gamma/2); forces F_R; stresses eta0/t0 as (xx, xy, yy); viscosities eta0.
    Contacts: ``contact_pairs`` (M, 2) with i < j, ``normal_force`` (M,) the spring magnitude kn abar delta,
    ``tangential_force`` (M, 2) the spring force on particle i, ``contact_state`` (M,) in LF-DEM's codes
    1 frictionless, 2 static (non-sliding), 3 sliding.
    """

    strain: float
    time: float
    step: int
    n_steps: int
    positions: np.ndarray
    radii: np.ndarray
    lx: float
    ly: float
    shear_offset: float
    velocities: np.ndarray
    angular_velocities: np.ndarray
    contact_pairs: np.ndarray
    normal_force: np.ndarray
    tangential_force: np.ndarray
    contact_state: np.ndarray
    shear_rate: float
    stress: np.ndarray
    stress_groups: dict[str, np.ndarray]
    viscosity: float
    viscosity_groups: dict[str, float]
    n1: float
    n2: float
    pressure: float
    contact_counts: dict[str, int]
    min_gap: float
    max_overlap: float
    kn: float
    kt: float
    extra: dict[str, float] = field(default_factory=dict)


class Simulation:
    """LF-DEM's 2D monolayer model: lubrication + contacts + repulsion, overdamped, Lees-Edwards shear."""

    def __init__(self, cfg: Configuration, params: Params) -> None:
        self.params = params
        self.radii = cfg.radii.copy()
        self.pos = cfg.positions.copy()
        self.pos[:, 0] %= cfg.lx
        self.pos[:, 1] %= cfg.ly
        self.lx = cfg.lx
        self.ly = cfg.ly
        n = self.n
        amax = float(self.radii.max())
        self._rlist = interaction_range(amax, amax, params.lub_max_gap) + params.skin
        if min(self.lx, self.ly) <= params.min_box_side(amax):
            raise ValueError(f"box {self.lx} x {self.ly} too small: both sides must exceed 2 (r_c + skin) = "
                             f"{params.min_box_side(amax):.3g} for minimum images")
        self.angle = np.zeros(n)
        self.vel = np.zeros((n, 2))
        self.omega = np.zeros(n)
        self.disp = np.zeros((n, 2))
        self.qp = np.zeros(3 * n)
        self.qi = np.zeros(3 * n)
        self.qi2 = np.zeros(3 * n)  # qi two steps back (the warm start of the next solve)
        self.kn = params.kn_initial
        self.kt = params.kt_ratio * self.kn
        self.sv = np.zeros(itg.N_SV)
        self.iv = np.zeros(itg.N_IV, np.int64)
        self.sv[itg.V_D] = cfg.shear_offset
        self.sv[itg.V_GAMMA] = params.target if params.control == "rate" else 0.0
        self._n_at_order = 0
        self._steps_at_snapshot = 0
        self._work = {}
        self._set_pairs(*find_pairs(self.pos, self.radii, self.lx, self.ly, self.shear_offset,
                                    params.lub_max_gap, params.skin))
        # LF-DEM's first call: the pair update with dt = 0 (geometry, contacts, springs, lubrication)
        self._update_pairs_static()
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
    def stats(self) -> dict[str, int]:
        """Solver counters: factorisations, solves, total and last PCG iterations, candidate pairs, L blocks."""
        return {"factorizations": int(self.iv[itg.I_NFACTOR]), "solves": int(self.iv[itg.I_NSOLVE]),
                "pcg_iterations": int(self.iv[itg.I_TOTIT]), "last_iterations": int(self.iv[itg.I_LASTIT]),
                "pairs": int(self.pi.shape[0]), "l_blocks": self.chol.nnz_blocks}

    # ---------------------------------------------------------------------------------------------- internals
    def _set_pairs(self, pi: np.ndarray, pj: np.ndarray) -> None:
        m = pi.shape[0]
        self.pi = np.ascontiguousarray(pi, np.int64)
        self.pj = np.ascontiguousarray(pj, np.int64)
        self.sc = static_table(self.radii, self.pi, self.pj)
        self.nvec = np.zeros((m, 2))
        self.rr = np.zeros(m)
        self.hh = np.zeros(m)
        self.kimg = np.zeros(m, np.int64)
        self.state = np.zeros(m, np.int8)
        self.xi = np.zeros((m, 2))
        self.wrel = np.zeros((m, 2))
        self.pc = np.zeros((m, N_STEP))
        self.pce = np.zeros((m, N_STEP))  # pc with the implicit springs of the step (a workspace)
        self.mode = np.zeros(m, np.int8)
        self.frep = np.zeros(m)
        self.fspring = np.zeros((m, 4))

    def _update_pairs_static(self) -> None:
        p = self.params
        update_pairs(self.pos, self.radii, self.lx, self.ly, self.shear_offset, self.pi, self.pj, self.sc,
                     self.nvec, self.rr, self.hh, self.kimg, self.state, self.xi, self.wrel, 0.0, p.lub_max_gap,
                     p.lub_reduce_parameter, p.repulsive_length, self.kn, self.kt, p.mu, p.mu_d,
                     p.contact_relaxation_time, self.pc, self.mode, self.frep, self.fspring)

    def _new_factor(self, reorder: bool) -> None:
        perm = None if reorder else self.chol.perm
        chol = BlockCholesky(self.n, self.pi, self.pj, perm)
        if not reorder and chol.nnz_blocks > _REORDER_FILL * self._n_at_order:
            chol = BlockCholesky(self.n, self.pi, self.pj, None)
            reorder = True
        if reorder:
            self._n_at_order = chol.nnz_blocks
        self.chol = chol
        self.iv[itg.I_REFACTOR] = 1

    def _rebuild(self) -> None:
        """New candidate list at the current positions; pair states carry over (no pair update is re-run)."""
        old_key = self.pi * self.n + self.pj
        old = {k: getattr(self, k) for k in ("nvec", "rr", "hh", "kimg", "state", "xi", "wrel", "pc", "mode",
                                             "frep", "fspring")}
        pi, pj = find_pairs(self.pos, self.radii, self.lx, self.ly, self.shear_offset, self.params.lub_max_gap,
                            self.params.skin)
        self._set_pairs(pi, pj)
        new_key = self.pi * self.n + self.pj
        loc = np.searchsorted(old_key, new_key)
        loc = np.minimum(loc, max(old_key.size - 1, 0))
        hit = (old_key.size > 0) & (old_key[loc] == new_key) if old_key.size else np.zeros(new_key.size, bool)
        lost = np.setdiff1d(old_key[old["mode"] != 0], new_key)
        if lost.size:
            raise SimulationError("neighbour list lost an interacting pair", self.strain, self.step,
                                  "skin bookkeeping")
        for k, arr in old.items():
            getattr(self, k)[hit] = arr[loc[hit]]
        self.disp[:] = 0.0
        self.sv[itg.V_STRAIN_LIST] = 0.0
        self._new_factor(reorder=False)

    def _prm(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        prm = np.zeros(itg.N_PRM)
        prm[itg.P_LX], prm[itg.P_LY] = self.lx, self.ly
        prm[itg.P_GAP], prm[itg.P_DELTA], prm[itg.P_LAM] = p.lub_max_gap, p.lub_reduce_parameter, p.repulsive_length
        prm[itg.P_KN], prm[itg.P_KT], prm[itg.P_MUS], prm[itg.P_MUD] = self.kn, self.kt, p.mu, p.mu_d
        prm[itg.P_TC], prm[itg.P_SD], prm[itg.P_DISP] = p.contact_relaxation_time, p.sd_coeff, p.disp_max
        prm[itg.P_TARGET], prm[itg.P_TOL], prm[itg.P_SKIN] = p.target, p.pcg_tol, p.skin
        prm[itg.P_RLIST], prm[itg.P_MAXOV] = self._rlist, p.max_overlap
        prm[itg.P_JAM] = -math.inf if p.jam_rate is None else p.jam_rate
        prm[itg.P_STALL], prm[itg.P_AREA] = p.stall_strain_per_step, self.lx * self.ly
        prm[itg.P_DROP], prm[itg.P_FCOST] = p.precond_drop, p.factor_cost
        prm[itg.P_IMPL] = p.spring_theta if p.integrator == "implicit_springs" else 0.0  # 0: Euler
        prm[itg.P_GROW] = p.dt_growth
        iprm = np.zeros(itg.N_IPRM, np.int64)
        iprm[itg.I_CONTROL] = 1 if p.control == "stress" else 0
        iprm[itg.I_MAXIT], iprm[itg.I_REFIT], iprm[itg.I_STALLN] = p.solver_max_iter, p.refactor_iter, p.stall_steps
        return prm, iprm

    def _workspace(self) -> tuple[np.ndarray, ...]:
        """PCG vectors r, z, p, ap, the permuted solution x and right-hand side b (N, 6 lanes), loads (4, 3N)."""
        n = self.n
        if self._work.get("n") != n:
            self._work = {"n": n, "arrays": tuple(np.zeros((n, 6)) for _ in range(6)) + (np.zeros((4, 3 * n)),)}
        return self._work["arrays"]

    def _advance(self, strain_stop: float, max_steps: int = 50000) -> int:
        prm, iprm = self._prm()
        r, z, p, ap, xw, bw, fl = self._workspace()
        c = self.chol
        return itg.run_steps(self.pos, self.angle, self.radii, self.pi, self.pj, self.sc, self.nvec, self.rr,
                             self.hh, self.kimg, self.state, self.xi, self.wrel, self.pc, self.pce, self.mode,
                             self.frep, self.fspring, self.disp, fl, self.qp, self.qi, self.qi2, self.vel, self.omega,
                             c.perm, c.iperm, c.rowptr, c.col, c.slot, c.trans, c.parent, c.colptr, c.t0, c.diag,
                             c.off, c.lrow, c.lval, c.dinv, c.pcolptr, c.prow, c.pval, r, z, p, ap, xw, bw, prm,
                             iprm,
                             self.sv, self.iv, float(strain_stop), int(max_steps))

    def _raise(self, status: int) -> None:
        g = float(self.sv[itg.V_GAMMA])
        if status == itg.ST_JAMMED:
            raise JammedError(f"jammed: shear rate {g:.4g} <= {self.params.jam_rate} at target stress "
                              f"{self.params.target} (contact/repulsion stress {self.sv[itg.V_SIGMA_I]:.4g})",
                              self.strain, self.step, "shear rate")
        if status == itg.ST_STALLED:
            raise JammedError(f"stalled: mean strain per step below {self.params.stall_strain_per_step:g} over "
                              f"the last {self.params.stall_steps} steps (shear rate {g:.4g})", self.strain,
                              self.step, "strain increment")
        messages = {itg.ST_NONFINITE: ("non-finite velocity, shear rate or time step", "velocity"),
                    itg.ST_OVERLAP: (f"overlap {self.sv[itg.V_OVERLAP]:.4g} a exceeds max_overlap "
                                     f"{self.params.max_overlap}", "overlap"),
                    itg.ST_SOLVER: (f"PCG did not reach tolerance {self.params.pcg_tol:g} in "
                                    f"{self.params.solver_max_iter} iterations even after refactorising",
                                    "solver"),
                    itg.ST_NOTSPD: ("resistance matrix not positive definite", "factorisation")}
        msg, reason = messages.get(status, (f"unknown status {status}", "internal"))
        raise SimulationError(msg, self.strain, self.step, reason)

    def _adapt_stiffness(self) -> None:
        """kn_mode 'adaptive': scale kn (kt) so the max normal overlap (tangential stretch) since the last
        output approaches its target from below; increases follow the overshoot, decreases are gentle."""
        p = self.params
        changed = False
        for attr, win, target in (("kn", itg.V_OVERLAP_WIN, p.overlap_normal_target),
                                  ("kt", itg.V_STRETCH_WIN, p.overlap_tangential_target)):
            seen = float(self.sv[win])
            k = getattr(self, attr)
            if seen > target:
                k *= min(4.0, 1.1 * seen / target)
            elif seen < 0.5 * target:
                k *= 0.95
            k = max(k, p.kn_min * (1.0 if attr == "kn" else p.kt_ratio))
            if k != getattr(self, attr):
                setattr(self, attr, k)
                changed = True
        if changed:
            self.iv[itg.I_REFACTOR] = 1

    # ---------------------------------------------------------------------------------------------- public API
    def evaluate(self) -> dict[str, object]:
        """The resistance problem at the current configuration, no motion (LF-DEM's output row).

        Solves hydro, dashpot, repulsion and contact loads separately to tolerance min(1e-12, solver_tol) with a
        fresh factorisation (the stepping state is left untouched). Returns a dict in printed units:
        shear_rate, viscosity, stress (xx, xy, yy), stress_<group>, viscosity_<group>, n1 = s_xx - s_yy,
        n2 = s_yy (the vorticity normal stress is 0), pressure = -(s_xx + s_yy)/3 (LF-DEM's 3D trace),
        velocities and angular_velocities (total), max_velocity and max_angular_velocity (non-affine),
        interacting_pairs, contacts per state, min_gap (reduced), max_overlap (a).
        """
        p = self.params
        n = self.n
        c = self.chol.fresh()
        assemble(self.radii, p.sd_coeff, self.pi, self.pj, self.nvec, self.pc, self.mode, c.iperm, c.slot, c.trans,
                 c.diag, c.off)
        fl = np.zeros((4, 3 * n))
        loads(self.radii, self.pos, self.ly, self.pi, self.pj, self.nvec, self.rr, self.kimg, self.pc, self.mode,
              self.frep, self.fspring, fl)
        if not c.factor():
            raise SimulationError("resistance matrix not positive definite", self.strain, self.step,
                                  "factorisation")
        q = np.zeros((4, 3 * n))
        its = 0
        for ga, gb in ((G_HYDRO, G_DASH), (G_REP, G_CONT)):  # two lanes per solve, permuted
            b = np.concatenate([fl[ga].reshape(n, 3)[c.perm], fl[gb].reshape(n, 3)[c.perm]], axis=1)
            x = np.zeros((n, 6))
            k = c.solve(b, x, 2, min(1e-12, p.pcg_tol), 100)
            if k < 0:
                raise SimulationError("PCG failed on a fresh factorisation", self.strain, self.step, "solver")
            its = max(its, k)
            q[ga].reshape(n, 3)[c.perm] = x[:, :3]
            q[gb].reshape(n, 3)[c.perm] = x[:, 3:]
        area = self.lx * self.ly
        s6 = 6.0 * math.pi / area
        sig = {g: np.zeros(3) for g in GROUPS}
        gu_stress(self.pi, self.pj, self.nvec, self.pc, self.mode, q[G_HYDRO], sig["hydro"])
        me_stress(self.pi, self.nvec, self.pc, self.mode, 1.0, sig["hydro"])
        gu_stress(self.pi, self.pj, self.nvec, self.pc, self.mode, q[G_DASH], sig["dashpot"])
        gu_stress(self.pi, self.pj, self.nvec, self.pc, self.mode, q[G_REP], sig["repulsion"])
        repulsion_stress(self.pi, self.nvec, self.rr, self.mode, self.frep, sig["repulsion"])
        gu_stress(self.pi, self.pj, self.nvec, self.pc, self.mode, q[G_CONT], sig["contact"])
        # contact dashpot, split into its rate-proportional (with the affine flow) and rate-independent parts
        dash_p = np.zeros(3)
        contact_stress(self.pos, self.ly, self.pi, self.pj, self.nvec, self.rr, self.kimg, self.pc, self.mode,
                       self.fspring, False, q[G_HYDRO] + q[G_DASH], 1.0, dash_p)
        dash_i = np.zeros(3)
        contact_stress(self.pos, self.ly, self.pi, self.pj, self.nvec, self.rr, self.kimg, self.pc, self.mode,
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
        qna = gamma * (q[G_HYDRO] + q[G_DASH]) + q[G_REP] + q[G_CONT]
        una = qna.reshape(n, 3)
        vel = una[:, :2].copy()
        vel[:, 0] += gamma * self.pos[:, 1]
        omega = una[:, 2] - 0.5 * gamma
        inter = self.mode != 0
        counts = self._contact_counts()
        visc = {g: (float(s[1] / gamma) if gamma != 0.0 else math.nan) for g, s in sig.items()}
        out: dict[str, object] = {
            "shear_rate": float(gamma),
            "viscosity": float(total[1] / gamma) if gamma != 0.0 else math.nan,
            "stress": total,
            "n1": float(total[0] - total[2]),
            "n2": float(total[2]),
            "pressure": float(-(total[0] + total[2]) / 3.0),
            "velocities": vel,
            "angular_velocities": omega,
            "max_velocity": float(np.max(np.hypot(una[:, 0], una[:, 1]))) if n else 0.0,
            "max_angular_velocity": float(np.max(np.abs(una[:, 2]))) if n else 0.0,
            "interacting_pairs": int(inter.sum()),
            "contacts": counts,
            "min_gap": float(self.hh[inter].min()) if inter.any() else math.inf,
            "max_overlap": float(max(0.0, np.max(-self.hh * 0.5 * (self.radii[self.pi] + self.radii[self.pj]))))
            if self.pi.size else 0.0,
            "pcg_iterations": int(its),
        }
        for g in GROUPS:
            out[f"stress_{g}"] = sig[g]
            out[f"viscosity_{g}"] = visc[g]
        return out

    def _contact_counts(self) -> dict[str, int]:
        c = self.mode == MODE_CONTACT
        return {"frictionless": int(np.sum(c & (self.state == STATE_FRICTIONLESS))),
                "static": int(np.sum(c & (self.state == STATE_STATIC))),
                "sliding": int(np.sum(c & (self.state == STATE_SLIDING))),
                "total": int(np.sum(c))}

    def snapshot(self) -> Snapshot:
        """The current frame with its observables (one evaluate() call)."""
        ev = self.evaluate()
        c = (self.mode == MODE_CONTACT) & (self.state > 0)
        abar = 0.5 * (self.radii[self.pi[c]] + self.radii[self.pj[c]])
        fn = self.kn * abar * abar * np.maximum(-self.hh[c], 0.0)
        snap = Snapshot(
            strain=self.strain, time=self.time, step=self.step, n_steps=self.step - self._steps_at_snapshot,
            positions=self.pos.copy(), radii=self.radii.copy(), lx=self.lx, ly=self.ly,
            shear_offset=self.shear_offset, velocities=ev["velocities"], angular_velocities=ev["angular_velocities"],
            contact_pairs=np.column_stack([self.pi[c], self.pj[c]]), normal_force=fn,
            tangential_force=self.fspring[c, 2:4].copy(), contact_state=self.state[c].copy(),
            shear_rate=ev["shear_rate"], stress=ev["stress"],
            stress_groups={g: ev[f"stress_{g}"] for g in GROUPS}, viscosity=ev["viscosity"],
            viscosity_groups={g: ev[f"viscosity_{g}"] for g in GROUPS}, n1=ev["n1"], n2=ev["n2"],
            pressure=ev["pressure"], contact_counts=ev["contacts"], min_gap=ev["min_gap"],
            max_overlap=ev["max_overlap"], kn=self.kn, kt=self.kt,
            extra={"max_velocity": ev["max_velocity"], "interacting_pairs": ev["interacting_pairs"]},
        )
        self._steps_at_snapshot = self.step
        return snap

    def advance_to(self, strain_stop: float) -> None:
        """Step until the strain reaches ``strain_stop`` exactly (the last dt is clipped); raises SimulationError."""
        while True:
            status = self._advance(strain_stop)
            if status == itg.ST_OUTPUT:
                return
            if status == itg.ST_REBUILD:
                self._rebuild()
            elif status != itg.ST_CHUNK:
                self._raise(status)

    def run(self, strain: float, output_strain: float = 0.01) -> Iterator[Snapshot]:
        """Shear by ``strain`` more, yielding a Snapshot at the start and at every multiple of ``output_strain``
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
            if self.params.kn_mode == "adaptive":
                self._adapt_stiffness()
            self.sv[itg.V_OVERLAP_WIN] = 0.0
            self.sv[itg.V_STRETCH_WIN] = 0.0
            yield self.snapshot()
            if target >= end:
                return
            k += 1

    # ---------------------------------------------------------------------------------------------- checkpoints
    _ARRAYS = ("radii", "pos", "angle", "vel", "omega", "disp", "qp", "qi", "qi2", "sv", "iv", "pi", "pj", "sc",
               "nvec", "rr", "hh", "kimg", "state", "xi", "wrel", "pc", "mode", "frep", "fspring")

    def save_checkpoint(self, path: str | os.PathLike[str]) -> None:
        """Everything needed to resume bit-for-bit, as one .npz written atomically (temp file + os.replace)."""
        path = Path(path)
        data = {k: getattr(self, k) for k in self._ARRAYS}
        data.update({f"chol_{k}": v for k, v in self.chol.state().items()})
        meta = {"version": _CHECKPOINT_VERSION, "params": dataclasses.asdict(self.params), "lx": self.lx,
                "ly": self.ly, "kn": self.kn, "kt": self.kt, "n_at_order": self._n_at_order,
                "steps_at_snapshot": self._steps_at_snapshot}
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
    def load_checkpoint(cls, path: str | os.PathLike[str]) -> Simulation:
        """Restore a Simulation saved by save_checkpoint."""
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            if meta.get("version") != _CHECKPOINT_VERSION:
                raise ValueError(f"{path}: checkpoint version {meta.get('version')} not supported")
            sim = cls.__new__(cls)
            sim.params = Params(**meta["params"])
            for k in cls._ARRAYS:
                setattr(sim, k, f[k].copy())
            sim.chol = BlockCholesky.from_state(int(sim.radii.shape[0]),
                                                {k[5:]: f[k] for k in f.files if k.startswith("chol_")})
        sim.lx, sim.ly = float(meta["lx"]), float(meta["ly"])
        sim.kn, sim.kt = float(meta["kn"]), float(meta["kt"])
        sim._n_at_order = int(meta["n_at_order"])
        sim._steps_at_snapshot = int(meta["steps_at_snapshot"])
        amax = float(sim.radii.max())
        sim._rlist = interaction_range(amax, amax, sim.params.lub_max_gap) + sim.params.skin
        sim._work = {}
        sim.pce = np.zeros_like(sim.pc)
        return sim

    def configuration(self) -> Configuration:
        """The current configuration."""
        return Configuration(self.pos.copy(), self.radii.copy(), self.lx, self.ly, self.shear_offset)
