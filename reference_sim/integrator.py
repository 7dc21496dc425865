"""The step loop, compiled: many steps per call, no Python per step.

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
step's, grown by at most ``dt_growth`` and never longer than the matrix assumed.
"""

from __future__ import annotations

import math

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
from .solver import factorize, pcg
from .stress import xy_stress

# float parameters (prm)
(P_LX, P_LY, P_GAP, P_DELTA, P_LAM, P_KN, P_KT, P_MUS, P_MUD, P_TC, P_SD, P_DISP, P_TARGET, P_TOL, P_SKIN,
 P_RLIST, P_MAXOV, P_JAM, P_STALL, P_AREA, P_DROP, P_FCOST, P_IMPL, P_GROW) = range(24)
N_PRM = 24
# integer parameters (iprm)
I_CONTROL, I_MAXIT, I_REFIT, I_STALLN = range(4)
N_IPRM = 4
# float state (sv)
(V_STRAIN, V_TIME, V_D, V_GAMMA, V_STRAIN_LIST, V_OVERLAP_WIN, V_STRETCH_WIN, V_SIGMA_P, V_SIGMA_I,
 V_OVERLAP, V_STALL0, V_DTA) = range(12)
N_SV = 12
# integer state (iv)
I_STEP, I_REFACTOR, I_LASTIT, I_STALLC, I_NFACTOR, I_TOTIT, I_NSOLVE, I_SINCE_F, I_ITS_SINCE_F = range(9)
N_IV = 9

# status codes
ST_OUTPUT, ST_REBUILD, ST_CHUNK, ST_JAMMED, ST_STALLED, ST_NONFINITE, ST_OVERLAP, ST_SOLVER, ST_NOTSPD = range(9)


