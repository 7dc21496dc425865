"""The step loop, compiled: many steps per call, no Python per step; and the parts of a step that do not depend on
the dimension, which the 3D loop (integrator_3d.run_steps_3d) shares.

Each step: assemble R and the loads at the current configuration, solve (PCG preconditioned by a possibly
older factorisation, warm-started), fix the shear rate (stress control: gamma = (sigma* - sigma_I)/sigma_P),
pick dt, move, and update the pairs. The loop returns to Python at the output strain, when the neighbour list
needs rebuilding, or when something went wrong (status codes below).

Two schemes (Params.integrator). ``euler`` is LF-DEM's explicit Euler (integration_method 0). Its stiff
contact springs sit at the explicit stability limit: the dt rule dt = disp_max / max(|U|, |w|) settles where
the static contacts' tangential stretch flips sign every step, so most steps are spent on that oscillation
and its amplitude biases the stresses. ``implicit_springs`` solves (R + theta dt K) q = F, the springs'
stiffness K taken at theta dt into the step (Params.spring_theta: 1 the step's end, backward Euler; 0.5 its
middle, trapezoidal, second order but undamped; forces.implicit_springs): the oscillation is gone, dt follows
the sliding and particle speeds, and the matrix is built for dt before it is known, so dt is the previous
step's, grown by at most ``dt_growth`` and never longer than the matrix assumed. The rule's sliding speed is the
step's own (Params.dt_sliding 'current'), as LF-DEM takes it the previous step's ('previous'), or left out for the
sliding contacts ('none', 2D implicit springs' default: their friction force mu N s does not depend on |w|; with
re-sticking it took 13-19 % fewer steps at the same error over 56 windows, docs/reference_sim.md; rule_speed).

The state layout (prm, iprm, sv, iv) and the status codes are the same in 2D and 3D. Unknowns come in nodes of
3 (2D: one per particle, (U_x, U_y, Omega_z); 3D: two, U and Omega): the loads are (4, 3 nodes) and the
solver's permuted lanes (nodes, 6) in both.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .forces import (
    G_CONT,
    G_DASH,
    G_HYDRO,
    G_REP,
    STATE_STATIC,
    implicit_springs,
    loads,
    relative_surface_velocity,
    update_pairs,
)
from .resistance import assemble
from .solver import factor_preconditioner, pcg, relative_thresholds
from .stress import xy_stress

# float parameters (prm); P_LZ is 3D's, P_MEASURE the box's area (2D) or volume (3D); the refactorisation rule's
# factorisation cost P_FCOST and hard cap P_REFIT in PCG iterations, raised to the factor's own estimated cost and
# a tenth of it where P_FPATTERN > 0 (3D); P_INCOMPLETE > 0: the incomplete factorisation, priced by its own work;
# P_RESTICK > 0: reversing sliding contacts stick (Params.restick, implicit springs only); P_PREDICT > 0: stress
# control solves at the predicted rate (Params.rate_solve 'predicted', implicit springs only)
(P_LX, P_LY, P_LZ, P_GAP, P_DELTA, P_LAM, P_KN, P_KT, P_MUS, P_MUD, P_TC, P_SD, P_DISP, P_TARGET, P_TOL, P_SKIN,
 P_RLIST, P_MAXOV, P_JAM, P_STALL, P_MEASURE, P_DROP, P_FCOST, P_REFIT, P_FPATTERN, P_IMPL, P_GROW, P_SLIDING,
 P_INCOMPLETE, P_RESTICK, P_PREDICT) = range(31)
N_PRM = 31
# the dt rule's sliding speed (prm[P_SLIDING], by Params.dt_sliding's value)
SLIDING_CURRENT, SLIDING_PREVIOUS, SLIDING_NONE = 0.0, 1.0, 2.0
SLIDING_RULES = {"current": SLIDING_CURRENT, "previous": SLIDING_PREVIOUS, "none": SLIDING_NONE}
# integer parameters (iprm)
I_CONTROL, I_MAXIT, I_STALLN = range(3)
N_IPRM = 3
# float state (sv); it grows at its end only (V_WPREV came after the first version-6 checkpoints, whose shorter sv
# load_checkpoint pads with zeros)
(V_STRAIN, V_TIME, V_D, V_GAMMA, V_STRAIN_LIST, V_OVERLAP_WIN, V_STRETCH_WIN, V_SIGMA_P, V_SIGMA_I,
 V_OVERLAP, V_STALL0, V_DTA, V_WPREV, V_FWORK, V_GPRED, V_DGAM, V_BOUND, V_BOUND_P, V_RES_P) = range(19)
N_SV = 19
# integer state (iv)
I_STEP, I_REFACTOR, I_LASTIT, I_STALLC, I_NFACTOR, I_TOTIT, I_NSOLVE, I_SINCE_F, I_ITS_SINCE_F = range(9)
N_IV = 9

# status codes (ST_OK: within a step, go on)
(ST_OUTPUT, ST_REBUILD, ST_CHUNK, ST_JAMMED, ST_STALLED, ST_NONFINITE, ST_OVERLAP, ST_SOLVER, ST_NOTSPD,
 ST_OK) = range(10)


@njit(cache=True)
def exact_factor_work(colptr):
    """The exact factor's work in 3x3 block products, sum_j c_j (c_j + 1)/2 (c_j the off-diagonal blocks of column j
    of L, ``colptr``)."""
    s = 0.0
    for j in range(colptr.shape[0] - 1):
        c = float(colptr[j + 1] - colptr[j])
        s += c * (c + 1.0) / 2.0
    return s


@njit(cache=True)
def factor_cost_estimate(work, n_off, pcolptr):
    """A factorisation's cost in PCG iterations, from flop counts: 27 flops for each of its ``work`` 3x3 block
    products (factorize's count, or exact_factor_work) against 36 (matrix blocks ``n_off`` + preconditioner
    blocks + nodes) for one two-lane iteration. The 2D default factor_cost (24) is measured for the 2D fill; in
    3D the fill per column is 5-10x larger and the measured ratio grows from 18 (N = 100) to 215 (N = 500); the
    exact factor's estimate gives 26 and 280."""
    n = pcolptr.shape[0] - 1
    return 27.0 * work / (36.0 * (n_off + pcolptr[n] + n))


