"""Stresslets summed over pairs, components (xx, xy, yy), internal units F_R a (divide by the area, times 6 pi).

Groups (LF-DEM's): hydro = GU(q_hydro) + ME + solvent; dashpot = GU(q_dash); repulsion = GU(q_rep) + r x F_rep;
contact = GU(q_cont) + r x (spring + dashpot force). GU terms come from lubricated pairs only.
Each term is one per-pair function; the group sums and the step's xy-only sums (``xy_stress``) share them.
"""

from __future__ import annotations

from numba import njit

from .resistance import C_XA, C_XG, C_XMS, C_YA, C_YB11, C_YB21, C_YG, C_YMA, C_YMB, C_YMS, MODE_CONTACT, MODE_LUB


@njit(cache=True, inline="always")
def _gu_pair(p, i, j, nvec, pc, q):
    """-G.U - H.Omega of lubricated pair p (LF-DEM: the rotation part uses YM), non-affine velocities q (3N,)."""
    nx = nvec[p, 0]
    ny = nvec[p, 1]
    dux = q[3 * i] - q[3 * j]
    duy = q[3 * i + 1] - q[3 * j + 1]
    un = dux * nx + duy * ny
    xg = pc[p, C_XG]
    yg = pc[p, C_YG]
    # X term: xg un nn; Y term: 2 yg (sym(n, dU) - un nn)
    sxx = xg * un * nx * nx + 2.0 * yg * (nx * dux - un * nx * nx)
    sxy = xg * un * nx * ny + 2.0 * yg * (0.5 * (nx * duy + ny * dux) - un * nx * ny)
    syy = xg * un * ny * ny + 2.0 * yg * (ny * duy - un * ny * ny)
    # rotation: 2 YM sym(n, Omega e_z x n) = 2 YM Omega (-nx ny, (nx^2 - ny^2)/2, nx ny)
    w = 2.0 * (pc[p, C_YMA] * q[3 * i + 2] + pc[p, C_YMB] * q[3 * j + 2])
    sxx += -w * nx * ny
    sxy += w * 0.5 * (nx * nx - ny * ny)
    syy += w * nx * ny
    return -sxx, -sxy, -syy


@njit(cache=True, inline="always")
def _me_pair(p, nvec, pc, gamma):
    """Strain stresslet M:E of lubricated pair p at shear rate ``gamma`` (no trace removed)."""
    nx = nvec[p, 0]
    ny = nvec[p, 1]
    nxy = nx * ny
    t = nx * nx - ny * ny
    xm = 1.5 * pc[p, C_XMS] * gamma * nxy
    ym = pc[p, C_YMS] * gamma
    return xm * nx * nx - ym * nxy * t, xm * nxy + ym * 0.5 * t * t, xm * ny * ny + ym * nxy * t


@njit(cache=True, inline="always")
def _repulsion_pair(p, nvec, rr, frep):
    """sym(d, F_on_i) = -|F| r nn of interacting pair p."""
    nx = nvec[p, 0]
    ny = nvec[p, 1]
    s = -frep[p] * rr[p]
    return s * nx * nx, s * nx * ny, s * ny * ny


@njit(cache=True, inline="always")
def _contact_pair(p, i, j, pos, ly, nvec, rr, kimg, pc, fspring, with_spring, q, gamma_aff):
    """sym(d, F_on_i) of contact p: springs (if ``with_spring``) plus the dashpot force of velocities ``q``
    (non-affine, (3N,)) plus the affine flow at rate ``gamma_aff`` (Lees-Edwards jump included)."""
    nx = nvec[p, 0]
    ny = nvec[p, 1]
    dvx = q[3 * i] - q[3 * j] + gamma_aff * (pos[i, 1] - pos[j, 1] - kimg[p] * ly)
    dvy = q[3 * i + 1] - q[3 * j + 1]
    un = dvx * nx + dvy * ny
    xa = pc[p, C_XA]
    ya = pc[p, C_YA]
    fx = -xa * un * nx - ya * (dvx - un * nx)
    fy = -xa * un * ny - ya * (dvy - un * ny)
    wi = q[3 * i + 2] - 0.5 * gamma_aff
    wj = q[3 * j + 2] - 0.5 * gamma_aff
    w = pc[p, C_YB11] * wi + pc[p, C_YB21] * wj
    fx -= w * ny  # - YB n x (Omega e_z) = - YB Omega (n_y, -n_x)
    fy += w * nx
    if with_spring:
        fx += fspring[p, 0] + fspring[p, 2]
        fy += fspring[p, 1] + fspring[p, 3]
    r = rr[p]
    return r * nx * fx, r * 0.5 * (nx * fy + ny * fx), r * ny * fy


