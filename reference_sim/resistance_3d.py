"""The 6N x 6N resistance matrix of spheres (6 dof each), as 3x3 blocks on the graph of particle halves.

Unknowns per particle k: q[6k:6k+3] = U (non-affine translation), q[6k+3:6k+6] = Omega (non-affine rotation),
right-handed x (flow), y (gradient), z (vorticity). The pair coefficients are the 2D model's
(resistance.static_table and step_coefficients: the same Jeffrey-Onishi leading terms, gap factors and
dashpot); here they fill the full tensors of Jeffrey and Onishi with n = d/r from i to j:

    A^ab = XA_ab nn + YA_ab (I - nn),  B^ab = YB_ab eps.n  ((eps.n)_kl = eps_klm n_m),  C^ab = YC_ab (I - nn)

and R[a, b] = [[A^ab, (B^ba)^T], [B^ab, C^ab]] (no XC term in LF-DEM's tangential model). The blocks go to
the solver's 3x3 block graph of 2N nodes, node 2k the translation and 2k + 1 the rotation of particle k, so
the 2D block Cholesky and PCG (solver.py) solve it unchanged.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .resistance import C_XA, C_YA, C_YB11, C_YB21, C_YC11, C_YC12, C_YC22, MODE_NONE, slip_stiffness


def solver_pairs(n: int, pi: np.ndarray, pj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Node pairs of the block graph: (2k, 2k+1) for particle k at index k, then for particle pair p the
    blocks (t_i, t_j), (t_i, r_j), (r_i, t_j), (r_i, r_j) at n + 4p + 0..3 (t = 2k, r = 2k + 1)."""
    k = np.arange(n, dtype=np.int64)
    ti, tj = 2 * np.asarray(pi, np.int64), 2 * np.asarray(pj, np.int64)
    spi = np.concatenate([2 * k, np.column_stack([ti, ti, ti + 1, ti + 1]).ravel()])
    spj = np.concatenate([2 * k + 1, np.column_stack([tj, tj + 1, tj, tj + 1]).ravel()])
    return spi, spj


