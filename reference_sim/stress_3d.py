"""3D stresslets summed over pairs, internal units F_R a (divide by the volume, times 6 pi).

Components in the order (xx, xy, yy, xz, yz, zz): the first three are the 2D model's (xx, xy, yy), so index 1
is the shear stress in both. Groups and terms as in 2D (stress.py), with full vectors: velocities are
non-affine, q (6N,) with U = q[6k:6k+3], Omega = q[6k+3:6k+6]; ΔU = U_i - U_j.

    S_GU = -[ XG (n.ΔU) nn + 2 YG (sym(n, ΔU) - (n.ΔU) nn) + 2 YMA sym(n, Omega_i x n) + 2 YMB sym(n, Omega_j x n) ]
    S_ME = (3/2) XMS (n.E.n) nn + 2 YMS (sym(n, E.n) - (n.E.n) nn)

(LF-DEM's choices kept: YM, not YH, in the rotation term; no trace removed.) Repulsion -|F| r nn; contacts
sym(d, F_on_i) with the springs and the dashpot force of total velocities.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .forces_3d import along_slip_force
from .resistance import C_XA, C_XG, C_XMS, C_YA, C_YB11, C_YB21, C_YG, C_YMA, C_YMB, C_YMS, MODE_CONTACT, MODE_LUB

N_COMP = 6  # (xx, xy, yy, xz, yz, zz)


@njit(cache=True, inline="always")
def _sym(ax, ay, az, bx, by, bz):
    """sym(a, b) = (ab + ba)/2 as (xx, xy, yy, xz, yz, zz)."""
    return (ax * bx, 0.5 * (ax * by + ay * bx), ay * by, 0.5 * (ax * bz + az * bx), 0.5 * (ay * bz + az * by),
            az * bz)


@njit(cache=True, inline="always")
def _add(out, s, w):
    for c in range(N_COMP):
        out[c] += w * s[c]


@njit(cache=True, inline="always")
def _gu_pair_3d(p, i, j, nvec, pc, q, out, w):
    """out += w (-G.U - H.Omega) of lubricated pair p (the rotation part with YM, as LF-DEM)."""
    nx, ny, nz = nvec[p, 0], nvec[p, 1], nvec[p, 2]
    dux = q[6 * i] - q[6 * j]
    duy = q[6 * i + 1] - q[6 * j + 1]
    duz = q[6 * i + 2] - q[6 * j + 2]
    un = dux * nx + duy * ny + duz * nz
    a = -(pc[p, C_XG] - 2.0 * pc[p, C_YG]) * un
    _add(out, _sym(nx, ny, nz, nx, ny, nz), w * a)
    _add(out, _sym(nx, ny, nz, dux, duy, duz), -w * 2.0 * pc[p, C_YG])
    # Omega x n, combined over both particles with their YM weights
    ym_a = pc[p, C_YMA]
    ym_b = pc[p, C_YMB]
    ox = ym_a * q[6 * i + 3] + ym_b * q[6 * j + 3]
    oy = ym_a * q[6 * i + 4] + ym_b * q[6 * j + 4]
    oz = ym_a * q[6 * i + 5] + ym_b * q[6 * j + 5]
    _add(out, _sym(nx, ny, nz, oy * nz - oz * ny, oz * nx - ox * nz, ox * ny - oy * nx), -w * 2.0)


@njit(cache=True, inline="always")
def _me_pair_3d(p, nvec, pc, gamma, out, w):
    """out += w M:E of lubricated pair p at shear rate ``gamma`` (no trace removed)."""
    nx, ny, nz = nvec[p, 0], nvec[p, 1], nvec[p, 2]
    nen = gamma * nx * ny
    nn = _sym(nx, ny, nz, nx, ny, nz)
    _add(out, nn, w * (1.5 * pc[p, C_XMS] - 2.0 * pc[p, C_YMS]) * nen)
    _add(out, _sym(nx, ny, nz, 0.5 * gamma * ny, 0.5 * gamma * nx, 0.0), w * 2.0 * pc[p, C_YMS])


@njit(cache=True, inline="always")
def _repulsion_pair_3d(p, nvec, rr, frep, out, w):
    """out += w sym(d, F_on_i) = -w |F| r nn."""
    nx, ny, nz = nvec[p, 0], nvec[p, 1], nvec[p, 2]
    _add(out, _sym(nx, ny, nz, nx, ny, nz), -w * frep[p] * rr[p])


@njit(cache=True, inline="always")
def _contact_pair_3d(p, i, j, pos, ly, nvec, rr, kimg, pc, fspring, with_spring, q, gamma_aff, out, w):
    """out += w sym(d, F_on_i) of contact p: springs (if ``with_spring``) plus the dashpot force of velocities
    ``q`` (non-affine, (6N,)) plus the affine flow at rate ``gamma_aff`` (u = gamma y e_x with the Lees-Edwards
    jump, Omega_inf = -gamma/2 e_z): -XA (n.dv) n - YA (dv - (n.dv) n) - YB11 n x Omega_i - YB21 n x Omega_j,
    dv = v_i - v_j'."""
    nx, ny, nz = nvec[p, 0], nvec[p, 1], nvec[p, 2]
    dvx = q[6 * i] - q[6 * j] + gamma_aff * (pos[i, 1] - pos[j, 1] - kimg[p] * ly)
    dvy = q[6 * i + 1] - q[6 * j + 1]
    dvz = q[6 * i + 2] - q[6 * j + 2]
    un = dvx * nx + dvy * ny + dvz * nz
    xa = pc[p, C_XA]
    ya = pc[p, C_YA]
    fx = -xa * un * nx - ya * (dvx - un * nx)
    fy = -xa * un * ny - ya * (dvy - un * ny)
    fz = -xa * un * nz - ya * (dvz - un * nz)
    yb11 = pc[p, C_YB11]
    yb21 = pc[p, C_YB21]
    ox = yb11 * q[6 * i + 3] + yb21 * q[6 * j + 3]
    oy = yb11 * q[6 * i + 4] + yb21 * q[6 * j + 4]
    oz = yb11 * q[6 * i + 5] + yb21 * q[6 * j + 5] - 0.5 * gamma_aff * (yb11 + yb21)
    fx -= ny * oz - nz * oy
    fy -= nz * ox - nx * oz
    fz -= nx * oy - ny * ox
    spin = -0.5 * gamma_aff
    gx, gy, gz = along_slip_force(pc, p, nx, ny, nz, dvx, dvy, dvz, q[6 * i + 3], q[6 * i + 4], q[6 * i + 5] + spin,
                                  q[6 * j + 3], q[6 * j + 4], q[6 * j + 5] + spin)
    fx += gx
    fy += gy
    fz += gz
    if with_spring:
        fx += fspring[p, 0] + fspring[p, 3]
        fy += fspring[p, 1] + fspring[p, 4]
        fz += fspring[p, 2] + fspring[p, 5]
    _add(out, _sym(nx, ny, nz, fx, fy, fz), w * rr[p])


