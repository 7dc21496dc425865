"""Right-hand sides of the force balance R q = F: strain (hydro), affine dashpot, repulsion, contact springs.

Also the pair update of one time step: stretch increments, geometry, contact on/off, springs with the
Coulomb law, lubrication on/off. Our frame is right-handed x-y-z; for a scalar spin w and in-plane vectors,
w e_z x a = w (-a_y, a_x) and a x b = a_x b_y - a_y b_x (a z component).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .neighbours import interaction_range, pair_vector
from .resistance import (
    C_XA,
    C_XG,
    C_YA,
    C_YB11,
    C_YB21,
    C_YC11,
    C_YC12,
    C_YC22,
    C_YG,
    C_YH1,
    C_YH2,
    MODE_CONTACT,
    MODE_LUB,
    MODE_NONE,
    N_STEP,
    set_slip_stiffness,
    step_coefficients,
)

# load groups (rows of the (4, 3N) load array and of the per-group velocities)
G_HYDRO, G_DASH, G_REP, G_CONT = 0, 1, 2, 3

STATE_NONE, STATE_FRICTIONLESS, STATE_STATIC, STATE_SLIDING = 0, 1, 2, 3

_U = np.uint64  # unsigned indices: no negative-index wraparound (solver.py)


@njit(cache=True)
def repulsion_magnitude(ai, aj, r, lam):
    """|F| = a_i a_j/(a_i + a_j) exp(-g/lambda_D), g = r - a_i - a_j, saturated at its contact value for g <= 0."""
    g = r - ai - aj
    f0 = ai * aj / (ai + aj)
    return f0 * math.exp(-g / lam) if g > 0.0 else f0


@njit(cache=True)
def loads(radii, pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, out):
    """Per-group loads at unit shear rate for the rate-proportional groups; ``out`` (4, 3N).

    hydro: strain RHS of lubricated pairs (R_FE:E). dash: affine dashpot load of contacts. rep: repulsion.
    cont: contact springs (``fspring`` (M, 4): normal-spring force on i (x, y), tangential force on i (x, y)).
    """
    out[:, :] = 0.0
    of = out.reshape(-1)  # flat, unsigned offsets (solver.py): group g of particle i at g 3N + 3 i
    n3 = _U(out.shape[1])
    rep, hydro, dash, cont = _U(G_REP) * n3, _U(G_HYDRO) * n3, _U(G_DASH) * n3, _U(G_CONT) * n3
    for p in range(pi.shape[0]):
        md = mode[p]
        if md == MODE_NONE:
            continue
        i = pi[p]
        j = pj[p]
        i3 = _U(3) * _U(i)
        j3 = _U(3) * _U(j)
        nx = nvec[p, 0]
        ny = nvec[p, 1]
        # repulsion on every interacting pair: F_i = -|F| n
        f = frep[p]
        _force(of, rep + i3, rep + j3, -f * nx, -f * ny)
        if md == MODE_LUB:
            xg = pc[p, C_XG]
            yg = pc[p, C_YG]
            nxy = nx * ny
            fx = (xg - 2.0 * yg) * nxy * nx + yg * ny
            fy = (xg - 2.0 * yg) * nxy * ny + yg * nx
            t = nx * nx - ny * ny
            _force(of, hydro + i3, hydro + j3, fx, fy)
            _torques(of, hydro + i3, hydro + j3, pc[p, C_YH1] * t, pc[p, C_YH2] * t)
        else:
            # affine dashpot load at unit rate: u_i - u_j' = -(d_y) e_x, Omega_inf = -1/2
            dyy = rr[p] * ny
            dux = dyy  # (u_i - u_j')_x with the sign folded: f uses -(u_i - u_j') = +d_y e_x
            xa = pc[p, C_XA]
            ya = pc[p, C_YA]
            un = dux * nx  # n . (u_j' - u_i)
            fx = xa * un * nx + ya * (dux - un * nx)
            fy = xa * un * ny + ya * (0.0 - un * ny)
            w = -0.5
            yb = pc[p, C_YB11] + pc[p, C_YB21]
            fx -= yb * w * ny  # - (YB11 + YB21) n x Omega_inf, n x (w e_z) = w (n_y, -n_x)
            fy += yb * w * nx
            tq = nx * fy - ny * fx
            _force(of, dash + i3, dash + j3, fx, fy)
            _torques(of, dash + i3, dash + j3, radii[i] * tq, radii[j] * tq)
            tt = nx * fspring[p, 3] - ny * fspring[p, 2]
            _force(of, cont + i3, cont + j3, fspring[p, 0] + fspring[p, 2], fspring[p, 1] + fspring[p, 3])
            _torques(of, cont + i3, cont + j3, radii[i] * tt, radii[j] * tt)


@njit(cache=True, inline="always")
def _force(of, bi, bj, fx, fy):
    """A pair force: (fx, fy) onto particle i's load at flat offset ``bi``, its opposite onto j's at ``bj``."""
    of[bi] += fx
    of[bi + _U(1)] += fy
    of[bj] -= fx
    of[bj + _U(1)] -= fy


@njit(cache=True, inline="always")
def _torques(of, bi, bj, ti, tj):
    """A pair's torques ti on i and tj on j (flat offsets of their loads as in _force)."""
    of[bi + _U(2)] += ti
    of[bj + _U(2)] += tj