def natural_order_3d(n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(didx, slot, trans) for ``assemble_3d`` in the natural node order (node 2k + h at index 2k + h)."""
    return np.arange(2 * n, dtype=np.int64), np.arange(n + 4 * m, dtype=np.int64), np.zeros(n + 4 * m, np.bool_)


@njit(cache=True, inline="always")
def _add_sym(blk, x, y, nx, ny, nz):
    """blk += x nn + y (I - nn)."""
    n0 = (nx, ny, nz)
    for r in range(3):
        for c in range(3):
            blk[r, c] += (x - y) * n0[r] * n0[c]
        blk[r, r] += y


@njit(cache=True, inline="always")
def _add_eps(blk, s, nx, ny, nz):
    """blk += s eps.n, (eps.n)_kl = eps_klm n_m (blk v = s v x n)."""
    blk[0, 1] += s * nz
    blk[0, 2] -= s * ny
    blk[1, 0] -= s * nz
    blk[1, 2] += s * nx
    blk[2, 0] += s * ny
    blk[2, 1] -= s * nx


@njit(cache=True, inline="always")
def _add_outer(blk, c, a0, a1, a2, b0, b1, b2, transposed):
    """blk += c a b^T, or c b a^T for a block stored transposed."""
    a = (a0, a1, a2)
    b = (b0, b1, b2)
    for r in range(3):
        for k in range(3):
            blk[r, k] += c * (b[r] * a[k] if transposed else a[r] * b[k])


@njit(cache=True, inline="always")
def _subtract_along_slip(p, i, j, q0, pc, nx, ny, nz, didx, slot, trans, diag, off):
    """R -= g v v^T for a sliding contact p, whose static tangential stiffness forces.implicit_springs added in
    full: what stays is the stiffness across its friction direction s. v . q = s . w, the slip along s:
    v = -s on U_i, s on U_j, a_i c on Omega_i, a_j c on Omega_j, c = s x n (slip_stiffness: g, g a_i, g a_j, s)."""
    g, gi, gj, sx, sy, sz = slip_stiffness(pc, p)
    cx, cy, cz = sy * nz - sz * ny, sz * nx - sx * nz, sx * ny - sy * nx
    _add_outer(diag[didx[2 * i]], -g, sx, sy, sz, sx, sy, sz, False)
    _add_outer(diag[didx[2 * j]], -g, sx, sy, sz, sx, sy, sz, False)
    _add_outer(diag[didx[2 * i + 1]], -gi * gi / g, cx, cy, cz, cx, cy, cz, False)
    _add_outer(diag[didx[2 * j + 1]], -gj * gj / g, cx, cy, cz, cx, cy, cz, False)
    _add_outer(off[slot[i]], gi, sx, sy, sz, cx, cy, cz, trans[i])  # R[t_i, r_i] -= g (-s)(a_i c)^T
    _add_outer(off[slot[j]], -gj, sx, sy, sz, cx, cy, cz, trans[j])  # R[t_j, r_j] -= g s (a_j c)^T
    _add_outer(off[slot[q0]], g, sx, sy, sz, sx, sy, sz, trans[q0])  # R[t_i, t_j] -= g (-s) s^T
    _add_outer(off[slot[q0 + 1]], gj, sx, sy, sz, cx, cy, cz, trans[q0 + 1])  # R[t_i, r_j] -= g (-s)(a_j c)^T
    _add_outer(off[slot[q0 + 2]], -gi, cx, cy, cz, sx, sy, sz, trans[q0 + 2])  # R[r_i, t_j] -= g (a_i c) s^T
    _add_outer(off[slot[q0 + 3]], -gi * gj / g, cx, cy, cz, cx, cy, cz, trans[q0 + 3])  # R[r_i, r_j]


@njit(cache=True)
def assemble_3d(radii, sd_coeff, pi, pj, nvec, pc, mode, didx, slot, trans, diag, off):
    """R as node blocks: diag[didx[node]] (2N,3,3) and off[slot[s]] (N + 4M,3,3) for the node pairs of
    ``solver_pairs`` (R[spi[s], spj[s]], transposed if trans[s]).

    One-body drag sd_coeff (a I, 4/3 a^3 I) plus, per interacting pair, lubrication or dashpot blocks:
    R[t_i, t_i] += A, R[t_j, t_j] += A, R[r_i, t_i] += YB11 eps.n, R[r_j, t_j] -= YB21 eps.n,
    R[r_i, r_i] += YC11 P, R[r_j, r_j] += YC22 P with P = I - nn; R[t_i, t_j] = -A,
    R[t_i, r_j] = -YB21 eps.n, R[r_i, t_j] = -YB11 eps.n, R[r_i, r_j] = YC12 P (XA12 = -XA, YB12 = -YB11,
    YB22 = -YB21, (eps.n)^T = -eps.n).
    """
    n = radii.shape[0]
    for k in range(n):
        a = radii[k]
        t = didx[2 * k]
        r = didx[2 * k + 1]
        diag[t, :, :] = 0.0
        diag[r, :, :] = 0.0
        off[slot[k], :, :] = 0.0
        for c in range(3):
            diag[t, c, c] = sd_coeff * a
            diag[r, c, c] = sd_coeff * (4.0 / 3.0) * a * a * a
    for p in range(pi.shape[0]):
        q0 = n + 4 * p
        for c in range(4):
            off[slot[q0 + c], :, :] = 0.0
        if mode[p] == MODE_NONE:
            continue
        i = pi[p]
        j = pj[p]
        nx, ny, nz = nvec[p, 0], nvec[p, 1], nvec[p, 2]
        xa = pc[p, C_XA]
        ya = pc[p, C_YA]
        yb11 = pc[p, C_YB11]
        yb21 = pc[p, C_YB21]
        _add_sym(diag[didx[2 * i]], xa, ya, nx, ny, nz)
        _add_sym(diag[didx[2 * j]], xa, ya, nx, ny, nz)
        _add_sym(diag[didx[2 * i + 1]], 0.0, pc[p, C_YC11], nx, ny, nz)
        _add_sym(diag[didx[2 * j + 1]], 0.0, pc[p, C_YC22], nx, ny, nz)
        # R[t_k, r_k] = (B^kk)^T: -YB11 eps.n for i, +YB21 eps.n for j (sign flipped when stored transposed)
        _add_eps(off[slot[i]], -yb11 if not trans[i] else yb11, nx, ny, nz)
        _add_eps(off[slot[j]], yb21 if not trans[j] else -yb21, nx, ny, nz)
        _add_sym(off[slot[q0]], -xa, -ya, nx, ny, nz)
        _add_eps(off[slot[q0 + 1]], -yb21 if not trans[q0 + 1] else yb21, nx, ny, nz)
        _add_eps(off[slot[q0 + 2]], -yb11 if not trans[q0 + 2] else yb11, nx, ny, nz)
        _add_sym(off[slot[q0 + 3]], 0.0, pc[p, C_YC12], nx, ny, nz)
        if slip_stiffness(pc, p)[0] > 0.0:
            _subtract_along_slip(p, i, j, q0, pc, nx, ny, nz, didx, slot, trans, diag, off)
