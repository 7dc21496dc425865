"""3D right-hand sides of R q = F (strain, affine dashpot, repulsion, contact springs) and the pair update.

Loads are (4, 6N) by group (forces.G_*), particle k's force in columns 6k..6k+2 and torque in 6k+3..6k+5.
At unit shear rate: E = (e_x e_y + e_y e_x)/2, so E.n = (n_y, n_x, 0)/2 and n.E.n = n_x n_y; the affine spin
is Omega_inf = -e_z/2; u_j' - u_i = d_y e_x (the Lees-Edwards image included in d).
"""

from __future__ import annotations

import math

from numba import njit

from .forces import (
    G_CONT,
    G_DASH,
    G_HYDRO,
    G_REP,
    STATE_FRICTIONLESS,
    STATE_NONE,
    STATE_SLIDING,
    STATE_STATIC,
    repulsion_magnitude,
    running_speeds,
)
from .neighbours import interaction_range
from .neighbours_3d import pair_vector_3d
from .resistance import (
    C_XA,
    C_XG,
    C_YA,
    C_YB11,
    C_YB21,
    C_YG,
    C_YH1,
    C_YH2,
    MODE_CONTACT,
    MODE_LUB,
    MODE_NONE,
    slip_stiffness,
    step_coefficients,
)


@njit(cache=True, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, inline="always")
def along_slip_force(pc, p, nx, ny, nz, dvx, dvy, dvz, oix, oiy, oiz, ojx, ojy, ojz):
    """-g (s . w) s: the part of a sliding contact's static tangential form (forces.implicit_springs, step
    workspace pc) along its friction direction s, taken back from the force on i (resistance_3d's rank-one
    term), for w = (I - nn)(v_j - v_i) - (a_i Omega_i + a_j Omega_j) x n, dv = v_i - v_j. Zero for other pairs
    and for pc without the workspace columns."""
    g, gi, gj, sx, sy, sz = slip_stiffness(pc, p)
    if g == 0.0:
        return 0.0, 0.0, 0.0
    tx, ty, tz = _cross(nx, ny, nz, gi * oix + gj * ojx, gi * oiy + gj * ojy, gi * oiz + gj * ojz)
    gsw = -g * (sx * dvx + sy * dvy + sz * dvz) + sx * tx + sy * ty + sz * tz
    return -gsw * sx, -gsw * sy, -gsw * sz


@njit(cache=True, inline="always")
def _put(out, g, i, j, fx, fy, fz, ti, tj):
    """Force f on i and -f on j, torques ti on i and tj on j (3-tuples)."""
    out[g, 6 * i] += fx
    out[g, 6 * i + 1] += fy
    out[g, 6 * i + 2] += fz
    out[g, 6 * j] -= fx
    out[g, 6 * j + 1] -= fy
    out[g, 6 * j + 2] -= fz
    for c in range(3):
        out[g, 6 * i + 3 + c] += ti[c]
        out[g, 6 * j + 3 + c] += tj[c]


