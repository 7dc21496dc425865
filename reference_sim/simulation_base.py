"""What the 2D Simulation and the 3D Simulation3D share: the state and its compiled-loop parameters, the run driver
(run, advance_to, the errors), the neighbour-list rebuild with its pair carry-over, the outputs (evaluate,
snapshot) around each dimension's kernels, the stiffness modes and checkpoints.

Units everywhere (LF-DEM repulsive units): lengths in the small radius a, forces in F_R, time in
t0 = 6 pi eta0 a^2 / F_R, rates in 1/t0, velocities in a/t0, printed stress in eta0/t0 = F_R/(6 pi a^2)
(6 pi times the internal stress F_R/a^2 per area in 2D, per volume in 3D, plus the solvent), viscosity in eta0.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from . import integrator as itg
from .forces import G_CONT, G_DASH, G_HYDRO, G_REP, STATE_FRICTIONLESS, STATE_SLIDING, STATE_STATIC
from .neighbours import interaction_range
from .params import Params
from .resistance import MODE_CONTACT, N_STEP, N_WORK, static_table
from .solver import BlockCholesky

GROUPS = ("hydro", "dashpot", "repulsion", "contact")
# 6: one format for both dimensions (box, dimension; 3D's solver counters in iv). 7: the same layout, a new default
# tolerance (load_checkpoint pins 6's). Still read: 6, 2D's 5 (the same arrays, the box as lx, ly) and 3D's 1
# (Simulation3D._upgrade)
_CHECKPOINT_VERSION = 7  # 7: an unset solver_tol under 2D implicit springs is IMPLICIT_TOL[2], not 1e-3
_LAYOUT_VERSION = 6  # the first version with today's arrays and meta (older ones go through _upgrade)
_EVALUATE_DROP = 0.1  # evaluate()'s incomplete preconditioner (SimulationBase._EVALUATE_INCOMPLETE)
_REORDER_FILL = 1.1  # recompute the fill-reducing order when L grows beyond this factor of its fresh size

S = TypeVar("S", bound="SimulationBase")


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


def _lookup(sorted_keys: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each of ``keys`` sits in the ascending ``sorted_keys`` (clipped to a valid index) and whether it is
    there."""
    loc = np.minimum(np.searchsorted(sorted_keys, keys), max(sorted_keys.size - 1, 0))
    hit = sorted_keys[loc] == keys if sorted_keys.size else np.zeros(keys.size, bool)
    return loc, hit