@njit(cache=True)
def solve_velocities(pos, radii, pi, pj, state, nvec, rr, kimg, pc, pce, mode, frep, fspring, fl, qp, qi, qi2,
                     perm, iperm, rowptr, col, slot, trans, parent, colptr, t0, diag, off, lrow, lval, dinv,
                     pcolptr, prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv):
    """Assemble and solve at the current configuration; sets sv[V_GAMMA] and the non-affine velocities.

    Rate control: qp <- R^{-1}(gamma F_P + F_I) (one right-hand side). Stress control: qp <- R^{-1} F_P at unit
    rate and qi <- R^{-1} F_I, then gamma from the xy stress. With implicit springs R and the loads use ``pce``,
    the coefficients ``pc`` plus dt K for dt = sv[V_DTA]. Under Euler the contact/repulsion solution oscillates
    from step to step, so qi is warm-started from its value two steps back (qi2, initial residual ~3 % against
    ~100 % from the last step); with implicit springs it is smooth and extrapolated linearly (2 qi - qi2). qp
    starts from the last step. Returns a status (ST_OUTPUT meaning success).
    """
    n = radii.shape[0]
    ly = prm[P_LY]
    if prm[P_IMPL] > 0.0 and sv[V_DTA] > 0.0:
        implicit_springs(radii, pi, pj, state, mode, pc, prm[P_KN], prm[P_KT], sv[V_DTA] * prm[P_IMPL], pce)
        pc = pce
    assemble(radii, prm[P_SD], pi, pj, nvec, pc, mode, iperm, slot, trans, diag, off)
    loads(radii, pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, fl)
    stress_control = iprm[I_CONTROL] == 1
    g = prm[P_TARGET]
    # permuted lanes: stress control lane 0 = F_I (the slower one), lane 1 = F_P
    for k in range(n):
        o = 3 * perm[k]
        for c in range(3):
            fi = fl[G_REP, o + c] + fl[G_CONT, o + c]
            fp = fl[G_HYDRO, o + c] + fl[G_DASH, o + c]
            if stress_control:
                bw[k, c] = fi
                bw[k, 3 + c] = fp
                if prm[P_IMPL] > 0.0:
                    xw[k, c] = 2.0 * qi[o + c] - qi2[o + c]
                else:
                    xw[k, c] = qi2[o + c]
                xw[k, 3 + c] = qp[o + c]
            else:
                bw[k, c] = g * fp + fi
                xw[k, c] = qp[o + c]
    nlanes = 2 if stress_control else 1
    for attempt in range(2):
        if iv[I_REFACTOR] != 0:
            if not factorize(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, prm[P_DROP], pcolptr,
                             prow, pval):
                return ST_NOTSPD
            iv[I_REFACTOR] = 0
            iv[I_NFACTOR] += 1
            iv[I_SINCE_F] = 0
            iv[I_ITS_SINCE_F] = 0
        its = pcg(n, diag, off, rowptr, col, pcolptr, prow, pval, dinv, nlanes, bw, xw, prm[P_TOL],
                  iprm[I_MAXIT], r, z, p, ap)
        iv[I_NSOLVE] += 1
        if its >= 0:
            iv[I_LASTIT] = its
            iv[I_TOTIT] += its
            iv[I_SINCE_F] += 1
            iv[I_ITS_SINCE_F] += its
            # refactorise when this solve cost more than the running average per solve since the last
            # factorisation, the factorisation itself counted as P_FCOST iterations (or past the hard cap)
            if its > iprm[I_REFIT] or its * iv[I_SINCE_F] > prm[P_FCOST] + iv[I_ITS_SINCE_F]:
                iv[I_REFACTOR] = 1
            break
        iv[I_REFACTOR] = 1
        if attempt == 1:
            return ST_SOLVER
    for k in range(n):
        o = 3 * perm[k]
        for c in range(3):
            if stress_control:
                qi2[o + c] = qi[o + c]
                qi[o + c] = xw[k, c]
                qp[o + c] = xw[k, 3 + c]
            else:
                qp[o + c] = xw[k, c]
    if stress_control:
        s6 = 6.0 * math.pi / prm[P_AREA]
        s_p, s_i = xy_stress(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, qp, qi)
        sig_p = s6 * s_p + 1.0  # the solvent adds exactly gamma to the printed xy stress
        sig_i = s6 * s_i
        sv[V_SIGMA_P] = sig_p
        sv[V_SIGMA_I] = sig_i
        sv[V_GAMMA] = (prm[P_TARGET] - sig_i) / sig_p
    else:
        sv[V_GAMMA] = prm[P_TARGET]
    return ST_OUTPUT


