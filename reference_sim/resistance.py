"""Pair resistance coefficients (leading Jeffrey-Onishi terms, LF-DEM's "tangential" model) and 3x3 blocks.

Unknowns per particle: q = (U_x, U_y, Omega_z), non-affine, right-handed (Omega_z > 0 counter-clockwise in
the x-y plane). Resistances in units of 6 pi eta0 a. See docs/reference_sim.md for every formula.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_U = np.uint64  # unsigned indices: no negative-index wraparound (solver.py)

# static (radius-only) coefficient columns; the 12 and 22 entries that follow by symmetry are not stored
N_STATIC = 21
(S_XA11, S_YA11, S_YB11, S_YB21, S_YC11, S_YC12, S_YC22, S_XG11, S_XG21, S_YG11, S_YG21,
 S_YH11, S_YH12, S_YH21, S_YH22, S_XM11, S_XM12, S_XM22, S_YM11, S_YM12, S_YM22) = range(N_STATIC)

# per-step coefficient columns (gap factors applied)
N_STEP = 15
(C_XA, C_YA, C_YB11, C_YB21, C_YC11, C_YC12, C_YC22, C_XG, C_YG, C_YH1, C_YH2,
 C_YMA, C_YMB, C_XMS, C_YMS) = range(N_STEP)
# The step's workspace copy (pce, forces.implicit_springs) has N_WORK columns: in 3D a sliding contact's tangential
# stiffness across its friction direction, g = kt abar theta dt (C_GS), g a_i and g a_j (C_GSI, C_GSJ), and that
# direction s, unit in the tangent plane (C_SX, C_SY, C_SZ). pc itself (N_STEP columns) has none, so the outputs
# never see them.
C_GS, C_GSI, C_GSJ, C_SX, C_SY, C_SZ = range(N_STEP, N_STEP + 6)
N_WORK = N_STEP + 6


@njit(cache=True, inline="always")
def slip_stiffness(pc, p):
    """(g, g a_i, g a_j, s_x, s_y, s_z) of pair p's stiffness across its friction direction, from a step
    workspace; g = 0 for other pairs and for pc without the workspace columns."""
    if pc.shape[1] <= C_GS:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return pc[p, C_GS], pc[p, C_GSI], pc[p, C_GSJ], pc[p, C_SX], pc[p, C_SY], pc[p, C_SZ]


@njit(cache=True, inline="always")
def set_slip_stiffness(out, p, g, ai, aj, sx, sy, sz):
    """Store slip_stiffness's columns of pair p in the step workspace ``out``."""
    out[p, C_GS] = g
    out[p, C_GSI] = g * ai
    out[p, C_GSJ] = g * aj
    out[p, C_SX] = sx
    out[p, C_SY] = sy
    out[p, C_SZ] = sz

MODE_NONE = 0  # beyond the interaction range
MODE_LUB = 1  # lubricated: a_i + a_j < r < r_c
MODE_CONTACT = 2  # h <= 0: contact dashpot instead of lubrication


@njit(cache=True)
def _g(l):
    """The 13 size-ratio functions gXA ... gYM12 for lambda = l."""
    l1 = 1.0 + l
    l13 = l1 * l1 * l1
    l12 = l1 * l1
    return (
        2.0 * l * l / l13,  # gXA
        (4.0 / 15.0) * l * (2.0 + l + 2.0 * l * l) / l13,  # gYA
        -0.2 * l * (4.0 + l) / l12,  # gYB
        0.4 * l / l1,  # gYC
        0.8 * l * l / (l12 * l12),  # gYC12
        3.0 * l * l / l13,  # gXG
        0.1 * l * (4.0 - l + 7.0 * l * l) / l13,  # gYG
        0.1 * l * (2.0 - l) / l12,  # gYH
        0.05 * l * l * (1.0 + 7.0 * l) / l12,  # gYH12
        1.2 * l * l / l13,  # gXM
        1.2 * l * l * l / l13,  # gXM12
        0.24 * l * (1.0 - l + 4.0 * l * l) / l13,  # gYM
        0.06 * l * l * (7.0 - 10.0 * l + 7.0 * l * l) / l13,  # gYM12
    )