@njit(cache=True)
def loads_3d(radii, pi, pj, nvec, rr, pc, mode, frep, fspring, out):
    """Per-group loads, the rate-proportional groups at unit rate; ``out`` (4, 6N).

    hydro (lubricated pairs, R_FE:E): F_i = (XG - 2 YG)(n.E.n) n + 2 YG E.n = -F_j,
    T_i = -2 YH_1 (E.n) x n, T_j = -2 YH_2 (E.n) x n (XG = XG11 + XG21, YG likewise, YH_1 = YH11 + YH21,
    YH_2 = YH12 + YH22). dash (contacts): f = XA (n.D) n + YA (D - (n.D) n) - (YB11 + YB21) n x Omega_inf,
    D = u_j' - u_i; F_i = f = -F_j, T_i = a_i n x f, T_j = a_j n x f. rep: F_i = -|F| n = -F_j. cont: springs
    ``fspring`` (M, 6) (normal force on i, tangential force on i), F_j = -F_i, T_i = a_i n x F^t, T_j = a_j n x F^t.
    """
    out[:, :] = 0.0
    zero = (0.0, 0.0, 0.0)
    for p in range(pi.shape[0]):
        md = mode[p]
        if md == MODE_NONE:
            continue
        i = pi[p]
        j = pj[p]
        nx, ny, nz = nvec[p, 0], nvec[p, 1], nvec[p, 2]
        f = frep[p]
        _put(out, G_REP, i, j, -f * nx, -f * ny, -f * nz, zero, zero)
        if md == MODE_LUB:
            xg = pc[p, C_XG]
            yg = pc[p, C_YG]
            s = (xg - 2.0 * yg) * nx * ny
            ex, ey = 0.5 * ny, 0.5 * nx  # E.n
            tx, ty, tz = _cross(ex, ey, 0.0, nx, ny, nz)
            h1 = -2.0 * pc[p, C_YH1]
            h2 = -2.0 * pc[p, C_YH2]
            _put(out, G_HYDRO, i, j, s * nx + 2.0 * yg * ex, s * ny + 2.0 * yg * ey, s * nz,
                 (h1 * tx, h1 * ty, h1 * tz), (h2 * tx, h2 * ty, h2 * tz))
        else:
            dx = rr[p] * ny  # D = d_y e_x at unit rate
            xa = pc[p, C_XA]
            ya = pc[p, C_YA]
            un = dx * nx
            fx = xa * un * nx + ya * (dx - un * nx)
            fy = xa * un * ny - ya * un * ny
            fz = xa * un * nz - ya * un * nz
            yb = pc[p, C_YB11] + pc[p, C_YB21]
            cx, cy, cz = _cross(nx, ny, nz, 0.0, 0.0, -0.5)
            fx -= yb * cx
            fy -= yb * cy
            fz -= yb * cz
            gx, gy, gz = along_slip_force(pc, p, nx, ny, nz, -dx, 0.0, 0.0, 0.0, 0.0, -0.5, 0.0, 0.0, -0.5)
            fx += gx
            fy += gy
            fz += gz
            tx, ty, tz = _cross(nx, ny, nz, fx, fy, fz)
            ai = radii[i]
            aj = radii[j]
            _put(out, G_DASH, i, j, fx, fy, fz, (ai * tx, ai * ty, ai * tz), (aj * tx, aj * ty, aj * tz))
            tx, ty, tz = _cross(nx, ny, nz, fspring[p, 3], fspring[p, 4], fspring[p, 5])
            _put(out, G_CONT, i, j, fspring[p, 0] + fspring[p, 3], fspring[p, 1] + fspring[p, 4],
                 fspring[p, 2] + fspring[p, 5], (ai * tx, ai * ty, ai * tz), (aj * tx, aj * ty, aj * tz))


