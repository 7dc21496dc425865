"""Simulation parameters (LF-DEM repulsive units: F_R = 1, small radius a = 1, time t0 = 6 pi eta0 a^2 / F_R)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

_CONTROLS = ("rate", "stress")
_KN_MODES = ("fixed", "proportional", "adaptive")
_INTEGRATORS = ("implicit_springs", "euler")
_DT_SLIDING = ("current", "previous", "none")
_PRECONDITIONERS = ("incomplete", "thinned")
_RATE_SOLVES = ("predicted", "split")


IMPLICIT_TOL = {2: 3e-3, 3: 1e-3}  # Params.pcg_tol_for under implicit springs (2D: 1e-3 up to checkpoint version 6)


@dataclass(frozen=True)
class Params:
    """All model and numerical parameters.

    Physical inputs follow LF-DEM's names and defaults. ``target`` is the printed shear rate (rate control,
    units 1/t0) or the printed shear stress (stress control, units eta0*gdot0 = F_R/(6 pi a^2)).
    """

    control: str = "rate"
    target: float = 1.0
    phi: float | None = None  # informational: area fraction of the run (configurations carry their own)
    lub_max_gap: float = 0.5  # interaction range: r < (2 + lub_max_gap)(a_i + a_j)/2
    lub_reduce_parameter: float = 1e-3  # delta: lubrication regularisation 1/(h + delta)
    repulsive_length: float = 0.05  # Debye length lambda_D in units of a
    kn: float = 1e4  # normal spring, F_R/a
    kt_ratio: float = 0.5  # kt = kt_ratio * kn
    mu: float = 1.0  # static friction coefficient
    mu_dynamic: float | None = None  # dynamic friction coefficient; None: equal to mu
    contact_relaxation_time: float = 1e-3  # t_c in t0; normal dashpot 4 kn t_c (<= 0: 1/delta)
    sd_coeff: float = 1.0  # one-body drag multiplier
    disp_max: float = 1e-3  # maximal displacement per step, units of a
    integrator: str = "implicit_springs"  # implicit_springs (contact springs at the step's end) | euler (LF-DEM's)
    spring_theta: float = 0.75  # implicit_springs: stiffness taken at theta dt (1 backward Euler, 0.5 trapezoidal)
    dt_growth: float = 1.5  # implicit_springs: a step is at most this factor longer than the previous one
    dt_sliding: str | None = None  # sliding contacts' speed in the dt rule: this step's (current) | last step's
    # (previous, LF-DEM) | none (static contacts' only); None: none in 2D under implicit springs, else current
    restick: bool | None = None  # implicit_springs: a sliding contact reversing past the Coulomb bound in a step
    # sticks; None: on, except in 2D with the sliding speed in the dt rule (restick_for)
    kn_mode: str = "fixed"  # fixed | proportional (kn = kn_per_stress * target) | adaptive
    kn_per_stress: float = 1e3  # proportional mode: kn per unit of printed target stress
    kn_min: float = 100.0  # lower bound of kn in the proportional and adaptive modes
    overlap_normal_target: float = 0.04  # adaptive mode: keep max normal overlap below this (units of a)
    overlap_tangential_target: float = 0.02  # adaptive mode: keep max tangential stretch below this
    rate_solve: str = "predicted"  # stress control, implicit springs: one solve for the velocity at the last step's
    # rate, the unit-rate solution refreshed only as far as the rate's change needs (predicted) | F_I and F_P each to
    # solver_tol (split; Euler always)
    solver_tol: float | None = None  # PCG: ||R q - F|| <= tol ||F|| for each right-hand side; None: pcg_tol
    solver_max_iter: int = 200  # PCG iterations before a fresh factorisation is forced
    refactor_iter: int = 12  # always refactorise the preconditioner after a solve needing more iterations
    factor_cost: float = 24.0  # a factorisation costs about this many PCG iterations (refactorisation rule)
    preconditioner: str = "incomplete"  # incomplete (block Cholesky dropping as it goes) | thinned (exact, then drop)
    precond_drop: float | None = None  # drop L blocks with |L_kk^-1 L_kj| below this; None: precond_drop_in_force
    skin: float = 0.4  # neighbour-list skin (units of a)
    max_overlap: float = 0.5  # blow-up guard: an overlap a_i + a_j - r above this (units of a) stops the run
    jam_rate: float | None = None  # stress control: if set, a shear rate <= jam_rate stops the run at once
    stall_steps: int = 200000  # JammedError when, over a window of this many steps, the mean strain
    stall_strain_per_step: float = 1e-8  # ... per step is below this (a crawl near shear jamming, or rate <= 0)

    def __post_init__(self) -> None:
        if self.control not in _CONTROLS:
            raise ValueError(f"control must be one of {_CONTROLS}, got {self.control!r}")
        if self.integrator not in _INTEGRATORS:
            raise ValueError(f"integrator must be one of {_INTEGRATORS}, got {self.integrator!r}")
        if self.dt_sliding is not None and self.dt_sliding not in _DT_SLIDING:
            raise ValueError(f"dt_sliding must be one of {_DT_SLIDING} or unset, got {self.dt_sliding!r}")
        if self.restick is not None and not isinstance(self.restick, bool):
            raise ValueError(f"restick must be true, false or unset, got {self.restick!r}")
        if not 0.5 <= self.spring_theta <= 1.0:
            raise ValueError("spring_theta must lie in [0.5, 1] (0.5: trapezoidal springs, 1: backward Euler)")
        if not self.dt_growth > 1.0:
            raise ValueError("dt_growth must be > 1")
        if self.kn_mode not in _KN_MODES:
            raise ValueError(f"kn_mode must be one of {_KN_MODES}, got {self.kn_mode!r}")
        if self.kn_mode == "proportional" and self.control != "stress":
            raise ValueError("kn_mode='proportional' needs stress control (kn = kn_per_stress * target stress)")
        if not 0.0 < self.lub_max_gap < 1.0:
            raise ValueError("lub_max_gap must lie in (0, 1) (tangential lubrication model)")
        if self.solver_tol is not None and not self.solver_tol > 0.0:
            raise ValueError("solver_tol must be > 0")
        if self.rate_solve not in _RATE_SOLVES:
            raise ValueError(f"rate_solve must be one of {_RATE_SOLVES}, got {self.rate_solve!r}")
        if self.preconditioner not in _PRECONDITIONERS:
            raise ValueError(f"preconditioner must be one of {_PRECONDITIONERS}, got {self.preconditioner!r}")
        if self.precond_drop is not None and not self.precond_drop >= 0.0:
            raise ValueError("precond_drop must be >= 0 (0 keeps the whole factor)")
        for name in ("lub_reduce_parameter", "repulsive_length", "kn", "disp_max", "sd_coeff"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        # Euler's limit is half as long: at 0.2 lambda_D it gave a negative shear rate at some output in 1-2 of 8
        # dense runs (phi 0.76, sigma 10), at 0.1 lambda_D in none; implicit springs in none at 0.2 lambda_D
        share, share_name = (0.2, "a fifth") if self.integrator == "implicit_springs" else (0.1, "a tenth")
        step_limit = min(share * self.repulsive_length, 0.1 * self.skin)
        if self.disp_max > step_limit:
            raise ValueError(f"disp_max {self.disp_max:g} a is too large: a step must move no particle further than "
                             f"{share_name} of the repulsion's decay length ({self.integrator}) or a tenth of the "
                             f"neighbour skin ({step_limit:g} a here; twice that gave negative viscosities); the "
                             "default is LF-DEM's 1e-3, and docs/performance_refsim.md gives the error of larger "
                             "steps")
        if self.control == "rate" and not self.target > 0.0:
            raise ValueError("rate control needs a positive target shear rate")
        if self.skin <= 0.0:
            raise ValueError("skin must be > 0")

    @property
    def mu_d(self) -> float:
        """Dynamic friction coefficient."""
        return self.mu if self.mu_dynamic is None else self.mu_dynamic

    def pcg_tol_for(self, dim: int) -> float:
        """The PCG tolerance in force in ``dim`` dimensions: ``solver_tol``, else under implicit springs 3e-3 in 2D
        and 1e-3 in 3D, and 1e-6 under Euler, whose period-2 oscillation of the contact springs amplifies solve
        errors (at 1e-3 the shear rate of oracle row e/s1 moves by 6 %). Under implicit springs the error comes
        from the time step: in 2D, over 24 windows at sigma = 1, 10 and 30, 3e-3 moves the viscosity and z from
        1e-3's by 0.01 % or less (paired means), with 16 % fewer PCG iterations; 5e-3 starts to move it, 1e-2
        moves z at sigma = 1 (docs/reference_sim.md). In 3D 3e-3 doubled the deviation of a test window from
        converged Euler (1.7 to 3.1 %), so 3D keeps 1e-3."""
        if self.solver_tol is not None:
            return self.solver_tol
        return IMPLICIT_TOL[dim] if self.integrator == "implicit_springs" else 1e-6

    @property
    def precond_drop_in_force(self) -> float:
        """The drop tolerance in force: ``precond_drop``, else 0.1 for the incomplete factor at a PCG tolerance of
        1e-3 or looser (implicit springs: half the solver's work per step of 3e-3, the same trajectories) and
        3e-3 otherwise (Euler's 1e-6, under which the springs' period-2 cycle amplifies solve errors: at 0.03 the
        shear rate of oracle row e/s1 at strain 0.05 moves 4 % from the converged solve's, at 3e-3 as little as
        with the exact factor; docs/reference_sim.md, Preconditioner)."""
        if self.precond_drop is not None:
            return self.precond_drop
        loose = min(self.pcg_tol_for(dim) for dim in IMPLICIT_TOL) >= 1e-3  # in either dimension
        return 0.1 if self.preconditioner == "incomplete" and loose else 3e-3

    @property
    def rate_solve_in_force(self) -> str:
        """``rate_solve`` where it applies (implicit springs); 'split' under Euler, which stays LF-DEM's scheme, solve
        for solve."""
        return self.rate_solve if self.integrator == "implicit_springs" else "split"

    def dt_sliding_for(self, dim: int) -> str:
        """The dt rule's sliding speed in force in ``dim`` dimensions: ``dt_sliding``, else 'none' in 2D under
        implicit springs and 'current' otherwise. A 2D sliding contact's friction force mu N s keeps its direction
        and size whatever its speed, and the implicit springs hold the static ones, so leaving the sliding speed out
        (with re-sticking, restick_for) took 13-19 % fewer steps at the same error over 56 windows (docs/
        reference_sim.md, Time step). In 3D the friction direction turns with w (leaving it out cost accuracy), and
        under Euler the sliding speed bounds the explicit springs' step."""
        if self.dt_sliding is not None:
            return self.dt_sliding
        return "none" if dim == 2 and self.integrator == "implicit_springs" else "current"

    def restick_for(self, dim: int) -> bool:
        """Whether reversing sliding contacts re-stick in ``dim`` dimensions: never under Euler (LF-DEM's law),
        else ``restick``, else on except in 2D when the dt rule takes the sliding contacts' speed. In 3D it
        corrects the sliding contacts' flip-flopping direction. In 2D, measured on the speed-against-error
        windows at sigma = 1: with the sliding speed in the rule re-sticking cost accuracy on one start set; with
        the rule leaving it out (the default), the longer slips overshoot a reversal more often and re-sticking
        is what keeps sigma = 1 accurate (docs/reference_sim.md, Time step)."""
        if self.integrator != "implicit_springs":
            return False
        if self.restick is not None:
            return self.restick
        return dim == 3 or self.dt_sliding_for(dim) == "none"

    @property
    def kn_initial(self) -> float:
        """Normal stiffness at the start of a run (the proportional mode scales it with the target)."""
        if self.kn_mode == "proportional":
            return max(self.kn_min, self.kn_per_stress * abs(self.target))
        return self.kn

    def min_box_side(self, max_radius: float) -> float:
        """Shortest box side for discs up to ``max_radius``: 2 (r_c + skin), below which the
        neighbour list's minimum images are ambiguous."""
        from .neighbours import interaction_range

        return 2.0 * (interaction_range.py_func(max_radius, max_radius, self.lub_max_gap) + self.skin)

    def replace(self, **changes: object) -> Params:
        """Copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def preset(cls, name: str, **overrides: object) -> Params:
        """Named parameter sets: ``lfdem`` (LF-DEM defaults, lambda_D = 0.05), ``paper`` (lambda_D = 0.02, mu = 1)."""
        presets: dict[str, dict[str, object]] = {
            "lfdem": {},
            "paper": {"repulsive_length": 0.02, "mu": 1.0},
        }
        if name not in presets:
            raise ValueError(f"unknown preset {name!r}; choose from {sorted(presets)}")
        return cls(**{**presets[name], **overrides})