@njit(cache=True)
def static_coefficients(ai, aj, out):
    """Fill ``out`` (N_STATIC,) with the radius prefactors times g(lambda), lambda = a_j/a_i (1 = i, 2 = j)."""
    lam = aj / ai
    (gxa, gya, gyb, gyc, gyc12, gxg, gyg, gyh, gyh12, gxm, gxm12, gym, gym12) = _g(lam)
    (_, _, gyb_p, gyc_p, _, gxg_p, gyg_p, gyh_p, gyh12_p, gxm_p, _, gym_p, _) = _g(1.0 / lam)
    ai2, ai3, aj2, aj3 = ai * ai, ai * ai * ai, aj * aj, aj * aj * aj
    s3 = (ai + aj) ** 3
    out[S_XA11] = ai * gxa
    out[S_YA11] = ai * gya
    out[S_YB11] = (2.0 / 3.0) * ai2 * gyb
    out[S_YB21] = (2.0 / 3.0) * aj2 * gyb_p
    out[S_YC11] = (4.0 / 3.0) * ai3 * gyc
    out[S_YC12] = (s3 / 6.0) * gyc12
    out[S_YC22] = (4.0 / 3.0) * aj3 * gyc_p
    out[S_XG11] = (2.0 / 3.0) * ai2 * gxg
    out[S_XG21] = (2.0 / 3.0) * aj2 * gxg_p
    out[S_YG11] = (2.0 / 3.0) * ai2 * gyg
    out[S_YG21] = (2.0 / 3.0) * aj2 * gyg_p
    out[S_YH11] = (4.0 / 3.0) * ai3 * gyh
    out[S_YH12] = (4.0 / 3.0) * ai3 * gyh12
    out[S_YH21] = (4.0 / 3.0) * aj3 * gyh12_p
    out[S_YH22] = (4.0 / 3.0) * aj3 * gyh_p
    out[S_XM11] = (10.0 / 9.0) * ai3 * gxm
    out[S_XM12] = (10.0 / 9.0) * ai3 * gxm12
    out[S_XM22] = (10.0 / 9.0) * aj3 * gxm_p
    out[S_YM11] = (10.0 / 9.0) * ai3 * gym
    out[S_YM12] = (10.0 / 9.0) * ai3 * gym12
    out[S_YM22] = (10.0 / 9.0) * aj3 * gym_p


@njit(cache=True)
def static_table(radii, pi, pj):
    """Static coefficients of every pair, (M, N_STATIC)."""
    m = pi.shape[0]
    out = np.empty((m, N_STATIC))
    for p in range(m):
        static_coefficients(radii[pi[p]], radii[pj[p]], out[p])
    return out


@njit(cache=True, inline="always")
def step_coefficients(sc, h, mode, delta, dash_normal, out):
    """Gap-dependent coefficients of one pair into ``out`` (N_STEP,); zeros for MODE_NONE.

    Lubrication: X terms times c = 1/(h + delta), Y terms times ln c (0 if c <= 1). Contact: the dashpot,
    XA times ``dash_normal`` (= 4 kn t_c) and YA, YB, YC times ln(1/delta); no G, H, M terms.
    """
    for c in range(N_STEP):
        out[c] = 0.0
    if mode == MODE_NONE:
        return
    if mode == MODE_LUB:
        cx = 1.0 / (h + delta)
        cy = math.log(cx) if cx > 1.0 else 0.0
    else:
        cx = dash_normal
        cy = math.log(1.0 / delta)
    out[C_XA] = sc[S_XA11] * cx
    out[C_YA] = sc[S_YA11] * cy
    out[C_YB11] = sc[S_YB11] * cy
    out[C_YB21] = sc[S_YB21] * cy
    out[C_YC11] = sc[S_YC11] * cy
    out[C_YC12] = sc[S_YC12] * cy
    out[C_YC22] = sc[S_YC22] * cy
    if mode == MODE_LUB:
        out[C_XG] = (sc[S_XG11] + sc[S_XG21]) * cx
        out[C_YG] = (sc[S_YG11] + sc[S_YG21]) * cy
        out[C_YH1] = (sc[S_YH11] + sc[S_YH21]) * cy
        out[C_YH2] = (sc[S_YH12] + sc[S_YH22]) * cy
        out[C_YMA] = (sc[S_YM11] + sc[S_YM12]) * cy
        out[C_YMB] = (sc[S_YM12] + sc[S_YM22]) * cy
        out[C_XMS] = (sc[S_XM11] + 2.0 * sc[S_XM12] + sc[S_XM22]) * cx
        out[C_YMS] = (sc[S_YM11] + 2.0 * sc[S_YM12] + sc[S_YM22]) * cy


