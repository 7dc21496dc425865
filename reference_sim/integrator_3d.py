"""The 3D step loop, compiled: the 2D loop's step (integrator.py) with the 3D assembly, loads, stresses, velocities
and pair update; the state layout, status codes, solve and refactorisation rule, both schemes (``euler`` and
``implicit_springs``), the dt rule, the move and the bookkeeping are integrator.py's.

The implicit springs' stiffness is forces.implicit_springs': the 3D resistance tensors (resistance_3d) take the
same pair coefficients, so XA += kn abar dt is kn abar (n.du)^2 and the YA, YB, YC terms are kt abar |w|^2 for
the 3D relative surface velocity w = (I - nn)(u_j - u_i) - (a_i Omega_i + a_j Omega_j) x n. A sliding contact
keeps only the part across its friction direction s: the assembly, the loads and the stresslet take back the
rank-one g (s.w)^2 (resistance_3d._subtract_along_slip, forces_3d.along_slip_force).
"""

from __future__ import annotations

import math

from numba import njit

from .forces_3d import loads_3d, relative_surface_velocity_3d, update_pairs_3d
from .integrator import (
    I_CONTROL,
    P_DELTA,
    P_GAP,
    P_KN,
    P_KT,
    P_LAM,
    P_LX,
    P_LY,
    P_LZ,
    P_MUD,
    P_MUS,
    P_RESTICK,
    P_SD,
    P_TC,
    ST_CHUNK,
    ST_OK,
    ST_OUTPUT,
    V_D,
    V_GAMMA,
    V_STRAIN,
    end_step,
    move,
    refine_rate_lane,
    remember_sliding_speed,
    rule_speed,
    set_shear_rate,
    solve_coefficients,
    solve_lanes,
)
from .resistance_3d import assemble_3d
from .stress_3d import shear_stress_3d


@njit(cache=True)
def shear_rate_3d(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, qp, qi, prm, iprm, sv):
    """integrator.set_shear_rate with the 3D xy stresslet sums (stress control)."""
    s_p = s_i = 0.0
    if iprm[I_CONTROL] == 1:
        s_p, s_i = shear_stress_3d(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, qp, qi)
    return set_shear_rate(s_p, s_i, prm, iprm, sv)


@njit(cache=True)
def velocities_3d(pos, radii, ly, g, pi, pj, nvec, kimg, state, qp, qi, stress_control, vel, omega, wrel):
    """Total velocities and angular velocities (N, 3) at rate g from the solution (q = g qp + qi under stress
    control) and the contacts' relative surface velocities; returns the largest |U_na| and the largest |w| of the
    static and of the sliding contacts (rule_speed), NaN if a velocity is not finite."""
    umax = 0.0
    for k in range(pos.shape[0]):
        u2 = 0.0
        for c in range(3):
            if stress_control:
                u = g * qp[6 * k + c] + qi[6 * k + c]
                w = g * qp[6 * k + 3 + c] + qi[6 * k + 3 + c]
            else:
                u = qp[6 * k + c]
                w = qp[6 * k + 3 + c]
            if not math.isfinite(u + w):
                return math.nan, math.nan, math.nan
            u2 += u * u
            vel[k, c] = u
            omega[k, c] = w
        vel[k, 0] += g * pos[k, 1]
        omega[k, 2] -= 0.5 * g
        umax = max(umax, u2)
    w_static, w_sliding = relative_surface_velocity_3d(radii, ly, g, pi, pj, nvec, kimg, state, vel, omega, wrel)
    return math.sqrt(umax), w_static, w_sliding


@njit(cache=True)
def run_steps_3d(pos, radii, pi, pj, sc, nvec, rr, hh, kimg, state, xi, wrel, pc, pce, mode, frep, fspring, disp,
                 fl, qp, qi, qi2, vel, omega,
                 perm, iperm, rowptr, col, slot, trans, parent, colptr, t0, diag, off, lrow, lval, dinv,
                 pcolptr, prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv, strain_stop, max_steps):
    """Advance until the strain reaches ``strain_stop`` (ST_OUTPUT) or another status; at most ``max_steps``.
    The arrays are integrator.run_steps', in 3D (no angles)."""
    ly = prm[P_LY]
    stress_control = iprm[I_CONTROL] == 1
    for _ in range(max_steps):
        if sv[V_STRAIN] >= strain_stop:
            return ST_OUTPUT
        pcs = solve_coefficients(radii, pi, pj, state, mode, pc, pce, xi, prm, sv)
        assemble_3d(radii, prm[P_SD], pi, pj, nvec, pcs, mode, iperm, slot, trans, diag, off)
        loads_3d(radii, pi, pj, nvec, rr, pcs, mode, frep, fspring, fl)
        st = solve_lanes(fl, qp, qi, qi2, perm, rowptr, col, parent, colptr, t0, diag, off, lrow, lval, dinv, pcolptr,
                         prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv)
        if st == ST_OK:
            st = shear_rate_3d(pos, ly, pi, pj, nvec, rr, kimg, pcs, mode, frep, fspring, qp, qi, prm, iprm, sv)
        if st == ST_OK:
            st, again = refine_rate_lane(qp, qi, perm, rowptr, col, parent, colptr, t0, diag, off, lrow, lval, dinv,
                                         pcolptr, prow, pval, r, z, p, ap, xw, bw, prm, iprm, sv, iv)
            if again:
                st = shear_rate_3d(pos, ly, pi, pj, nvec, rr, kimg, pcs, mode, frep, fspring, qp, qi, prm, iprm, sv)
        if st != ST_OK:
            return st
        g = sv[V_GAMMA]
        umax, w_static, w_sliding = velocities_3d(pos, radii, ly, g, pi, pj, nvec, kimg, state, qp, qi,
                                                  stress_control, vel, omega, wrel)
        st, dt, dmax, landed = move(rule_speed(umax, w_static, w_sliding, prm, sv), g, strain_stop, pos, vel, disp,
                                    prm, iprm, sv, iv)
        if st == ST_OK:
            worst = update_pairs_3d(pos, radii, prm[P_LX], ly, prm[P_LZ], sv[V_D], pi, pj, sc, nvec, rr, hh, kimg,
                                    state, xi, wrel, dt, prm[P_GAP], prm[P_DELTA], prm[P_LAM], prm[P_KN], prm[P_KT],
                                    prm[P_MUS], prm[P_MUD], prm[P_TC], pc, mode, frep, fspring,
                                    prm[P_RESTICK] > 0.0)
            remember_sliding_speed(state, wrel, prm, sv)
            st = end_step(worst, state, xi, dmax, landed, prm, sv)
        if st != ST_OK:
            return st
    return ST_CHUNK
