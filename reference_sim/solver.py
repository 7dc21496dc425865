"""Sparse SPD solver for the 3N x 3N resistance matrix: block (3x3) Cholesky with a fill-reducing ordering,
used as the preconditioner of a conjugate-gradient iteration on one or two right-hand sides at once.

Everything runs in the permuted (elimination) order. The matrix is assembled straight into it: diagonal
blocks ``diag`` (N,3,3) and, per candidate pair, one strictly lower block in a row-form slot of ``off``
(M,3,3), so the factorisation and the matvec read contiguous blocks without pair indirection or
transposition. Vectors are (N, 6): permuted particle k holds lane 0 in columns 0-2 and lane 1 in columns
3-5, and each matrix or factor block is loaded once for both lanes.

The root supernode of the elimination tree (the last separator, about 80 particles at N = 500) is factorised
as one dense block: the sparse factorisation leaves its Schur complement in a dense matrix, a dense Cholesky
with vectorised inner loops finishes it, and its blocks join the sparse factor. The sparse code is at its
scalar limit there (3x3 block products in registers, no SIMD), with about half of the work at N = 500.

A factorisation of an older matrix remains an excellent preconditioner for a few time steps, so the
simulation refactorises only when CG needs more than a few iterations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# FMA contraction changes results at round-off only, far below the CG tolerance. The sparse kernels do not
# allow reassociation (LLVM would vectorise their short indirect reductions with slow gathers); the dense
# Cholesky does (contiguous reductions). No finite-math flags: the positive-definiteness tests rely on
# comparisons with NaN.
_FAST = {"contract"}
_DENSE = {"contract", "reassoc"}
# In the hot loops indices are cast to unsigned (_U, np.uint64) where they only index arrays: numba then drops
# its negative-index wraparound, 5-14 % of the sweep, matvec and factorisation time (results bitwise equal).
# Unsigned values must not meet signed ones in arithmetic (numba would promote the mix to float).
# The kernels also index flat views (reshape(-1)) of the block arrays (k, 3, 3) and vectors (N, 6) at 9 k and
# 6 k: numba does not know the trailing sides are 3 and 6, so 3D/2D indexing multiplies by them at run time and
# sets up every short inner loop with a handful of such products (flat: the preconditioner's sweeps 17 % faster,
# the matvec 10 %; results bitwise equal).
_U = np.uint64
_VISIT_WORK = 3  # factorize: a visit of the exact pattern (ereach, zero test) costs about 3 block products (3D)
MAX_ROOT = 200  # particles in the dense root block at most (its workspace is (3 MAX_ROOT)^2 doubles)


@njit(cache=True)
def symbolic(n, pi, pj, perm):
    """Row-form pattern of the permuted lower triangle, elimination tree and column counts of L.

    Returns (iperm, rowptr, col, slot, trans, parent, colptr, t0). Row k of the permuted matrix holds the blocks
    in slots rowptr[k]:rowptr[k+1] with columns col (< k, ascending). Pair p lands in slot[p], as R[j, i] =
    R[i, j]^T if trans[p]. Nodes t0..n-1 form the root supernode (a chain whose columns of L are dense, at most
    MAX_ROOT nodes), factorised as one dense block.
    """
    iperm = np.empty(n, np.int64)
    for k in range(n):
        iperm[perm[k]] = k
    m = pi.shape[0]
    rowv = np.empty(m, np.int64)
    colv = np.empty(m, np.int64)
    trans = np.empty(m, np.bool_)
    for p in range(m):
        a = iperm[pi[p]]
        b = iperm[pj[p]]
        rowv[p] = max(a, b)
        colv[p] = min(a, b)
        trans[p] = a < b
    order = np.argsort(rowv * n + colv)
    slot = np.empty(m, np.int64)
    col = np.empty(m, np.int64)
    cnt = np.zeros(n + 1, np.int64)
    for t in range(m):
        p = order[t]
        slot[p] = t
        col[t] = colv[p]
        cnt[rowv[p] + 1] += 1
    rowptr = np.cumsum(cnt)
    # elimination tree (Liu, path compression)
    parent = -np.ones(n, np.int64)
    ancestor = -np.ones(n, np.int64)
    for k in range(n):
        for q in range(rowptr[k], rowptr[k + 1]):
            i = col[q]
            while i != -1 and i < k:
                inext = ancestor[i]
                ancestor[i] = k
                if inext == -1:
                    parent[i] = k
                i = inext
    # column counts from the row patterns (ereach)
    colcount = np.zeros(n, np.int64)
    mark = -np.ones(n, np.int64)
    for k in range(n):
        mark[k] = k
        for q in range(rowptr[k], rowptr[k + 1]):
            i = col[q]
            while mark[i] != k:
                colcount[i] += 1
                mark[i] = k
                i = parent[i]
    # root supernode: j - 1 joins while parent[j - 1] = j and column j - 1 is column j plus row j
    t0 = n - 1 if n > 0 else 0
    while t0 > 0 and n - t0 < MAX_ROOT and parent[t0 - 1] == t0 and colcount[t0 - 1] == colcount[t0] + 1:
        t0 -= 1
    colptr = np.zeros(n + 1, np.int64)
    for k in range(n):
        colptr[k + 1] = colptr[k] + colcount[k]
    return iperm, rowptr, col, slot, trans, parent, colptr, t0


@njit(cache=True, fastmath=_DENSE)
def dense_cholesky(a, m):
    """In-place lower Cholesky of the leading m x m block of ``a`` (row-major, lower part read and written).

    Crout order: entry (i, j) is a dot product of rows i and j (contiguous, vectorised). Two columns (j, j+1)
    and four rows at a time share the loads of the dot products; column j + 1 gets its k = j term once column
    j is final. False if not positive definite.
    """
    j = 0
    while j < m:
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        if not s > 0.0:
            return False
        d0 = math.sqrt(s)
        a[j, j] = d0
        inv0 = 1.0 / d0
        if j + 1 == m:
            return True
        s = a[j + 1, j]
        for k in range(j):
            s -= a[j + 1, k] * a[j, k]
        l10 = s * inv0
        a[j + 1, j] = l10
        s = a[j + 1, j + 1]
        for k in range(j + 1):
            s -= a[j + 1, k] * a[j + 1, k]
        if not s > 0.0:
            return False
        d1 = math.sqrt(s)
        a[j + 1, j + 1] = d1
        inv1 = 1.0 / d1
        i = j + 2
        while i + 3 < m:
            s00 = a[i, j]
            s10 = a[i + 1, j]
            s20 = a[i + 2, j]
            s30 = a[i + 3, j]
            s01 = a[i, j + 1]
            s11 = a[i + 1, j + 1]
            s21 = a[i + 2, j + 1]
            s31 = a[i + 3, j + 1]
            for k in range(j):
                v0 = a[j, k]
                v1 = a[j + 1, k]
                x0 = a[i, k]
                x1 = a[i + 1, k]
                x2 = a[i + 2, k]
                x3 = a[i + 3, k]
                s00 -= x0 * v0
                s10 -= x1 * v0
                s20 -= x2 * v0
                s30 -= x3 * v0
                s01 -= x0 * v1
                s11 -= x1 * v1
                s21 -= x2 * v1
                s31 -= x3 * v1
            s00 *= inv0
            s10 *= inv0
            s20 *= inv0
            s30 *= inv0
            a[i, j] = s00
            a[i + 1, j] = s10
            a[i + 2, j] = s20
            a[i + 3, j] = s30
            a[i, j + 1] = (s01 - s00 * l10) * inv1
            a[i + 1, j + 1] = (s11 - s10 * l10) * inv1
            a[i + 2, j + 1] = (s21 - s20 * l10) * inv1
            a[i + 3, j + 1] = (s31 - s30 * l10) * inv1
            i += 4
        while i < m:
            s0 = a[i, j]
            s1 = a[i, j + 1]
            for k in range(j):
                s0 -= a[i, k] * a[j, k]
                s1 -= a[i, k] * a[j + 1, k]
            s0 *= inv0
            a[i, j] = s0
            a[i, j + 1] = (s1 - s0 * l10) * inv1
            i += 1
        j += 2
    return True


@njit(cache=True, inline="always")
def _block(a, b):
    """The 3x3 block at offset ``b`` (unsigned) of a flat block array, as nine scalars, row-major; inlined, they
    stay in registers."""
    return (a[b], a[b + _U(1)], a[b + _U(2)], a[b + _U(3)], a[b + _U(4)], a[b + _U(5)], a[b + _U(6)],
            a[b + _U(7)], a[b + _U(8)])


@njit(cache=True, inline="always")
def _lower(a, b):
    """Lower triangle of the 3x3 block at offset ``b`` of a flat block array, as (00, 10, 11, 20, 21, 22)."""
    return a[b], a[b + _U(3)], a[b + _U(4)], a[b + _U(6)], a[b + _U(7)], a[b + _U(8)]


@njit(cache=True, inline="always")
def _mul(m, v0, v1, v2):
    """M v for a block from _block."""
    return (m[0] * v0 + m[1] * v1 + m[2] * v2, m[3] * v0 + m[4] * v1 + m[5] * v2,
            m[6] * v0 + m[7] * v1 + m[8] * v2)


@njit(cache=True, inline="always")
def _tmul(m, v0, v1, v2):
    """M^T v for a block from _block."""
    return (m[0] * v0 + m[3] * v1 + m[6] * v2, m[1] * v0 + m[4] * v1 + m[7] * v2,
            m[2] * v0 + m[5] * v1 + m[8] * v2)


@njit(cache=True, inline="always")
def _sub_mul(x, b, m, v0, v1, v2):
    """x[b:b+3] -= M v for a block from _block (x flat, ``b`` unsigned)."""
    a0, a1, a2 = _mul(m, v0, v1, v2)
    x[b] -= a0
    x[b + _U(1)] -= a1
    x[b + _U(2)] -= a2


@njit(cache=True, inline="always")
def _get(w, b):
    """w[b:b+3] of a flat array (``b`` unsigned)."""
    return w[b], w[b + _U(1)], w[b + _U(2)]


@njit(cache=True, inline="always")
def _put(w, b, v0, v1, v2):
    """w[b:b+3] = v for a flat array (``b`` unsigned)."""
    w[b] = v0
    w[b + _U(1)] = v1
    w[b + _U(2)] = v2


@njit(cache=True, inline="always")
def _lmul(e, v0, v1, v2):
    """E v for a lower triangle from _lower."""
    return e[0] * v0, e[1] * v0 + e[2] * v1, e[3] * v0 + e[4] * v1 + e[5] * v2


@njit(cache=True, inline="always")
def _ltmul(e, v0, v1, v2):
    """E^T v for a lower triangle from _lower."""
    return e[0] * v0 + e[1] * v1 + e[3] * v2, e[2] * v1 + e[4] * v2, e[5] * v2


@njit(cache=True, inline="always")
def _chol3_inv(d00, d10, d11, d20, d21, d22, out):
    """out = L^{-1} with d = L L^T (3x3, lower part given); returns False if d is not positive definite."""
    if not d00 > 0.0:
        return False
    l00 = math.sqrt(d00)
    l10 = d10 / l00
    l20 = d20 / l00
    t = d11 - l10 * l10
    if not t > 0.0:
        return False
    l11 = math.sqrt(t)
    l21 = (d21 - l20 * l10) / l11
    t = d22 - l20 * l20 - l21 * l21
    if not t > 0.0:
        return False
    l22 = math.sqrt(t)
    i00 = 1.0 / l00
    i11 = 1.0 / l11
    i22 = 1.0 / l22
    i10 = -l10 * i00 * i11
    i21 = -l21 * i11 * i22
    i20 = -(l20 * i00 + l21 * i10) * i22
    out[0, 0] = i00
    out[0, 1] = 0.0
    out[0, 2] = 0.0
    out[1, 0] = i10
    out[1, 1] = i11
    out[1, 2] = 0.0
    out[2, 0] = i20
    out[2, 1] = i21
    out[2, 2] = i22
    return True


@njit(cache=True, inline="always")
def _keep(dv, k, lv, q, tau2):
    """|L_kk^{-1} L_kj|_F^2 >= tau^2 for block q of row k (flat dinv ``dv``, lower triangular, and flat ``lv``)."""
    g = _lower(dv, _U(9) * _U(k))
    b = _U(9) * _U(q)
    s = 0.0
    for c in range(3):
        v0, v1, v2 = _lmul(g, lv[b + _U(c)], lv[b + _U(3 + c)], lv[b + _U(6 + c)])
        s += v0 * v0 + v1 * v1 + v2 * v2
    return s >= tau2


@njit(cache=True, fastmath=_FAST)
def factorize(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, tau, pcolptr, prow, pval,
              incomplete):
    """Block Cholesky of the permuted matrix, P R P^T = L L^T, and its preconditioner copy (pcolptr, prow, pval)
    without the blocks whose effect |L_kk^{-1} L_kj|_F is below ``tau``; dinv = L_kk^{-1}. Returns the work done
    in 3x3 block products (integrator.solve_lanes prices it against a PCG iteration; calibrated on the kernels'
    times), -1 if a pivot is not positive definite.

    Exact (``incomplete`` False): up-looking over the columns j < t0, off-diagonal L blocks by columns in (lrow,
    lval); the rows k >= t0 leave the Schur complement of the root supernode, which dense_cholesky factorises;
    then the thinned copy. On N = 500 (phi 0.76) tau = 1e-3 keeps about 60 % of the blocks and leaves the PCG
    residual history unchanged to plotting accuracy.

    Incomplete: every row up-looking (no dense root), each block of row k dropped as soon as the row's pivot is
    known, so later rows are eliminated with the kept blocks only: the work follows the kept fill, not the exact
    one (3D, N = 500, tau = 0.1: 6 ms against 125 ms, 5.4k of 126k blocks, the same PCG iterations as the
    thinned exact factor). The kept blocks are a subset of the exact pattern, so the exact pattern's storage
    holds them. Its pivots include the dropped blocks' contributions; for an SPD matrix they can still fail,
    where the caller falls back on the exact factor.
    """
    if incomplete:
        t0 = n
    lv = lval.reshape(-1)
    dv = dinv.reshape(-1)
    of = off.reshape(-1)
    dg = diag.reshape(-1)
    x = np.zeros(9 * n)
    nxt = colptr[:-1].copy()
    mark = -np.ones(n, np.int64)
    stack = np.empty(n, np.int64)
    path = np.empty(n, np.int64)
    keep = np.empty(colptr[n], np.bool_)
    pending = np.zeros(n, np.bool_)  # incomplete: row k's block of column stack[t] awaits the drop test
    work = 0
    tau2 = tau * tau
    nd = 3 * (n - t0)
    dense = np.empty((nd, nd))
    for k in range(n):
        # scatter row k of A and find its pattern (ereach) in topological order
        top = n
        mark[k] = k
        for q in range(rowptr[k], rowptr[k + 1]):
            i = col[q]
            xb = _U(9) * _U(i)
            ob = _U(9) * _U(q)
            for t in range(9):
                x[xb + _U(t)] = of[ob + _U(t)]
            ln = 0
            while mark[i] != k:
                path[ln] = i
                ln += 1
                mark[i] = k
                i = parent[i]
            while ln > 0:
                ln -= 1
                top -= 1
                stack[top] = path[ln]
        d00, d10, d11, d20, d21, d22 = _lower(dg, _U(9) * _U(k))
        for t in range(top, n):
            j = stack[t]
            if j >= t0:
                continue  # root columns: eliminated by dense_cholesky
            work += _VISIT_WORK
            xb = _U(9) * _U(j)
            if incomplete:
                mag = 0.0
                for c in range(9):
                    mag += abs(x[xb + _U(c)])
                pending[t] = mag > 0.0
                if not pending[t]:
                    continue  # fill of the exact pattern that the dropped blocks never created
            # L_kj = X_j L_jj^{-T} (dinv_j lower triangular)
            e = _lower(dv, xb)
            g0, g1, g2 = _get(x, xb)
            l00, l01, l02 = _lmul(e, g0, g1, g2)
            g0, g1, g2 = _get(x, xb + _U(3))
            l10, l11, l12 = _lmul(e, g0, g1, g2)
            g0, g1, g2 = _get(x, xb + _U(6))
            l20, l21, l22 = _lmul(e, g0, g1, g2)
            for c in range(9):
                x[xb + _U(c)] = 0.0
            # X_i -= L_kj L_ij^T for the rows i < k already in column j
            work += 1 + nxt[j] - colptr[j]
            for q in range(_U(colptr[j]), _U(nxt[j])):
                ib = _U(9) * _U(lrow[q])
                m = _block(lv, _U(9) * q)
                _sub_mul(x, ib, m, l00, l01, l02)
                _sub_mul(x, ib + _U(3), m, l10, l11, l12)
                _sub_mul(x, ib + _U(6), m, l20, l21, l22)
            d00 -= l00 * l00 + l01 * l01 + l02 * l02
            d10 -= l10 * l00 + l11 * l01 + l12 * l02
            d11 -= l10 * l10 + l11 * l11 + l12 * l12
            d20 -= l20 * l00 + l21 * l01 + l22 * l02
            d21 -= l20 * l10 + l21 * l11 + l22 * l12
            d22 -= l20 * l20 + l21 * l21 + l22 * l22
            q = nxt[j]
            lrow[q] = k
            b = _U(9) * _U(q)
            _put(lv, b, l00, l01, l02)
            _put(lv, b + _U(3), l10, l11, l12)
            _put(lv, b + _U(6), l20, l21, l22)
            if not incomplete:
                nxt[j] += 1
        if k < t0:
            if not _chol3_inv(d00, d10, d11, d20, d21, d22, dinv[k]):
                return -1
            # thinning: keep the blocks of row k with |L_kk^{-1} L_kj|_F >= tau (incomplete: only those stay in L)
            for t in range(top, n):
                j = stack[t]
                if j < t0 and not incomplete:
                    q = nxt[j] - 1
                    keep[q] = _keep(dv, k, lv, q, tau2)
                elif j < t0 and pending[t] and _keep(dv, k, lv, nxt[j], tau2):
                    keep[nxt[j]] = True
                    nxt[j] += 1
        else:
            # row k of the root's Schur complement: what is left in x and d
            a = 3 * (k - t0)
            for i in range(t0, k):
                b = 3 * (i - t0)
                xb = _U(9) * _U(i)
                for r in range(3):
                    for c in range(3):
                        dense[a + r, b + c] = x[xb + _U(3 * r + c)]
                for c in range(9):
                    x[xb + _U(c)] = 0.0
            dense[a, a] = d00
            dense[a + 1, a] = d10
            dense[a + 1, a + 1] = d11
            dense[a + 2, a] = d20
            dense[a + 2, a + 1] = d21
            dense[a + 2, a + 2] = d22
    if not dense_cholesky(dense, nd):
        return -1
    work += (n - t0) ** 3 // 3
    # the root's blocks into L (its columns are dense: column j holds rows j+1..n-1) and its L_kk^{-1}
    for k in range(t0, n):
        a = 3 * (k - t0)
        for j in range(t0, k):
            b = 3 * (j - t0)
            q = colptr[j] + k - j - 1
            lrow[q] = k
            for r in range(3):
                for c in range(3):
                    lval[q, r, c] = dense[a + r, b + c]
        l00 = dense[a, a]
        l10 = dense[a + 1, a]
        l11 = dense[a + 1, a + 1]
        l20 = dense[a + 2, a]
        l21 = dense[a + 2, a + 1]
        l22 = dense[a + 2, a + 2]
        i00 = 1.0 / l00
        i11 = 1.0 / l11
        i22 = 1.0 / l22
        i10 = -l10 * i00 * i11
        dinv[k, 0, 0] = i00
        dinv[k, 0, 1] = 0.0
        dinv[k, 0, 2] = 0.0
        dinv[k, 1, 0] = i10
        dinv[k, 1, 1] = i11
        dinv[k, 1, 2] = 0.0
        dinv[k, 2, 0] = -(l20 * i00 + l21 * i10) * i22
        dinv[k, 2, 1] = -l21 * i11 * i22
        dinv[k, 2, 2] = i22
    m = 0
    for j in range(n):
        pcolptr[j] = m
        for q in range(colptr[j], nxt[j] if j < t0 else colptr[j + 1]):
            k = lrow[q]
            # rows < t0 were tested when their row was finished; the root rows only now have L_kk^{-1}
            if keep[q] if k < t0 else _keep(dv, k, lv, q, tau2):
                prow[m] = k
                for r in range(3):
                    for c in range(3):
                        pval[m, r, c] = lval[q, r, c]
                m += 1
    pcolptr[n] = m
    return work


@njit(cache=True)
def factor_preconditioner(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, tau, pcolptr, prow,
                          pval, incomplete):
    """``factorize``, incomplete if asked; where the incomplete factor breaks down (it can for an SPD matrix), the
    exact one. Returns factorize's work, -1 if the matrix is not positive definite."""
    work = factorize(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, tau, pcolptr, prow, pval,
                     incomplete)
    if work < 0 and incomplete:
        work = factorize(n, t0, diag, off, rowptr, col, parent, colptr, lrow, lval, dinv, tau, pcolptr, prow, pval,
                         False)
    return work