@njit(cache=True)
def solve_coefficients(radii, pi, pj, state, mode, pc, pce, xi, prm, sv):
    """The pair coefficients of the step's matrix and loads: ``pc`` under Euler and on the first implicit step,
    else ``pce`` = pc plus theta dt K for the dt the matrix assumes (sv[V_DTA])."""
    if prm[P_IMPL] > 0.0 and sv[V_DTA] > 0.0:
        implicit_springs(radii, pi, pj, state, mode, pc, prm[P_KN], prm[P_KT], sv[V_DTA] * prm[P_IMPL], xi,
                         pce)
        return pce
    return pc


@njit(cache=True)
def predicts_rate(prm, iprm):
    """Whether the step solves at the predicted rate (stress control with Params.rate_solve 'predicted' in force)."""
    return iprm[I_CONTROL] == 1 and prm[P_PREDICT] > 0.0


@njit(cache=True)
def solve_lanes(fl, qp, qi, qi2, perm, rowptr, col, parent, colptr, t0, diag, off, lrow, lval, dinv, pcolptr, prow,
                pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv):
    """Solve the assembled R (diag, off) for the loads ``fl``: qp <- R^{-1}(gamma F_P + F_I) under rate control
    (one right-hand side); under stress control qp <- R^{-1} F_P at unit rate and qi <- R^{-1} F_I.

    Stress control, implicit springs, Params.rate_solve 'predicted' (prm[P_PREDICT] > 0): lane 0 solves for the
    whole velocity at the predicted rate, the last step's g~ (R q~ = g~ F_P + F_I, from g~ qp + 2 qi - qi2: qi is
    smooth and extrapolated linearly), to tol ||b_0||, and qi = q~ - g~ qp. Lane 1 (qp, from the last step) only
    has to be good enough for the correction (g - g~) qp that the true rate g brings: its residual, times |g - g~|,
    adds to q's. So lane 1 stops at tol ||b_0|| / (2 |dg|), dg the last step's g - g~ (never below tol ||F_P||);
    refine_rate_lane checks the bound once g is known. Mostly lane 1 is already there, and the step costs one lane
    instead of two.

    Stress control otherwise ('split'; Euler, LF-DEM's scheme, always): qi (lane 0) and qp (lane 1) are solved each
    to tol ||F||. Under Euler the contact/repulsion solution oscillates from step to step, so qi is warm-started
    from its value two steps back (qi2, initial residual ~3 % against ~100 % from the last step); with implicit
    springs it is extrapolated (2 qi - qi2).

    The solve is solve_refactoring's: the preconditioner is refactorised when a solve cost more than the running
    average per solve since the last factorisation, the factorisation counted as prm[P_FCOST] iterations (3D: or
    its estimated cost; incomplete: its own work, sv[V_FWORK]), or more than prm[P_REFIT] (3D and incomplete: or
    a tenth of that cost; _count_solve); a failed solve is retried once on a fresh factorisation. An incomplete
    factorisation that breaks down is replaced by the exact one. Returns ST_OK, ST_SOLVER or ST_NOTSPD.
    """
    n = perm.shape[0]
    stress_control = iprm[I_CONTROL] == 1
    predicted = predicts_rate(prm, iprm)
    extrapolate = prm[P_IMPL] > 0.0
    g = sv[V_GAMMA] if predicted else prm[P_TARGET]
    # permuted lanes: stress control lane 0 = F_I or the predicted-rate load (the slower one), lane 1 = F_P
    for k in range(n):
        o = 3 * perm[k]
        for c in range(3):
            fi = fl[G_REP, o + c] + fl[G_CONT, o + c]
            fp = fl[G_HYDRO, o + c] + fl[G_DASH, o + c]
            if stress_control:
                bw[k, c] = g * fp + fi if predicted else fi
                bw[k, 3 + c] = fp
                xi0 = 2.0 * qi[o + c] - qi2[o + c] if extrapolate else qi2[o + c]
                xw[k, c] = g * qp[o + c] + xi0 if predicted else xi0
                xw[k, 3 + c] = qp[o + c]
            else:
                bw[k, c] = g * fp + fi
                xw[k, c] = qp[o + c]
    nlanes = 2 if stress_control else 1
    thresh = relative_thresholds(bw, nlanes, prm[P_TOL], np.zeros(2))
    if predicted:
        sv[V_GPRED] = g
        sv[V_BOUND] = thresh[0]
        sv[V_BOUND_P] = thresh[1]
        if sv[V_DGAM] > 0.0:
            thresh[1] = max(thresh[1], 0.5 * thresh[0] / sv[V_DGAM])
    res = np.zeros(2)
    st = solve_refactoring(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, pcolptr, prow, pval,
                           nlanes, bw, xw, thresh, r, z, p, ap, res, prm, iprm, sv, iv)
    if st != ST_OK:
        return st
    sv[V_RES_P] = res[1]
    for k in range(n):
        o = 3 * perm[k]
        for c in range(3):
            if stress_control:
                qi2[o + c] = qi[o + c]
                qi[o + c] = xw[k, c] - g * xw[k, 3 + c] if predicted else xw[k, c]
                qp[o + c] = xw[k, 3 + c]
            else:
                qp[o + c] = xw[k, c]
    return ST_OK