@njit(cache=True)
def update_pairs_3d(pos, radii, lx, ly, lz, shear_offset, pi, pj, sc, nvec, rr, hh, kimg, state, xi, wrel, dt,
                    lub_max_gap, delta, lam, kn, kt, mu_s, mu_d, t_c, pc, mode, frep, fspring, restick):
    """The pair update of one step, in LF-DEM's order (as forces.update_pairs in 2D): stretch += w dt,
    new geometry, contact on (h <= 0: static, zero stretch) / off, stretch projected onto the plane normal
    to the new n, springs and the Coulomb law on the spring load, lubrication or dashpot coefficients,
    repulsion, and with ``restick`` 2D's re-sticking of a reversing sliding contact. Returns the largest overlap
    a_i + a_j - r (units of a)."""
    dash_normal = 4.0 * kn * t_c if t_c > 0.0 else 1.0 / delta
    worst = 0.0
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        reversing = restick and state[p] == STATE_SLIDING and (
            wrel[p, 0] * xi[p, 0] + wrel[p, 1] * xi[p, 1] + wrel[p, 2] * xi[p, 2] < 0.0)
        if state[p] >= STATE_STATIC and dt > 0.0:
            for c in range(3):
                xi[p, c] += wrel[p, c] * dt
        dx, dy, dz, k = pair_vector_3d(pos, i, j, lx, ly, lz, shear_offset)
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        ai = radii[i]
        aj = radii[j]
        abar = 0.5 * (ai + aj)
        rr[p] = r
        kimg[p] = k
        if r > 0.0:
            nvec[p, 0] = dx / r
            nvec[p, 1] = dy / r
            nvec[p, 2] = dz / r
        else:
            nvec[p, 0] = 1.0
            nvec[p, 1] = 0.0
            nvec[p, 2] = 0.0
        h = r / abar - 2.0
        hh[p] = h
        fspring[p, :] = 0.0
        if r >= interaction_range(ai, aj, lub_max_gap):
            mode[p] = MODE_NONE
            state[p] = STATE_NONE
            xi[p, :] = 0.0
            wrel[p, :] = 0.0
            frep[p] = 0.0
            step_coefficients(sc[p], h, MODE_NONE, delta, dash_normal, pc[p])
            continue
        if h <= 0.0:
            if state[p] == STATE_NONE:
                state[p] = STATE_STATIC if mu_s > 0.0 else STATE_FRICTIONLESS
                xi[p, :] = 0.0
            worst = max(worst, -h * abar)
            fn = kn * abar * abar * (-h)  # normal load N (spring only)
            for c in range(3):
                fspring[p, c] = -fn * nvec[p, c]
            if state[p] == STATE_FRICTIONLESS:
                xi[p, :] = 0.0
            else:
                s = xi[p, 0] * nvec[p, 0] + xi[p, 1] * nvec[p, 1] + xi[p, 2] * nvec[p, 2]
                for c in range(3):
                    xi[p, c] -= s * nvec[p, c]
                ft = kt * abar * math.sqrt(xi[p, 0] ** 2 + xi[p, 1] ** 2 + xi[p, 2] ** 2)
                bound = (mu_s if state[p] == STATE_STATIC else mu_d) * fn
                if ft > bound:
                    state[p] = STATE_STATIC if reversing else STATE_SLIDING
                    scale = mu_d * fn / ft
                    for c in range(3):
                        xi[p, c] *= scale
                else:
                    state[p] = STATE_STATIC
                for c in range(3):
                    fspring[p, 3 + c] = kt * abar * xi[p, c]
            mode[p] = MODE_CONTACT
        else:
            state[p] = STATE_NONE
            xi[p, :] = 0.0
            mode[p] = MODE_LUB
        step_coefficients(sc[p], h, mode[p], delta, dash_normal, pc[p])
        frep[p] = repulsion_magnitude(ai, aj, r, lam)
    return worst


@njit(cache=True)
def relative_surface_velocity_3d(radii, ly, gamma, pi, pj, nvec, kimg, state, vel, omega, wrel):
    """Tangential relative surface velocity w of every frictional contact (total velocities, LE jump included):
    w = (I - nn)[(v_j - v_i + k gamma ly e_x) - (a_i Omega_i + a_j Omega_j) x n]. Returns max |w| over the static
    contacts and over the sliding ones. A pair out of contact keeps its last contact's w until it leaves the
    interaction range, as in 2D (forces.relative_surface_velocity)."""
    w_static = w_sliding = 0.0
    for p in range(pi.shape[0]):
        if state[p] < STATE_STATIC:
            continue
        i = pi[p]
        j = pj[p]
        nx, ny, nz = nvec[p, 0], nvec[p, 1], nvec[p, 2]
        ai = radii[i]
        aj = radii[j]
        sx, sy, sz = _cross(ai * omega[i, 0] + aj * omega[j, 0], ai * omega[i, 1] + aj * omega[j, 1],
                            ai * omega[i, 2] + aj * omega[j, 2], nx, ny, nz)
        vx = vel[j, 0] - vel[i, 0] + kimg[p] * gamma * ly - sx
        vy = vel[j, 1] - vel[i, 1] - sy
        vz = vel[j, 2] - vel[i, 2] - sz
        s = vx * nx + vy * ny + vz * nz
        wx, wy, wz = vx - s * nx, vy - s * ny, vz - s * nz
        wrel[p, 0] = wx
        wrel[p, 1] = wy
        wrel[p, 2] = wz
        w_static, w_sliding = running_speeds(state[p], math.sqrt(wx * wx + wy * wy + wz * wz), w_static, w_sliding)
    return w_static, w_sliding