@njit(cache=True, fastmath=_FAST)
def precondition(n, colptr, lrow, lval, dinv, w, two):
    """w <- (L L^T)^{-1} w (permuted order), lane 0 and, if ``two``, lane 1."""
    lv = lval.reshape(-1)
    dv = dinv.reshape(-1)
    wf = w.reshape(-1)
    z0 = z1 = z2 = u0 = u1 = u2 = 0.0
    for j in range(_U(n)):
        e = _lower(dv, _U(9) * j)
        o = _U(6) * j
        g0, g1, g2 = _get(wf, o)
        z0, z1, z2 = _lmul(e, g0, g1, g2)
        _put(wf, o, z0, z1, z2)
        if two:
            g0, g1, g2 = _get(wf, o + _U(3))
            u0, u1, u2 = _lmul(e, g0, g1, g2)
            _put(wf, o + _U(3), u0, u1, u2)
        for q in range(_U(colptr[j]), _U(colptr[j + 1])):
            i = _U(6) * _U(lrow[q])
            m = _block(lv, _U(9) * q)
            _sub_mul(wf, i, m, z0, z1, z2)
            if two:
                _sub_mul(wf, i + _U(3), m, u0, u1, u2)
    for jj in range(n - 1, -1, -1):
        j = _U(jj)
        s0 = s1 = s2 = 0.0
        u0 = u1 = u2 = 0.0
        for q in range(_U(colptr[j]), _U(colptr[j + _U(1)])):
            i = _U(6) * _U(lrow[q])
            m = _block(lv, _U(9) * q)
            g0, g1, g2 = _get(wf, i)
            a0, a1, a2 = _tmul(m, g0, g1, g2)
            s0 += a0
            s1 += a1
            s2 += a2
            if two:
                g0, g1, g2 = _get(wf, i + _U(3))
                a0, a1, a2 = _tmul(m, g0, g1, g2)
                u0 += a0
                u1 += a1
                u2 += a2
        e = _lower(dv, _U(9) * j)
        o = _U(6) * j
        w0, w1, w2 = _get(wf, o)
        a0, a1, a2 = _ltmul(e, w0 - s0, w1 - s1, w2 - s2)
        _put(wf, o, a0, a1, a2)
        if two:
            w0, w1, w2 = _get(wf, o + _U(3))
            a0, a1, a2 = _ltmul(e, w0 - u0, w1 - u1, w2 - u2)
            _put(wf, o + _U(3), a0, a1, a2)