@njit(cache=True)
def gu_stress_3d(pi, pj, nvec, pc, mode, q, out):
    """Add -G.U - H.Omega of non-affine velocities ``q`` (6N,) over lubricated pairs to ``out`` (6,)."""
    for p in range(pi.shape[0]):
        if mode[p] == MODE_LUB:
            _gu_pair_3d(p, pi[p], pj[p], nvec, pc, q, out, 1.0)


@njit(cache=True)
def me_stress_3d(pi, nvec, pc, mode, gamma, out):
    """Add the strain stresslet M:E of lubricated pairs at shear rate ``gamma`` to ``out`` (6,)."""
    for p in range(pi.shape[0]):
        if mode[p] == MODE_LUB:
            _me_pair_3d(p, nvec, pc, gamma, out, 1.0)


@njit(cache=True)
def repulsion_stress_3d(pi, nvec, rr, mode, frep, out):
    """Add -|F| r nn of every interacting pair to ``out`` (6,)."""
    for p in range(pi.shape[0]):
        if mode[p] != 0:
            _repulsion_pair_3d(p, nvec, rr, frep, out, 1.0)


@njit(cache=True)
def contact_stress_3d(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, fspring, with_spring, q, gamma_aff, out):
    """Add sym(d, F_on_i) of contacts (``_contact_pair_3d``) to ``out`` (6,)."""
    for p in range(pi.shape[0]):
        if mode[p] == MODE_CONTACT:
            _contact_pair_3d(p, pi[p], pj[p], pos, ly, nvec, rr, kimg, pc, fspring, with_spring, q, gamma_aff,
                             out, 1.0)


@njit(cache=True)
def shear_stress_3d(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, qp, qi):
    """The xy stresslet sums that fix the rate under stress control: rate-proportional at unit rate (qp):
    GU(qp) + ME(1) + contact dashpot(qp + affine flow); rate-independent (qi): GU(qi) + repulsion + springs +
    contact dashpot(qi). Returns (s_p, s_i)."""
    sp = np.zeros(6)
    si = np.zeros(6)
    for p in range(pi.shape[0]):
        md = mode[p]
        if md == 0:
            continue
        i = pi[p]
        j = pj[p]
        if md == MODE_LUB:
            _gu_pair_3d(p, i, j, nvec, pc, qp, sp, 1.0)
            _me_pair_3d(p, nvec, pc, 1.0, sp, 1.0)
            _gu_pair_3d(p, i, j, nvec, pc, qi, si, 1.0)
        elif md == MODE_CONTACT:
            _contact_pair_3d(p, i, j, pos, ly, nvec, rr, kimg, pc, fspring, False, qp, 1.0, sp, 1.0)
            _contact_pair_3d(p, i, j, pos, ly, nvec, rr, kimg, pc, fspring, True, qi, 0.0, si, 1.0)
        _repulsion_pair_3d(p, nvec, rr, frep, si, 1.0)
    return sp[1], si[1]