@njit(cache=True)
def solve_refactoring(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, pcolptr, prow, pval, nlanes,
                      bw, xw, thresh, r, z, p, ap, res, prm, iprm, sv, iv):
    """PCG on the lanes of bw from xw to ``thresh`` (residual norms into ``res``), factorising first when due. A
    failed solve is retried once on a fresh factorisation (the exact one, where the preconditioner is
    incomplete). Counts the solve for the refactorisation rule (_count_solve). Returns ST_OK, ST_SOLVER or
    ST_NOTSPD."""
    for attempt in range(2):
        if iv[I_REFACTOR] != 0:
            incomplete = prm[P_INCOMPLETE] > 0.0 and attempt == 0  # a retry takes the exact factor
            work = factor_preconditioner(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, prm[P_DROP],
                                         pcolptr, prow, pval, incomplete)
            if work < 0:
                return ST_NOTSPD
            sv[V_FWORK] = work
            iv[I_REFACTOR] = 0
            iv[I_NFACTOR] += 1
            iv[I_SINCE_F] = 0
            iv[I_ITS_SINCE_F] = 0
        its = pcg(n, diag, off, rowptr, col, pcolptr, prow, pval, dinv, nlanes, bw, xw, thresh, iprm[I_MAXIT],
                  r, z, p, ap, res)
        iv[I_NSOLVE] += 1
        if its >= 0:
            _count_solve(its, off, pcolptr, colptr, prm, sv, iv)
            return ST_OK
        iv[I_REFACTOR] = 1
    return ST_SOLVER