@njit(cache=True)
def run_steps(pos, angle, radii, pi, pj, sc, nvec, rr, hh, kimg, state, xi, wrel, pc, pce, mode, frep, fspring, disp,
              fl, qp, qi, qi2, vel, omega,
              perm, iperm, rowptr, col, slot, trans, parent, colptr, t0, diag, off, lrow, lval, dinv,
              pcolptr, prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv, strain_stop, max_steps):
    """Advance until the strain reaches ``strain_stop`` (ST_OUTPUT) or another status; at most ``max_steps``."""
    n = radii.shape[0]
    lx = prm[P_LX]
    ly = prm[P_LY]
    stress_control = iprm[I_CONTROL] == 1
    margin = prm[P_DISP] * (2.0 + prm[P_RLIST])  # what one more step can add to the pair displacement bound
    for _ in range(max_steps):
        if sv[V_STRAIN] >= strain_stop:
            return ST_OUTPUT
        st = solve_velocities(pos, radii, pi, pj, state, nvec, rr, kimg, pc, pce, mode, frep, fspring, fl, qp, qi, qi2,
                              perm, iperm, rowptr, col, slot, trans, parent, colptr, t0, diag, off, lrow, lval,
                              dinv, pcolptr, prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv)
        if st != ST_OUTPUT:
            return st
        g = sv[V_GAMMA]
        if not math.isfinite(g):
            return ST_NONFINITE
        if stress_control and g <= prm[P_JAM]:
            return ST_JAMMED
        umax = 0.0
        for k in range(n):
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
                return ST_NONFINITE
            umax = max(umax, u2)
            vel[k, 0] = ux + g * pos[k, 1]
            vel[k, 1] = uy
            omega[k] = w - 0.5 * g
        umax = math.sqrt(umax)
        wmax = relative_surface_velocity(pos, radii, ly, g, pi, pj, nvec, kimg, state, vel, omega, wrel)
        vmax = max(umax, wmax)
        dt = prm[P_DISP] / vmax if vmax > 0.0 else math.inf
        if abs(g) * dt > prm[P_DISP]:
            dt = prm[P_DISP] / abs(g)
        if prm[P_IMPL] > 0.0:
            # implicit springs: never move further than the step this matrix was built for (dta); the next
            # matrix assumes this step's length, grown by at most P_GROW (the first step, dta = 0, is Euler's)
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
        if not math.isfinite(dt):
            return ST_NONFINITE
        # move
        dgam = g * dt
        sv[V_STRAIN] = strain_stop if landed else sv[V_STRAIN] + dgam
        sv[V_TIME] += dt
        d = (sv[V_D] + g * ly * dt) % lx
        if d >= lx:
            d -= lx
        sv[V_D] = d
        dmax = 0.0
        for k in range(n):
            ux = vel[k, 0] - g * pos[k, 1]
            uy = vel[k, 1]
            disp[k, 0] += ux * dt
            disp[k, 1] += uy * dt
            dmax = max(dmax, disp[k, 0] * disp[k, 0] + disp[k, 1] * disp[k, 1])
            x = pos[k, 0] + vel[k, 0] * dt
            y = pos[k, 1] + vel[k, 1] * dt
            if y >= ly:
                y -= ly
                x -= d
            elif y < 0.0:
                y += ly
                x += d
            x = x % lx
            if x >= lx:
                x -= lx
            if y >= ly:
                y -= ly
            pos[k, 0] = x
            pos[k, 1] = y
            angle[k] += omega[k] * dt
        sv[V_STRAIN_LIST] += abs(dgam)
        iv[I_STEP] += 1
        # stalled: over a window of stall_steps steps the strain advanced less than
        # stall_steps * stall_strain_per_step (a crawl near shear jamming, or a rate <= 0)
        iv[I_STALLC] += 1
        if iv[I_STALLC] >= iprm[I_STALLN]:
            if sv[V_STRAIN] - sv[V_STALL0] < iprm[I_STALLN] * prm[P_STALL]:
                return ST_STALLED
            iv[I_STALLC] = 0
            sv[V_STALL0] = sv[V_STRAIN]
        worst = update_pairs(pos, radii, lx, ly, d, pi, pj, sc, nvec, rr, hh, kimg, state, xi, wrel, dt,
                             prm[P_GAP], prm[P_DELTA], prm[P_LAM], prm[P_KN], prm[P_KT], prm[P_MUS], prm[P_MUD],
                             prm[P_TC], pc, mode, frep, fspring)
        sv[V_OVERLAP] = worst
        if worst > sv[V_OVERLAP_WIN]:
            sv[V_OVERLAP_WIN] = worst
        for q in range(pi.shape[0]):
            if state[q] >= STATE_STATIC:
                s = math.sqrt(xi[q, 0] * xi[q, 0] + xi[q, 1] * xi[q, 1])
                if s > sv[V_STRETCH_WIN]:
                    sv[V_STRETCH_WIN] = s
        if worst > prm[P_MAXOV]:
            return ST_OVERLAP
        bound = 2.0 * math.sqrt(dmax) + sv[V_STRAIN_LIST] * prm[P_RLIST]
        if bound > prm[P_SKIN] - margin:
            return ST_REBUILD
        if landed:
            return ST_OUTPUT
    return ST_CHUNK