@njit(cache=True, fastmath=_FAST)
def matvec(n, diag, off, rowptr, col, x, y, two):
    """y = R x in the permuted row form, lane 0 and, if ``two``, lane 1 (one pass over the blocks)."""
    dg = diag.reshape(-1)
    of = off.reshape(-1)
    xf = x.reshape(-1)
    yf = y.reshape(-1)
    a3 = a4 = a5 = 0.0
    for k in range(_U(n)):
        d = _block(dg, _U(9) * k)
        o = _U(6) * k
        x0, x1, x2 = _get(xf, o)
        a0, a1, a2 = _mul(d, x0, x1, x2)
        x3 = x4 = x5 = 0.0
        if two:
            x3, x4, x5 = _get(xf, o + _U(3))
            a3, a4, a5 = _mul(d, x3, x4, x5)
        for q in range(_U(rowptr[k]), _U(rowptr[k + _U(1)])):
            c = _U(6) * _U(col[q])
            m = _block(of, _U(9) * q)
            g0, g1, g2 = _get(xf, c)
            b0, b1, b2 = _mul(m, g0, g1, g2)
            a0 += b0
            a1 += b1
            a2 += b2
            b0, b1, b2 = _tmul(m, x0, x1, x2)
            y0, y1, y2 = _get(yf, c)
            _put(yf, c, y0 + b0, y1 + b1, y2 + b2)
            if two:
                g0, g1, g2 = _get(xf, c + _U(3))
                b0, b1, b2 = _mul(m, g0, g1, g2)
                a3 += b0
                a4 += b1
                a5 += b2
                b0, b1, b2 = _tmul(m, x3, x4, x5)
                y0, y1, y2 = _get(yf, c + _U(3))
                _put(yf, c + _U(3), y0 + b0, y1 + b1, y2 + b2)
        # rows above k only add to columns below them: y[k] is complete up to the rows still to come
        _put(yf, o, a0, a1, a2)
        if two:
            _put(yf, o + _U(3), a3, a4, a5)