@njit(cache=True)
def _count_solve(its, off, pcolptr, colptr, prm, sv, iv):
    """Count a converged solve of ``its`` iterations and decide whether the next step refactorises."""
    iv[I_LASTIT] = its
    iv[I_TOTIT] += its
    iv[I_SINCE_F] += 1
    iv[I_ITS_SINCE_F] += its
    cost = prm[P_FCOST]
    cap = prm[P_REFIT]
    if prm[P_INCOMPLETE] > 0.0:
        cost = factor_cost_estimate(sv[V_FWORK], off.shape[0], pcolptr)
        cap = max(cap, 0.1 * cost)
    elif prm[P_FPATTERN] > 0.0:
        cost = max(cost, factor_cost_estimate(exact_factor_work(colptr), off.shape[0], pcolptr))
        cap = max(cap, 0.1 * cost)
    if its > cap or its * iv[I_SINCE_F] > cost + iv[I_ITS_SINCE_F]:
        iv[I_REFACTOR] = 1


@njit(cache=True)
def refine_rate_lane(qp, qi, perm, rowptr, col, parent, colptr, t0, diag, off, lrow, lval, dinv, pcolptr, prow, pval,
                     r, z, p, ap, xw, bw, prm, iprm, sv, iv):
    """After the shear rate g of a predicted-rate solve (solve_lanes): the unit-rate lane's residual r_P adds
    (g - g~) r_P to the residual of q = q~ + (g - g~) qp. Where that exceeds the bound of lane 0, re-solve qp until
    it does not (and not below tol ||F_P||) and rebuild qi = q~ - g~ qp. Returns (status, re-solved: the caller
    recomputes the shear rate)."""
    if not predicts_rate(prm, iprm):
        return ST_OK, False
    dg = abs(sv[V_GAMMA] - sv[V_GPRED])
    sv[V_DGAM] = dg
    if dg * sv[V_RES_P] <= sv[V_BOUND]:
        return ST_OK, False
    n = perm.shape[0]
    thresh = np.array([math.inf, max(sv[V_BOUND_P], sv[V_BOUND] / dg)])
    res = np.zeros(2)
    st = solve_refactoring(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, pcolptr, prow, pval, 2,
                           bw, xw, thresh, r, z, p, ap, res, prm, iprm, sv, iv)
    if st != ST_OK:
        return st, False
    sv[V_RES_P] = res[1]
    g = sv[V_GPRED]
    for k in range(n):
        o = 3 * perm[k]
        for c in range(3):
            qp[o + c] = xw[k, 3 + c]
            qi[o + c] = xw[k, c] - g * xw[k, 3 + c]
    return ST_OK, True


@njit(cache=True)
def set_shear_rate(s_p, s_i, prm, iprm, sv):
    """sv[V_GAMMA]: the target under rate control; under stress control (sigma* - sigma_I)/sigma_P from the xy
    stresslet sums of the unit-rate and rate-independent solutions (s_p, s_i; the solvent adds exactly gamma).
    Returns ST_OK, ST_NONFINITE or ST_JAMMED (a rate at or below jam_rate)."""
    stress_control = iprm[I_CONTROL] == 1
    if stress_control:
        s6 = 6.0 * math.pi / prm[P_MEASURE]
        sig_p = s6 * s_p + 1.0
        sig_i = s6 * s_i
        sv[V_SIGMA_P] = sig_p
        sv[V_SIGMA_I] = sig_i
        sv[V_GAMMA] = (prm[P_TARGET] - sig_i) / sig_p
    else:
        sv[V_GAMMA] = prm[P_TARGET]
    g = sv[V_GAMMA]
    if not math.isfinite(g):
        return ST_NONFINITE
    if stress_control and g <= prm[P_JAM]:
        return ST_JAMMED
    return ST_OK