class SimulationBase:
    """LF-DEM's model (lubrication + contacts + repulsion, overdamped, Lees-Edwards shear) in ``DIM`` dimensions.

    A subclass names its kernels (``_find_pairs``, ``_update_pairs``, ``_run_steps``, ``_assemble``,
    ``_stress_kernels``: the same arguments in both dimensions, the box as its sides) and writes the few parts
    that differ: the loads' call, the solver's node graph, the velocities of a solution, the normal stresses.
    Unknowns: ``DOF`` per particle, in nodes of 3 (the solver's 3x3 blocks).
    """

    DIM: ClassVar[int]
    DOF: ClassVar[int]
    _find_pairs: ClassVar[Callable[..., Any]]
    _update_pairs: ClassVar[Callable[..., Any]]
    _run_steps: ClassVar[Callable[..., Any]]
    _assemble: ClassVar[Callable[..., Any]]
    _stress_kernels: ClassVar[tuple[Callable[..., Any], ...]]  # gu, me, repulsion and contact stress
    _snapshot_type: ClassVar[type[Snapshot]] = Snapshot
    _COST_FROM_PATTERN: ClassVar[bool] = False  # refactorisation rule: the factor's own cost (integrator.solve_lanes)
    # evaluate(): the incomplete factor (Params.preconditioner; at _EVALUATE_DROP whatever the scheme, so outputs do
    # not depend on it) and more PCG iterations instead of the exact factor; 2D N = 500: 3.2 ms against 1.8; 3D
    # N = 500: 20 ms against 104 (the exact factor's fill is 10x the matrix's), 0.03 and 0.01 cost more
    _EVALUATE_INCOMPLETE: ClassVar[bool] = False
    _ARRAYS: ClassVar[tuple[str, ...]] = (
        "radii", "pos", "vel", "omega", "disp", "qp", "qi", "qi2", "sv", "iv", "pi", "pj", "sc", "nvec", "rr", "hh",
        "kimg", "state", "xi", "wrel", "pc", "mode", "frep", "fspring")
    _PAIR_STATE = ("nvec", "rr", "hh", "kimg", "state", "xi", "wrel", "pc", "mode", "frep", "fspring")

    def __init__(self, cfg: Any, box: tuple[float, ...], params: Params) -> None:
        self.params = params
        self.box = tuple(float(s) for s in box)
        self.radii = cfg.radii.copy()
        self.pos = cfg.positions % np.array(self.box)
        amax = float(self.radii.max())
        if min(self.box) <= params.min_box_side(amax):
            raise ValueError(f"box {' x '.join(f'{s}' for s in self.box)} too small: every side must exceed "
                             f"2 (r_c + skin) = {params.min_box_side(amax):.3g} for minimum images")
        n = self.n
        self.vel = np.zeros((n, self.DIM))
        self.omega = np.zeros(n) if self.DIM == 2 else np.zeros((n, 3))
        self.disp = np.zeros((n, self.DIM))
        self.qp = np.zeros(self.DOF * n)
        self.qi = np.zeros(self.DOF * n)
        self.qi2 = np.zeros(self.DOF * n)  # qi two steps back (the warm start of the next solve)
        self.kn = params.kn_initial
        self.kt = params.kt_ratio * self.kn
        self.sv = np.zeros(itg.N_SV)
        self.iv = np.zeros(itg.N_IV, np.int64)
        self.sv[itg.V_D] = cfg.shear_offset
        self.sv[itg.V_GAMMA] = params.target if params.control == "rate" else 0.0
        self._n_at_order = 0
        self._steps_at_snapshot = 0
        self._derived()
        self._set_pairs(*self._find_pairs(self.pos, self.radii, *self.box, self.shear_offset, params.lub_max_gap,
                                          params.skin))
        # LF-DEM's first call: the pair update with dt = 0 (geometry, contacts, springs, lubrication)
        self._update_pairs_static()
        self._new_factor(reorder=True)

    def _derived(self) -> None:
        """What is not state: the pair displacement rate bound r_list and the workspace."""
        amax = float(self.radii.max())
        self._rlist = interaction_range(amax, amax, self.params.lub_max_gap) + self.params.skin
        self._work: dict[str, Any] = {}

    # ---------------------------------------------------------------------------------------------- properties
    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.radii.shape[0])

    @property
    def lx(self) -> float:
        """Box side along the flow."""
        return self.box[0]

    @property
    def ly(self) -> float:
        """Box side along the gradient."""
        return self.box[1]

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
        self.nvec = np.zeros((m, self.DIM))
        self.rr = np.zeros(m)
        self.hh = np.zeros(m)
        self.kimg = np.zeros(m, np.int64)
        self.state = np.zeros(m, np.int8)
        self.xi = np.zeros((m, self.DIM))
        self.wrel = np.zeros((m, self.DIM))
        self.pc = np.zeros((m, N_STEP))
        self.pce = np.zeros((m, N_WORK))  # pc with the implicit springs of the step (a workspace)
        self.mode = np.zeros(m, np.int8)
        self.frep = np.zeros(m)
        self.fspring = np.zeros((m, 2 * self.DIM))  # normal-spring force on i, tangential force on i

    def _update_pairs_static(self) -> None:
        p = self.params
        self._update_pairs(self.pos, self.radii, *self.box, self.shear_offset, self.pi, self.pj, self.sc, self.nvec,
                           self.rr, self.hh, self.kimg, self.state, self.xi, self.wrel, 0.0, p.lub_max_gap,
                           p.lub_reduce_parameter, p.repulsive_length, self.kn, self.kt, p.mu, p.mu_d,
                           p.contact_relaxation_time, self.pc, self.mode, self.frep, self.fspring, False)

    def _solver_graph(self) -> tuple[int, np.ndarray, np.ndarray]:
        """Nodes and node pairs of the solver's block graph (2D: the particles and the candidate pairs)."""
        return self.n, self.pi, self.pj

    def _new_factor(self, reorder: bool) -> None:
        """A BlockCholesky for the current pair list (a new fill-reducing order when asked or when the old one
        has grown the factor by more than _REORDER_FILL); the next step factorises."""
        nodes, spi, spj = self._solver_graph()
        chol = BlockCholesky(nodes, spi, spj, None if reorder else self.chol.perm)
        if not reorder and chol.nnz_blocks > _REORDER_FILL * self._n_at_order:
            chol = BlockCholesky(nodes, spi, spj, None)
            reorder = True
        if reorder:
            self._n_at_order = chol.nnz_blocks
        self.chol = chol
        self.iv[itg.I_REFACTOR] = 1

    def _rebuild(self) -> None:
        """New candidate list at the current positions; pair states carry over (no pair update is re-run)."""
        old_key = self.pi * self.n + self.pj
        old = {k: getattr(self, k) for k in self._PAIR_STATE}
        p = self.params
        self._set_pairs(*self._find_pairs(self.pos, self.radii, *self.box, self.shear_offset, p.lub_max_gap, p.skin))
        new_key = self.pi * self.n + self.pj  # both key lists ascend (find_pairs sorts its pairs)
        if not _lookup(new_key, old_key[old["mode"] != 0])[1].all():
            raise SimulationError("neighbour list lost an interacting pair", self.strain, self.step,
                                  "skin bookkeeping")
        loc, hit = _lookup(old_key, new_key)
        for k, arr in old.items():
            getattr(self, k)[hit] = arr[loc[hit]]
        self.disp[:] = 0.0
        self.sv[itg.V_STRAIN_LIST] = 0.0
        self._new_factor(reorder=False)

    def _prm(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        prm = np.zeros(itg.N_PRM)
        prm[itg.P_LX], prm[itg.P_LY] = self.box[:2]
        prm[itg.P_LZ] = self.box[2] if self.DIM == 3 else 0.0
        prm[itg.P_GAP], prm[itg.P_DELTA], prm[itg.P_LAM] = p.lub_max_gap, p.lub_reduce_parameter, p.repulsive_length
        prm[itg.P_KN], prm[itg.P_KT], prm[itg.P_MUS], prm[itg.P_MUD] = self.kn, self.kt, p.mu, p.mu_d
        prm[itg.P_TC], prm[itg.P_SD], prm[itg.P_DISP] = p.contact_relaxation_time, p.sd_coeff, p.disp_max
        prm[itg.P_TARGET], prm[itg.P_TOL], prm[itg.P_SKIN] = p.target, p.pcg_tol_for(self.DIM), p.skin
        prm[itg.P_RLIST], prm[itg.P_MAXOV] = self._rlist, p.max_overlap
        prm[itg.P_JAM] = -math.inf if p.jam_rate is None else p.jam_rate
        prm[itg.P_STALL], prm[itg.P_MEASURE] = p.stall_strain_per_step, math.prod(self.box)
        prm[itg.P_DROP] = p.precond_drop_in_force
        prm[itg.P_INCOMPLETE] = 1.0 if p.preconditioner == "incomplete" else 0.0
        prm[itg.P_FCOST], prm[itg.P_REFIT] = p.factor_cost, p.refactor_iter
        prm[itg.P_FPATTERN] = 1.0 if self._COST_FROM_PATTERN else 0.0
        prm[itg.P_IMPL] = p.spring_theta if p.integrator == "implicit_springs" else 0.0  # 0: Euler
        prm[itg.P_GROW] = p.dt_growth
        prm[itg.P_SLIDING] = itg.SLIDING_RULES[p.dt_sliding_for(self.DIM)]
        prm[itg.P_RESTICK] = 1.0 if p.restick_for(self.DIM) else 0.0
        prm[itg.P_PREDICT] = 1.0 if p.rate_solve_in_force == "predicted" else 0.0
        iprm = np.zeros(itg.N_IPRM, np.int64)
        iprm[itg.I_CONTROL] = 1 if p.control == "stress" else 0
        iprm[itg.I_MAXIT], iprm[itg.I_STALLN] = p.solver_max_iter, p.stall_steps
        return prm, iprm

    def _workspace(self) -> tuple[np.ndarray, ...]:
        """PCG vectors r, z, p, ap, the permuted solution x and right-hand side b (nodes, 6 lanes), loads
        (4, DOF N)."""
        n = self.n
        if self._work.get("n") != n:
            nodes = self.DOF // 3 * n
            self._work = {"n": n, "arrays": tuple(np.zeros((nodes, 6)) for _ in range(6))
                          + (np.zeros((4, self.DOF * n)),)}
        return self._work["arrays"]

    def _moving(self) -> tuple[np.ndarray, ...]:
        """The arrays ahead of ``radii`` in the step kernel's arguments: the positions (2D: and angles)."""
        return (self.pos,)

    def _advance(self, strain_stop: float, max_steps: int = 50000) -> int:
        prm, iprm = self._prm()
        r, z, p, ap, xw, bw, fl = self._workspace()
        c = self.chol
        return self._run_steps(*self._moving(), self.radii, self.pi, self.pj, self.sc, self.nvec, self.rr, self.hh,
                               self.kimg, self.state, self.xi, self.wrel, self.pc, self.pce, self.mode, self.frep,
                               self.fspring, self.disp, fl, self.qp, self.qi, self.qi2, self.vel, self.omega, c.perm,
                               c.iperm, c.rowptr, c.col, c.slot, c.trans, c.parent, c.colptr, c.t0, c.diag, c.off,
                               c.lrow, c.lval, c.dinv, c.pcolptr, c.prow, c.pval, r, z, p, ap, xw, bw, prm, iprm,
                               self.sv, self.iv, float(strain_stop), int(max_steps))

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
        messages = {itg.ST_NONFINITE: ("non-finite velocity, shear rate or time step", "velocity"),
                    itg.ST_OVERLAP: (f"overlap {self.sv[itg.V_OVERLAP]:.4g} a exceeds max_overlap {p.max_overlap}",
                                     "overlap"),
                    itg.ST_SOLVER: (f"PCG did not reach tolerance {p.pcg_tol_for(self.DIM):g} in {p.solver_max_iter} "
                                    "iterations even after refactorising", "solver"),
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

    # ------------------------------------------------------------------------------------- dimension-specific
    def _loads(self, fl: np.ndarray) -> None:
        """The four load groups at the current state into ``fl`` (4, DOF N)."""
        raise NotImplementedError

    def _velocities(self, una: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Total velocities and angular velocities from the non-affine solution ``una`` (N, DOF) at rate gamma,
        and the largest non-affine speed and spin."""
        raise NotImplementedError

    def _normal_stresses(self, total: np.ndarray) -> tuple[float, float, float]:
        """n1, n2 and the pressure of a printed stress."""
        raise NotImplementedError

    # ---------------------------------------------------------------------------------------------- public API
    def evaluate(self) -> dict[str, object]:
        """The resistance problem at the current configuration, no motion (LF-DEM's output row).

        Solves hydro, dashpot, repulsion and contact loads separately to tolerance min(1e-12, the PCG tolerance) on
        a fresh factorisation, exact or (_EVALUATE_INCOMPLETE) incomplete (the stepping state is left untouched).
        Returns a dict in printed units:
        shear_rate, viscosity, stress (2D: xx, xy, yy; 3D: xx, xy, yy, xz, yz, zz), stress_<group>,
        viscosity_<group>, n1, n2, pressure (the subclass's definitions), velocities and angular_velocities
        (total), max_velocity and max_angular_velocity (non-affine), interacting_pairs, contacts per state,
        min_gap (reduced), max_overlap (a), pcg_iterations.
        """
        p = self.params
        n = self.n
        nodes = self.DOF // 3 * n
        c = self.chol.fresh()
        self._assemble(self.radii, p.sd_coeff, self.pi, self.pj, self.nvec, self.pc, self.mode, c.iperm, c.slot,
                       c.trans, c.diag, c.off)
        fl = np.zeros((4, self.DOF * n))
        self._loads(fl)
        incomplete = self._EVALUATE_INCOMPLETE and p.preconditioner == "incomplete"
        if not c.factor(_EVALUATE_DROP if incomplete else 0.0, incomplete):
            raise SimulationError("resistance matrix not positive definite", self.strain, self.step, "factorisation")
        q = np.zeros((4, self.DOF * n))
        its = 0
        for ga, gb in ((G_HYDRO, G_DASH), (G_REP, G_CONT)):  # two lanes per solve, permuted node order
            b = np.concatenate([fl[ga].reshape(nodes, 3)[c.perm], fl[gb].reshape(nodes, 3)[c.perm]], axis=1)
            x = np.zeros((nodes, 6))
            k = c.solve(b, x, 2, min(1e-12, p.pcg_tol_for(self.DIM)), 200)
            if k < 0:
                raise SimulationError("PCG failed on a fresh factorisation", self.strain, self.step, "solver")
            its = max(its, k)
            q[ga].reshape(nodes, 3)[c.perm] = x[:, :3]
            q[gb].reshape(nodes, 3)[c.perm] = x[:, 3:]
        gu, me, repulsion, contact = self._stress_kernels
        ns = self.DIM * (self.DIM + 1) // 2  # stress components
        sig = {g: np.zeros(ns) for g in GROUPS}
        pairs = (self.pi, self.pj, self.nvec, self.pc, self.mode)
        gu(*pairs, q[G_HYDRO], sig["hydro"])
        me(self.pi, self.nvec, self.pc, self.mode, 1.0, sig["hydro"])
        gu(*pairs, q[G_DASH], sig["dashpot"])
        gu(*pairs, q[G_REP], sig["repulsion"])
        repulsion(self.pi, self.nvec, self.rr, self.mode, self.frep, sig["repulsion"])
        gu(*pairs, q[G_CONT], sig["contact"])
        # contact dashpot, split into its rate-proportional (with the affine flow) and rate-independent parts
        dash_p = np.zeros(ns)
        dash_i = np.zeros(ns)
        geometry = (self.pos, self.ly, self.pi, self.pj, self.nvec, self.rr, self.kimg, self.pc, self.mode,
                    self.fspring)
        contact(*geometry, False, q[G_HYDRO] + q[G_DASH], 1.0, dash_p)
        contact(*geometry, True, q[G_REP] + q[G_CONT], 0.0, dash_i)
        s6 = 6.0 * math.pi / math.prod(self.box)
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
        una = (gamma * (q[G_HYDRO] + q[G_DASH]) + q[G_REP] + q[G_CONT]).reshape(n, self.DOF)
        vel, omega, vmax, wmax = self._velocities(una, gamma)
        n1, n2, pressure = self._normal_stresses(total)
        inter = self.mode != 0
        out: dict[str, object] = {
            "shear_rate": float(gamma),
            "viscosity": float(total[1] / gamma) if gamma != 0.0 else math.nan,
            "stress": total,
            "n1": n1,
            "n2": n2,
            "pressure": pressure,
            "velocities": vel,
            "angular_velocities": omega,
            "max_velocity": vmax,
            "max_angular_velocity": wmax,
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

    def _box_fields(self) -> dict[str, float]:
        """The snapshot's box fields beyond lx and ly."""
        return {}

    def snapshot(self) -> Snapshot:
        """The current frame with its observables (one evaluate() call)."""
        ev = self.evaluate()
        c = (self.mode == MODE_CONTACT) & (self.state > 0)
        abar = 0.5 * (self.radii[self.pi[c]] + self.radii[self.pj[c]])
        snap = self._snapshot_type(
            strain=self.strain, time=self.time, step=self.step, n_steps=self.step - self._steps_at_snapshot,
            positions=self.pos.copy(), radii=self.radii.copy(), lx=self.lx, ly=self.ly, **self._box_fields(),
            shear_offset=self.shear_offset, velocities=ev["velocities"], angular_velocities=ev["angular_velocities"],
            contact_pairs=np.column_stack([self.pi[c], self.pj[c]]),
            normal_force=self.kn * abar * abar * np.maximum(-self.hh[c], 0.0),
            tangential_force=self.fspring[c, self.DIM:].copy(), contact_state=self.state[c].copy(),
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
        (and at the end). A multiple within a billionth of an interval of the start or the end is that point, so
        rounding (a resumed run's end, 1.7 + 0.02 = 1.7200000000000002) never adds a frame a few ulps from another.
        Raises SimulationError (JammedError) with the strain, step and cause if the run stops."""
        if output_strain <= 0.0:
            raise ValueError("output_strain must be > 0")
        start = self.strain
        end = start + float(strain)
        tol = 1e-9 * output_strain
        yield self.snapshot()
        k = math.floor(start / output_strain + 1e-9) + 1
        while True:
            target = k * output_strain
            if target >= end - tol:
                target = end
            if target <= self.strain + tol:
                if target >= end:
                    return
                k += 1
                continue
            self.advance_to(target)
            if self.params.kn_mode == "adaptive":
                self._adapt_stiffness()
            self.sv[itg.V_OVERLAP_WIN] = 0.0
            self.sv[itg.V_STRETCH_WIN] = 0.0
            if self.params.dt_sliding_for(self.DIM) == "previous":
                self.sv[itg.V_WPREV] = -1.0  # LF-DEM's output step: the next dt takes the current sliding speed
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
        meta = {"version": _CHECKPOINT_VERSION, "dimension": self.DIM, "params": dataclasses.asdict(self.params),
                "box": list(self.box), "kn": self.kn, "kt": self.kt, "n_at_order": self._n_at_order,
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

    _READS: ClassVar[tuple[int, ...]] = (_LAYOUT_VERSION, _CHECKPOINT_VERSION)  # the versions load_checkpoint reads

    @classmethod
    def _upgrade(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Bring an older version's arrays and meta to the current layout, in place."""

    @classmethod
    def load_checkpoint(cls: type[S], path: str | os.PathLike[str]) -> S:
        """Restore a simulation saved by save_checkpoint."""
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            version = meta.get("version")
            if meta.get("dimension", 2) != cls.DIM or version not in cls._READS:
                raise ValueError(f"{path}: not a {cls.DIM}D reference_sim checkpoint of version "
                                 f"{' or '.join(map(str, cls._READS))} (version {version}, "
                                 f"dimension {meta.get('dimension', 2)})")
            arrays = {k: f[k].copy() for k in cls._ARRAYS}
            chol = {k[5:]: f[k] for k in f.files if k.startswith("chol_")}
            if version < _LAYOUT_VERSION:
                cls._upgrade(arrays, meta)
            arrays["sv"] = np.concatenate([arrays["sv"], np.zeros(itg.N_SV - arrays["sv"].size)])  # grows at its end
            sim = cls.__new__(cls)
            # spring_theta, preconditioner, restick, dt_sliding and rate_solve came after some version-5/6 checkpoints
            # (theta 1, the thinned factor, LF-DEM's Coulomb law, the step's own sliding speed in the dt rule, qi and
            # qp solved apart)
            sim.params = Params(**{"spring_theta": 1.0, "preconditioner": "thinned", "restick": False,
                                   "dt_sliding": "current", "rate_solve": "split", **meta["params"]})
            if version < 7 and cls.DIM == 2 and sim.params.solver_tol is None and \
                    sim.params.integrator == "implicit_springs":
                sim.params = sim.params.replace(solver_tol=1e-3)  # the tolerance it ran at (version 7 changed it)
            for k, v in arrays.items():
                setattr(sim, k, v)
            sim.chol = BlockCholesky.from_state(cls.DOF // 3 * int(sim.radii.shape[0]), chol)
        sim.box = tuple(float(s) for s in meta["box"])
        sim.kn, sim.kt = float(meta["kn"]), float(meta["kt"])
        sim._n_at_order = int(meta["n_at_order"])
        sim._steps_at_snapshot = int(meta["steps_at_snapshot"])
        sim._derived()
        sim.pce = np.zeros((sim.pc.shape[0], N_WORK))
        return sim

    def params_in_force(self) -> dict[str, Any]:
        """The parameters with the defaults that depend on the dimension and scheme resolved (dt_sliding, restick,
        solver_tol, precond_drop, rate_solve): what the run used, so that an output records it whatever later
        versions make of an unset field."""
        p = self.params
        return {**dataclasses.asdict(p), "dt_sliding": p.dt_sliding_for(self.DIM), "restick": p.restick_for(self.DIM),
                "solver_tol": p.pcg_tol_for(self.DIM), "precond_drop": p.precond_drop_in_force,
                "rate_solve": p.rate_solve_in_force}

    def configuration(self) -> Any:
        """The current configuration."""
        raise NotImplementedError