@njit(cache=True)
def update_pairs(pos, radii, lx, ly, shear_offset, pi, pj, sc, nvec, rr, hh, kimg, state, xi, wrel, dt,
                 lub_max_gap, delta, lam, kn, kt, mu_s, mu_d, t_c, pc, mode, frep, fspring, restick):
    """Step 5 of the Euler step for every candidate pair, in LF-DEM's order.

    stretch += w dt (w: tangential relative surface velocity computed before the move), new geometry, contact
    on (h <= 0: state static, zero stretch) / off, spring forces and the Coulomb law on the spring loads,
    lubrication coefficients, repulsion. Returns the largest overlap delta = a_i + a_j - r (units of a).
    ``restick`` (implicit springs): a sliding contact that moved against its stretch and overshot the Coulomb
    bound sticks, at the bound, instead of sliding the other way: its velocity, taken with the friction force
    in the old direction for the whole step, overshot a reversal that the implicit spring resolves.
    """
    dash_normal = 4.0 * kn * t_c if t_c > 0.0 else 1.0 / delta
    worst = 0.0
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        reversing = restick and state[p] == STATE_SLIDING and wrel[p, 0] * xi[p, 0] + wrel[p, 1] * xi[p, 1] < 0.0
        if state[p] >= STATE_STATIC and dt > 0.0:
            xi[p, 0] += wrel[p, 0] * dt
            xi[p, 1] += wrel[p, 1] * dt
        dx, dy, k = pair_vector(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], lx, ly, shear_offset)
        r = math.sqrt(dx * dx + dy * dy)
        ai = radii[i]
        aj = radii[j]
        abar = 0.5 * (ai + aj)
        rr[p] = r
        kimg[p] = k
        if r > 0.0:
            nvec[p, 0] = dx / r
            nvec[p, 1] = dy / r
        else:
            nvec[p, 0] = 1.0
            nvec[p, 1] = 0.0
        h = r / abar - 2.0
        hh[p] = h
        fspring[p, 0] = 0.0
        fspring[p, 1] = 0.0
        fspring[p, 2] = 0.0
        fspring[p, 3] = 0.0
        if r >= interaction_range(ai, aj, lub_max_gap):
            mode[p] = MODE_NONE
            state[p] = STATE_NONE
            xi[p, 0] = 0.0
            xi[p, 1] = 0.0
            wrel[p, 0] = 0.0
            wrel[p, 1] = 0.0
            frep[p] = 0.0
            step_coefficients(sc[p], h, MODE_NONE, delta, dash_normal, pc[p])
            continue
        nx = nvec[p, 0]
        ny = nvec[p, 1]
        if h <= 0.0:
            if state[p] == STATE_NONE:
                state[p] = STATE_STATIC if mu_s > 0.0 else STATE_FRICTIONLESS
                xi[p, 0] = 0.0
                xi[p, 1] = 0.0
            worst = max(worst, -h * abar)
            fn = kn * abar * abar * (-h)  # normal load N (spring only)
            fspring[p, 0] = -fn * nx
            fspring[p, 1] = -fn * ny
            if state[p] == STATE_FRICTIONLESS:
                xi[p, 0] = 0.0
                xi[p, 1] = 0.0
            else:
                s = xi[p, 0] * nx + xi[p, 1] * ny
                xi[p, 0] -= s * nx
                xi[p, 1] -= s * ny
                ft = kt * abar * math.sqrt(xi[p, 0] * xi[p, 0] + xi[p, 1] * xi[p, 1])
                bound = (mu_s if state[p] == STATE_STATIC else mu_d) * fn
                if ft > bound:
                    state[p] = STATE_STATIC if reversing else STATE_SLIDING
                    scale = mu_d * fn / ft
                    xi[p, 0] *= scale
                    xi[p, 1] *= scale
                else:
                    state[p] = STATE_STATIC
                fspring[p, 2] = kt * abar * xi[p, 0]
                fspring[p, 3] = kt * abar * xi[p, 1]
            mode[p] = MODE_CONTACT
        else:
            state[p] = STATE_NONE
            xi[p, 0] = 0.0
            xi[p, 1] = 0.0
            mode[p] = MODE_LUB
        step_coefficients(sc[p], h, mode[p], delta, dash_normal, pc[p])
        frep[p] = repulsion_magnitude(ai, aj, r, lam)
    return worst