@njit(cache=True)
def rule_speed(umax, w_static, w_sliding, prm, sv):
    """The dt rule's speed max(|U_na|, w), NaN if ``umax`` is. By prm[P_SLIDING] (Params.dt_sliding), w is this
    step's largest |w| over the frictional contacts (SLIDING_CURRENT), over the static ones only (SLIDING_NONE),
    or LF-DEM's (SLIDING_PREVIOUS): the previous step's, taken after its move over the contacts still frictional
    (sv[V_WPREV], remember_sliding_speed), unless sv[V_WPREV] < 0, set at an output (LF-DEM's output step, dt = 0,
    recomputes it from the velocities at the output configuration)."""
    if not math.isfinite(umax):
        return math.nan
    mode = prm[P_SLIDING]
    if mode == SLIDING_NONE:
        return max(umax, w_static)
    if mode == SLIDING_PREVIOUS and sv[V_WPREV] >= 0.0:
        return max(umax, sv[V_WPREV])
    return max(umax, w_static, w_sliding)


@njit(cache=True)
def remember_sliding_speed(state, wrel, prm, sv):
    """With SLIDING_PREVIOUS, after the pair update: the largest |w| over the frictional contacts, the sliding speed
    of the next step's dt rule, as LF-DEM updates it with the interactions: this step's w for a contact that was in
    contact during the step, and for one that has just formed the w it had when it was last in contact (none, 0,
    since it came within the interaction range; forces.relative_surface_velocity keeps it)."""
    if prm[P_SLIDING] == SLIDING_PREVIOUS:
        w2 = 0.0
        for p in range(state.shape[0]):
            if state[p] >= STATE_STATIC:
                s = 0.0
                for c in range(wrel.shape[1]):
                    s += wrel[p, c] * wrel[p, c]
                w2 = max(w2, s)
        sv[V_WPREV] = math.sqrt(w2)


@njit(cache=True)
def step_length(vmax, g, strain_stop, prm, sv):
    """(dt, landed): LF-DEM's rule dt = disp_max / max(|U|, |w|) (``vmax``), at most disp_max/|gamma|; with
    implicit springs never longer than the step the matrix was built for (sv[V_DTA]), whose next value is this
    rule's dt, grown by at most P_GROW over the last (the first step, V_DTA = 0, is Euler's); clipped to land on
    ``strain_stop``."""
    dt = prm[P_DISP] / vmax if vmax > 0.0 else math.inf
    if abs(g) * dt > prm[P_DISP]:
        dt = prm[P_DISP] / abs(g)
    if prm[P_IMPL] > 0.0:
        dta = sv[V_DTA]
        if dta > 0.0:
            sv[V_DTA] = min(dt, dta * prm[P_GROW])
            dt = min(dt, dta)
        else:
            sv[V_DTA] = dt
    landed = False
    if g > 0.0 and g * dt >= strain_stop - sv[V_STRAIN]:
        dt = (strain_stop - sv[V_STRAIN]) / g
        landed = True
    return dt, landed