@njit(cache=True)
def gu_stress(pi, pj, nvec, pc, mode, q, out):
    """Add -G.U - H.Omega of non-affine velocities ``q`` (3N,) over lubricated pairs to ``out`` (3,)."""
    for p in range(pi.shape[0]):
        if mode[p] == MODE_LUB:
            sxx, sxy, syy = _gu_pair(p, pi[p], pj[p], nvec, pc, q)
            out[0] += sxx
            out[1] += sxy
            out[2] += syy


@njit(cache=True)
def me_stress(pi, nvec, pc, mode, gamma, out):
    """Add the strain stresslet M:E of lubricated pairs at shear rate ``gamma`` (no trace removed) to ``out``."""
    for p in range(pi.shape[0]):
        if mode[p] == MODE_LUB:
            sxx, sxy, syy = _me_pair(p, nvec, pc, gamma)
            out[0] += sxx
            out[1] += sxy
            out[2] += syy


@njit(cache=True)
def repulsion_stress(pi, nvec, rr, mode, frep, out):
    """Add sym(d, F_on_i) = -|F| r nn of every interacting pair to ``out``."""
    for p in range(pi.shape[0]):
        if mode[p] != 0:
            sxx, sxy, syy = _repulsion_pair(p, nvec, rr, frep)
            out[0] += sxx
            out[1] += sxy
            out[2] += syy


@njit(cache=True)
def contact_stress(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, fspring, with_spring, q, gamma_aff, out):
    """Add sym(d, F_on_i) of contacts: springs (if ``with_spring``) plus the dashpot force of velocities
    ``q`` (non-affine, (3N,)) plus the affine flow at rate ``gamma_aff`` (u = gamma y e_x, Omega = -gamma/2,
    Lees-Edwards jump included)."""
    for p in range(pi.shape[0]):
        if mode[p] == MODE_CONTACT:
            sxx, sxy, syy = _contact_pair(p, pi[p], pj[p], pos, ly, nvec, rr, kimg, pc, fspring, with_spring, q,
                                          gamma_aff)
            out[0] += sxx
            out[1] += sxy
            out[2] += syy


@njit(cache=True)
def xy_stress(pos, ly, pi, pj, nvec, rr, kimg, pc, mode, frep, fspring, qp, qi):
    """The xy stresslet sums that fix the shear rate under stress control, in one pass over the pairs.

    Rate-proportional (at unit rate, velocities qp): GU(qp) + ME(1) + contact dashpot(qp + affine flow).
    Rate-independent (qi): GU(qi) + repulsion + springs + contact dashpot(qi). Returns (s_p, s_i).
    """
    s_p = 0.0
    s_i = 0.0
    for p in range(pi.shape[0]):
        md = mode[p]
        if md == 0:
            continue
        i = pi[p]
        j = pj[p]
        if md == MODE_LUB:
            s_p += _gu_pair(p, i, j, nvec, pc, qp)[1] + _me_pair(p, nvec, pc, 1.0)[1]
            s_i += _gu_pair(p, i, j, nvec, pc, qi)[1]
        else:
            s_p += _contact_pair(p, i, j, pos, ly, nvec, rr, kimg, pc, fspring, False, qp, 1.0)[1]
            s_i += _contact_pair(p, i, j, pos, ly, nvec, rr, kimg, pc, fspring, True, qi, 0.0)[1]
        s_i += _repulsion_pair(p, nvec, rr, frep)[1]
    return s_p, s_i