@njit(cache=True)
def relative_surface_velocity(pos, radii, ly, gamma, pi, pj, nvec, kimg, state, vel, omega, wrel):
    """Tangential relative surface velocity w of every frictional contact (total velocities, LE jump included).

    w = tangential part of (v_j - v_i + k V e_x) - (a_i Omega_i + a_j Omega_j) e_z x n, V = gamma ly.
    Returns max |w| over the static contacts and over the sliding ones (the dt rule's sliding speeds). A pair out
    of contact keeps its last contact's w until it leaves the interaction range (update_pairs), as LF-DEM's
    interaction keeps it: LF-DEM's dt rule reads it when the contact forms again (remember_sliding_speed).
    """
    w_static = w_sliding = 0.0
    for p in range(pi.shape[0]):
        if state[p] < STATE_STATIC:
            continue
        i = pi[p]
        j = pj[p]
        nx = nvec[p, 0]
        ny = nvec[p, 1]
        vx = vel[j, 0] - vel[i, 0] + kimg[p] * gamma * ly
        vy = vel[j, 1] - vel[i, 1]
        w = radii[i] * omega[i] + radii[j] * omega[j]
        vx += w * ny  # - w e_z x n = -w (-n_y, n_x)
        vy -= w * nx
        s = vx * nx + vy * ny
        wx = vx - s * nx
        wy = vy - s * ny
        wrel[p, 0] = wx
        wrel[p, 1] = wy
        w_static, w_sliding = running_speeds(state[p], math.sqrt(wx * wx + wy * wy), w_static, w_sliding)
    return w_static, w_sliding


@njit(cache=True, inline="always")
def running_speeds(state, w, w_static, w_sliding):
    """The running maxima of |w| over static and over sliding contacts, with a contact in ``state`` at |w| = w."""
    if state == STATE_SLIDING:
        return w_static, max(w_sliding, w)
    return max(w_static, w), w_sliding


@njit(cache=True)
def implicit_springs(radii, pi, pj, state, mode, pc, kn, kt, dt, xi, out):
    """``out`` = ``pc`` plus the contact springs' stiffness times ``dt``, as extra dashpot coefficients.

    Linearly implicit springs: solving (R + dt K) q = F(x) instead of R q = F(x) evaluates the spring forces at
    the end of the step, F(x + dt q) = F(x) - dt K q to first order, so the stiff contact modes relax in one
    step instead of oscillating at the explicit stability limit. K is the Gram form of the spring
    displacements: normal kn abar (n.du)^2 and, for static (non-sliding) contacts, tangential kt abar w^2 with
    w = t.(u_j - u_i) - (a_i Omega_i + a_j Omega_j), t = e_z x n, the relative surface velocity. In the
    resistance parametrisation that is XA += kn abar dt, YA += kt abar dt, YB11 -= kt abar a_i dt,
    YB21 -= kt abar a_j dt, YC11 += kt abar a_i^2 dt, YC12 += kt abar a_i a_j dt, YC22 += kt abar a_j^2 dt.
    Sliding contacts keep the normal term; their tangential force is the Coulomb bound, whose magnitude is fixed,
    so in 2D (a tangent line) nothing else. In 3D (``xi`` with 3 components) its direction s = xi/|xi| turns with
    the slip: d(mu N s) = kt abar (I - s s) w dt at the bound, the static stiffness across s. Those contacts take
    the static increments here and carry g = kt abar dt and s in the extra columns (set_slip_stiffness), whose
    rank-one term g (s . w)^2 the 3D assembly, loads and stresses subtract.
    """
    across = xi.shape[1] == 3
    for p in range(pi.shape[0]):
        for c in range(N_STEP):
            out[p, c] = pc[p, c]
        if across:  # the slip columns (2D never writes them: they stay zero)
            for c in range(N_STEP, out.shape[1]):
                out[p, c] = 0.0
        if mode[p] != MODE_CONTACT:
            continue
        ai = radii[pi[p]]
        aj = radii[pj[p]]
        abar = 0.5 * (ai + aj)
        out[p, C_XA] += kn * abar * dt
        sliding = False
        if across and state[p] == STATE_SLIDING:
            size = math.sqrt(xi[p, 0] ** 2 + xi[p, 1] ** 2 + xi[p, 2] ** 2)
            if size > 0.0:
                sliding = True
                set_slip_stiffness(out, p, kt * abar * dt, ai, aj, xi[p, 0] / size, xi[p, 1] / size, xi[p, 2] / size)
        if state[p] == STATE_STATIC or sliding:
            g = kt * abar * dt
            out[p, C_YA] += g
            out[p, C_YB11] -= g * ai
            out[p, C_YB21] -= g * aj
            out[p, C_YC11] += g * ai * ai
            out[p, C_YC12] += g * ai * aj
            out[p, C_YC22] += g * aj * aj