@njit(cache=True)
def assemble(radii, sd_coeff, pi, pj, nvec, pc, mode, didx, slot, trans, diag, off):
    """Resistance matrix R as diagonal blocks ``diag`` (N,3,3) and pair blocks ``off`` (M,3,3).

    One-body drag diag(a, a, 4/3 a^3) * sd_coeff plus, per interacting pair, the blocks of the lubrication or
    dashpot resistance (ii, jj onto the diagonal; one off-diagonal block per pair, R[j, i] = R[i, j]^T).
    Particle k's diagonal block goes to diag[didx[k]], pair p's block R[i, j] to off[slot[p]], transposed if
    trans[p]: the solver's permuted row form (BlockCholesky.iperm, slot, trans), or the natural order with
    didx = slot = arange and trans all False.

    With A = XA nn + YA (I - nn) (in-plane, 2x2), the blocks are
    R_ii = [[A, YB11 (ny, -nx)^T], [YB11 (ny, -nx), YC11]], R_jj = [[A, -YB21 (ny, -nx)^T], [-YB21 (ny, -nx), YC22]]
    and R_ij = [[-A, YB21 (ny, -nx)^T], [-YB11 (ny, -nx), YC12]] (XA12 = -XA, YA12 = -YA, YB12 = -YB11).
    """
    n = radii.shape[0]
    dg = diag.reshape(-1)  # flat views: 3D indexing would multiply by the run-time sides (solver.py)
    of = off.reshape(-1)
    for k in range(n):
        a = radii[k]
        kk = _U(9) * _U(didx[k])
        for c in range(9):
            dg[kk + _U(c)] = 0.0
        dg[kk] = sd_coeff * a
        dg[kk + _U(4)] = sd_coeff * a
        dg[kk + _U(8)] = sd_coeff * (4.0 / 3.0) * a * a * a
    for p in range(pi.shape[0]):
        q = _U(9) * _U(slot[p])
        if mode[p] == MODE_NONE:
            for c in range(9):
                of[q + _U(c)] = 0.0
            continue
        nx = nvec[p, 0]
        ny = nvec[p, 1]
        xa = pc[p, C_XA]
        ya = pc[p, C_YA]
        yb11 = pc[p, C_YB11]
        yb21 = pc[p, C_YB21]
        a00 = xa * nx * nx + ya * ny * ny
        a01 = (xa - ya) * nx * ny
        a11 = xa * ny * ny + ya * nx * nx
        _add_diagonal(dg, _U(9) * _U(didx[pi[p]]), a00, a01, a11, yb11 * ny, -yb11 * nx, pc[p, C_YC11])
        _add_diagonal(dg, _U(9) * _U(didx[pj[p]]), a00, a01, a11, -yb21 * ny, yb21 * nx, pc[p, C_YC22])
        # R[i, j] or, in the upper triangle of the target order, its transpose
        b02 = yb21 * ny
        b12 = -yb21 * nx
        b20 = -yb11 * ny
        b21 = yb11 * nx
        if trans[p]:
            b02, b20 = b20, b02
            b12, b21 = b21, b12
        of[q] = -a00
        of[q + _U(1)] = -a01
        of[q + _U(2)] = b02
        of[q + _U(3)] = -a01
        of[q + _U(4)] = -a11
        of[q + _U(5)] = b12
        of[q + _U(6)] = b20
        of[q + _U(7)] = b21
        of[q + _U(8)] = pc[p, C_YC12]


@njit(cache=True, inline="always")
def _add_diagonal(dg, b, a00, a01, a11, u0, u1, c22):
    """Add a pair's diagonal block [[a00, a01, u0], [a01, a11, u1], [u0, u1, c22]] at offset ``b`` of the flat
    diagonal blocks."""
    dg[b] += a00
    dg[b + _U(1)] += a01
    dg[b + _U(3)] += a01
    dg[b + _U(4)] += a11
    dg[b + _U(2)] += u0
    dg[b + _U(5)] += u1
    dg[b + _U(6)] += u0
    dg[b + _U(7)] += u1
    dg[b + _U(8)] += c22


def natural_order(n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(didx, slot, trans) for ``assemble`` in the natural order: diag[k] = R[k, k], off[p] = R[pi[p], pj[p]]."""
    return np.arange(n, dtype=np.int64), np.arange(m, dtype=np.int64), np.zeros(m, np.bool_)