@njit(cache=True, inline="always")
def _dot(a, b, n, o):
    """Lane dot product sum_k sum_c a[6 k + o + c] b[6 k + o + c] of flat (N, 6) vectors, three independent partial
    sums (``o`` unsigned)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for k in range(_U(n)):
        i = _U(6) * k + o
        s0 += a[i] * b[i]
        s1 += a[i + _U(1)] * b[i + _U(1)]
        s2 += a[i + _U(2)] * b[i + _U(2)]
    return s0 + s1 + s2


@njit(cache=True, inline="always")
def _step_lane(x, r, z, p, ap, alpha, n, o):
    """x += alpha p, r -= alpha ap and z = r on one lane of flat (N, 6) vectors; returns ||r||^2 (the partial sums
    of _dot, so bitwise its value)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for k in range(_U(n)):
        i = _U(6) * k + o
        for c in range(3):
            ic = i + _U(c)
            x[ic] += alpha * p[ic]
            v = r[ic] - alpha * ap[ic]
            r[ic] = v
            z[ic] = v
        s0 += r[i] * r[i]
        s1 += r[i + _U(1)] * r[i + _U(1)]
        s2 += r[i + _U(2)] * r[i + _U(2)]
    return s0 + s1 + s2


@njit(cache=True, fastmath=_FAST)
def pcg(n, diag, off, rowptr, col, colptr, lrow, lval, dinv, nlanes, b, x, thresh, max_iter, r, z, p, ap, res):
    """Preconditioned CG on lanes 0..nlanes-1 (1 or 2) of b (N, 6), warm-started from x; lane s stops when
    ||b_s - R x_s|| <= thresh[s] (an absolute bound; a lane with b_s = 0 gets x_s = 0). res[s] receives the
    residual norm lane s ended with. Returns the iterations used, or -1 if ``max_iter`` was not enough.

    When only lane 1 is left the sweeps still carry lane 0 (unused); put the slower right-hand side in lane 0.
    """
    rz = np.zeros(2)
    done = np.ones(2, np.bool_)
    bf = b.reshape(-1)
    xf = x.reshape(-1)
    rf = r.reshape(-1)
    zf = z.reshape(-1)
    pf = p.reshape(-1)
    apf = ap.reshape(-1)
    matvec(n, diag, off, rowptr, col, x, ap, nlanes == 2)
    alldone = True
    for s in range(nlanes):
        o = _U(3 * s)
        for k in range(_U(n)):
            for c in range(3):
                i = _U(6) * k + o + _U(c)
                rf[i] = bf[i] - apf[i]
        res[s] = math.sqrt(_dot(rf, rf, n, o))
        if _dot(bf, bf, n, o) == 0.0:
            x[:, 3 * s:3 * s + 3] = 0.0
            res[s] = 0.0
        elif res[s] > thresh[s]:
            done[s] = False
            alldone = False
    if alldone:
        return 0
    two = not done[1]
    zf[:] = rf
    precondition(n, colptr, lrow, lval, dinv, z, two)
    for s in range(nlanes):
        if not done[s]:
            o = _U(3 * s)
            rz[s] = _dot(rf, zf, n, o)
            for k in range(_U(n)):
                for c in range(3):
                    i = _U(6) * k + o + _U(c)
                    pf[i] = zf[i]
    for it in range(1, max_iter + 1):
        matvec(n, diag, off, rowptr, col, p, ap, two)
        alldone = True
        for s in range(nlanes):
            if done[s]:
                continue
            o = _U(3 * s)
            alpha = rz[s] / _dot(pf, apf, n, o)
            res[s] = math.sqrt(_step_lane(xf, rf, zf, pf, apf, alpha, n, o))
            if res[s] <= thresh[s]:
                done[s] = True
            else:
                alldone = False
        if alldone:
            return it
        two = not done[1]
        precondition(n, colptr, lrow, lval, dinv, z, two)
        for s in range(nlanes):
            if done[s]:
                continue
            o = _U(3 * s)
            t = _dot(rf, zf, n, o)
            beta = t / rz[s]
            rz[s] = t
            for k in range(_U(n)):
                for c in range(3):
                    i = _U(6) * k + o + _U(c)
                    pf[i] = zf[i] + beta * pf[i]
    return -1