@njit(cache=True)
def move(vmax, g, strain_stop, pos, vel, disp, prm, iprm, sv, iv):
    """The step's motion for the largest speed ``vmax`` (step_length): strain, time and the Lees-Edwards offset D;
    r += v dt (total velocities) with the Lees-Edwards wrap in y (x -+ D) and periodic x (and z in 3D); the
    non-affine displacements since the last rebuild; the step and stall counters. Returns (status, dt, the largest
    squared displacement since the rebuild, landed on ``strain_stop``); the status is ST_NONFINITE (nothing
    moved) for a speed or dt that is not finite, ST_STALLED when over a window of stall_steps steps the strain
    advanced less than stall_steps * stall_strain_per_step (a crawl near shear jamming, or a rate <= 0), else
    ST_OK."""
    if not math.isfinite(vmax):
        return ST_NONFINITE, 0.0, 0.0, False
    dt, landed = step_length(vmax, g, strain_stop, prm, sv)
    if not math.isfinite(dt):
        return ST_NONFINITE, dt, 0.0, landed
    lx = prm[P_LX]
    ly = prm[P_LY]
    dgam = g * dt
    sv[V_STRAIN] = strain_stop if landed else sv[V_STRAIN] + dgam
    sv[V_TIME] += dt
    d = (sv[V_D] + g * ly * dt) % lx
    if d >= lx:
        d -= lx
    sv[V_D] = d
    dmax = 0.0
    for k in range(pos.shape[0]):
        s = 0.0
        for c in range(pos.shape[1]):
            disp[k, c] += (vel[k, c] - g * pos[k, 1] if c == 0 else vel[k, c]) * dt
            s += disp[k, c] * disp[k, c]
        dmax = max(dmax, s)
        x = pos[k, 0] + vel[k, 0] * dt
        y = pos[k, 1] + vel[k, 1] * dt
        if y >= ly:
            y -= ly
            x -= d
        elif y < 0.0:
            y += ly
            x += d
        x = x % lx
        pos[k, 0] = x - lx if x >= lx else x
        pos[k, 1] = y - ly if y >= ly else y
        if pos.shape[1] == 3:
            zk = (pos[k, 2] + vel[k, 2] * dt) % prm[P_LZ]
            pos[k, 2] = zk - prm[P_LZ] if zk >= prm[P_LZ] else zk
    sv[V_STRAIN_LIST] += abs(dgam)
    iv[I_STEP] += 1
    iv[I_STALLC] += 1
    if iv[I_STALLC] >= iprm[I_STALLN]:
        if sv[V_STRAIN] - sv[V_STALL0] < iprm[I_STALLN] * prm[P_STALL]:
            return ST_STALLED, dt, dmax, landed
        iv[I_STALLC] = 0
        sv[V_STALL0] = sv[V_STRAIN]
    return ST_OK, dt, dmax, landed


@njit(cache=True)
def end_step(worst, state, xi, dmax, landed, prm, sv):
    """After the pair update: the overlap (``worst``) and the largest overlap and tangential stretch since the last
    output (kn_mode 'adaptive'); ST_OVERLAP past max_overlap, ST_REBUILD when the displacement bound may let a pair
    through the skin within one more step, ST_OUTPUT when the step landed on the output strain, else ST_OK."""
    sv[V_OVERLAP] = worst
    if worst > sv[V_OVERLAP_WIN]:
        sv[V_OVERLAP_WIN] = worst
    for q in range(state.shape[0]):
        if state[q] >= STATE_STATIC:
            s2 = 0.0
            for c in range(xi.shape[1]):
                s2 += xi[q, c] * xi[q, c]
            s = math.sqrt(s2)
            if s > sv[V_STRETCH_WIN]:
                sv[V_STRETCH_WIN] = s
    if worst > prm[P_MAXOV]:
        return ST_OVERLAP
    margin = prm[P_DISP] * (2.0 + prm[P_RLIST])  # what one more step can add to the pair displacement bound
    if 2.0 * math.sqrt(dmax) + sv[V_STRAIN_LIST] * prm[P_RLIST] > prm[P_SKIN] - margin:
        return ST_REBUILD
    return ST_OUTPUT if landed else ST_OK


@njit(cache=True)
def shear_rate(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, qp, qi, prm, iprm, sv):
    """set_shear_rate with the 2D xy stresslet sums (stress control)."""
    s_p = s_i = 0.0
    if iprm[I_CONTROL] == 1:
        s_p, s_i = xy_stress(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, qp, qi)
    return set_shear_rate(s_p, s_i, prm, iprm, sv)


@njit(cache=True)
def velocities(pos, radii, ly, g, pi, pj, nvec, kimg, state, qp, qi, stress_control, vel, omega, wrel):
    """Total velocities and spins at rate g from the solution (q = g qp + qi under stress control) and the
    contacts' relative surface velocities; returns the largest |U_na| and the largest |w| of the static and of the
    sliding contacts (rule_speed), NaN if a velocity is not finite."""
    umax = 0.0
    for k in range(pos.shape[0]):
        if stress_control:
            ux = g * qp[3 * k] + qi[3 * k]
            uy = g * qp[3 * k + 1] + qi[3 * k + 1]
            w = g * qp[3 * k + 2] + qi[3 * k + 2]
        else:
            ux = qp[3 * k]
            uy = qp[3 * k + 1]
            w = qp[3 * k + 2]
        u2 = ux * ux + uy * uy
        if not math.isfinite(u2 + w):
            return math.nan, math.nan, math.nan
        umax = max(umax, u2)
        vel[k, 0] = ux + g * pos[k, 1]
        vel[k, 1] = uy
        omega[k] = w - 0.5 * g
    w_static, w_sliding = relative_surface_velocity(pos, radii, ly, g, pi, pj, nvec, kimg, state, vel, omega, wrel)
    return math.sqrt(umax), w_static, w_sliding


@njit(cache=True)
def run_steps(pos, angle, radii, pi, pj, sc, nvec, rr, hh, kimg, state, xi, wrel, pc, pce, mode, frep, fspring, disp,
              fl, qp, qi, qi2, vel, omega,
              perm, iperm, rowptr, col, slot, trans, parent, colptr, t0, diag, off, lrow, lval, dinv,
              pcolptr, prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv, strain_stop, max_steps):
    """Advance until the strain reaches ``strain_stop`` (ST_OUTPUT) or another status; at most ``max_steps``."""
    ly = prm[P_LY]
    stress_control = iprm[I_CONTROL] == 1
    for _ in range(max_steps):
        if sv[V_STRAIN] >= strain_stop:
            return ST_OUTPUT
        pcs = solve_coefficients(radii, pi, pj, state, mode, pc, pce, xi, prm, sv)
        assemble(radii, prm[P_SD], pi, pj, nvec, pcs, mode, iperm, slot, trans, diag, off)
        loads(radii, pos, ly, pi, pj, nvec, rr, kimg, pcs, mode, frep, fspring, fl)
        st = solve_lanes(fl, qp, qi, qi2, perm, rowptr, col, parent, colptr, t0, diag, off, lrow, lval, dinv, pcolptr,
                         prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv)
        if st == ST_OK:
            st = shear_rate(pos, ly, pi, pj, nvec, rr, kimg, pcs, mode, frep, fspring, qp, qi, prm, iprm, sv)
        if st == ST_OK:
            st, again = refine_rate_lane(qp, qi, perm, rowptr, col, parent, colptr, t0, diag, off, lrow, lval, dinv,
                                         pcolptr, prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv)
            if again:
                st = shear_rate(pos, ly, pi, pj, nvec, rr, kimg, pcs, mode, frep, fspring, qp, qi, prm, iprm, sv)
        if st != ST_OK:
            return st
        g = sv[V_GAMMA]
        umax, w_static, w_sliding = velocities(pos, radii, ly, g, pi, pj, nvec, kimg, state, qp, qi, stress_control,
                                               vel, omega, wrel)
        st, dt, dmax, landed = move(rule_speed(umax, w_static, w_sliding, prm, sv), g, strain_stop, pos, vel, disp,
                                    prm, iprm, sv, iv)
        if st == ST_NONFINITE:
            return st
        for k in range(angle.shape[0]):
            angle[k] += omega[k] * dt
        if st == ST_OK:
            worst = update_pairs(pos, radii, prm[P_LX], ly, sv[V_D], pi, pj, sc, nvec, rr, hh, kimg, state, xi, wrel,
                                 dt, prm[P_GAP], prm[P_DELTA], prm[P_LAM], prm[P_KN], prm[P_KT], prm[P_MUS],
                                 prm[P_MUD], prm[P_TC], pc, mode, frep, fspring, prm[P_RESTICK] > 0.0)
            remember_sliding_speed(state, wrel, prm, sv)
            st = end_step(worst, state, xi, dmax, landed, prm, sv)
        if st != ST_OK:
            return st
    return ST_CHUNK