@njit(cache=True)
def relative_thresholds(b, nlanes, tol, out):
    """out[s] = tol ||b_s|| for the lanes of b (N, 6): the residual bounds of a relative tolerance."""
    n = b.shape[0]
    bf = b.reshape(-1)
    for s in range(nlanes):
        out[s] = tol * math.sqrt(_dot(bf, bf, n, _U(3 * s)))
    return out


def minimum_degree_order(n: int, pi: np.ndarray, pj: np.ndarray) -> np.ndarray:
    """Multiple-minimum-degree elimination order (new -> old) of the particle graph, from SuperLU's MMD.

    On the N = 500 oracle configuration it gives 6.9k off-diagonal L blocks against 9.5k for geometric
    nested dissection and 20k for reverse Cuthill-McKee (docs/reference_sim.md).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    if n <= 2:
        return np.arange(n, dtype=np.int64)
    # the graph Laplacian plus the identity (SPD), built straight in CSC form with sorted rows: scipy's sparse
    # arithmetic took 1 ms of the 3.5 a reordering rebuild spends here
    m = pi.shape[0]
    nodes = np.arange(n)
    rows = np.concatenate([pi, pj, nodes])
    cols = np.concatenate([pj, pi, nodes])
    order = np.lexsort((rows, cols))
    values = np.concatenate([-np.ones(2 * m), np.bincount(rows[:2 * m], minlength=n) + 1.0])
    colptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])
    lap = sp.csc_matrix((values[order], rows[order], colptr), shape=(n, n))
    # only the column order is wanted, which SuperLU fixes before it factorises: an incomplete factor that drops
    # every off-diagonal entry gives the same order as the full LU at half the cost (1.1 -> 0.6 ms, N = 500)
    ilu = spl.spilu(lap, drop_tol=1.0, fill_factor=1.0, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                    options={"SymmetricMode": True})
    return np.argsort(ilu.perm_c).astype(np.int64)


class BlockCholesky:
    """Ordering, symbolic pattern, the permuted matrix (diag, off) and the numeric factor with its thinned
    preconditioner copy, for one candidate-pair list. ``assemble`` fills (diag, off); ``factor`` factorises."""

    SYMBOLIC = ("perm", "iperm", "rowptr", "col", "slot", "trans", "parent", "colptr")
    NUMERIC = ("diag", "off", "lrow", "lval", "dinv", "pcolptr", "prow", "pval")

    def __init__(self, n: int, pi: np.ndarray, pj: np.ndarray, perm: np.ndarray | None = None) -> None:
        self.n = n
        self.perm = minimum_degree_order(n, pi, pj) if perm is None else np.asarray(perm, np.int64)
        (self.iperm, self.rowptr, self.col, self.slot, self.trans, self.parent, self.colptr,
         t0) = symbolic(n, pi, pj, self.perm)
        self.t0 = int(t0)
        self._allocate(pi.shape[0])

    def _allocate(self, m: int) -> None:
        nnz = int(self.colptr[-1])
        self.diag = np.zeros((self.n, 3, 3))
        self.off = np.zeros((m, 3, 3))
        self.lrow = np.zeros(nnz, np.int64)
        self.lval = np.zeros((nnz, 3, 3))
        self.dinv = np.zeros((self.n, 3, 3))
        self.pcolptr = np.zeros(self.n + 1, np.int64)
        self.prow = np.zeros(nnz, np.int64)
        self.pval = np.zeros((nnz, 3, 3))

    def fresh(self) -> BlockCholesky:
        """A copy sharing the ordering and pattern, with its own zeroed numeric arrays."""
        c = BlockCholesky.__new__(BlockCholesky)
        c.n = self.n
        c.t0 = self.t0
        for k in self.SYMBOLIC:
            setattr(c, k, getattr(self, k))
        c._allocate(self.off.shape[0])
        return c

    def state(self) -> dict[str, np.ndarray]:
        """All arrays, for a checkpoint (``from_state`` restores them)."""
        out = {k: getattr(self, k) for k in self.SYMBOLIC + self.NUMERIC}
        out["t0"] = np.array(self.t0, np.int64)
        return out

    @classmethod
    def from_state(cls, n: int, state: dict[str, np.ndarray]) -> BlockCholesky:
        """The BlockCholesky saved by ``state``."""
        c = cls.__new__(cls)
        c.n = n
        c.t0 = int(state["t0"])
        for k in cls.SYMBOLIC + cls.NUMERIC:
            setattr(c, k, np.array(state[k]))
        return c

    @property
    def nnz_blocks(self) -> int:
        """Off-diagonal 3x3 blocks of L."""
        return int(self.colptr[-1])

    def factor(self, drop_tol: float = 0.0, incomplete: bool = False) -> bool:
        """Numeric factorisation of the assembled (diag, off) and its thinned preconditioner copy, exact or
        incomplete (``factor_preconditioner``: the exact one where the incomplete one breaks down); False if the
        matrix is not positive definite."""
        return factor_preconditioner(self.n, self.t0, self.diag, self.off, self.rowptr, self.col, self.parent,
                                     self.colptr, self.lrow, self.lval, self.dinv, drop_tol, self.pcolptr, self.prow,
                                     self.pval, incomplete) >= 0

    def solve(self, b: np.ndarray, x: np.ndarray, nlanes: int, tol: float, max_iter: int) -> int:
        """PCG (preconditioned by the thinned factor) on the permuted (N, 6) lanes of b, warm-started from x."""
        ws = [np.zeros_like(b) for _ in range(4)]
        thresh = relative_thresholds(b, nlanes, tol, np.zeros(2))
        return int(pcg(self.n, self.diag, self.off, self.rowptr, self.col, self.pcolptr, self.prow, self.pval,
                       self.dinv, nlanes, b, x, thresh, max_iter, *ws, np.zeros(2)))
