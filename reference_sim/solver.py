"""Sparse SPD solver for the 3N x 3N resistance matrix: block (3x3) Cholesky with a fill-reducing ordering,
used directly or as the preconditioner of a block-vector conjugate-gradient iteration.

The matrix is given as diagonal blocks (N,3,3) and pair blocks (M,3,3) (R[i, j] of pair (i, j), i < j).
A factorisation of an older matrix remains an excellent preconditioner for a few time steps, so the
simulation refactorises only when CG needs more than a few iterations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# --------------------------------------------------------------------------------------------------------------
# ordering: geometric nested dissection on the particle graph


@njit(cache=True)
def _nd_recurse(idx, xs, ys, adj_ptr, adj, side, order, pos_out, lo, hi, leaf):
    """Order idx[lo:hi]; separators last. Writes into order starting at pos_out[0]."""
    m = hi - lo
    if m <= leaf:
        for t in range(lo, hi):
            order[pos_out[0]] = idx[t]
            pos_out[0] += 1
        return
    sub = idx[lo:hi].copy()
    xmin = xs[sub].min()
    xmax = xs[sub].max()
    ymin = ys[sub].min()
    ymax = ys[sub].max()
    key = xs[sub] if xmax - xmin >= ymax - ymin else ys[sub]
    srt = np.argsort(key)
    sub = sub[srt]
    half = m // 2
    for t in range(m):
        side[sub[t]] = 1 if t < half else 2
    # separator: nodes of part 1 with a neighbour in part 2
    nsep = 0
    for t in range(half):
        v = sub[t]
        for q in range(adj_ptr[v], adj_ptr[v + 1]):
            if side[adj[q]] == 2:
                side[v] = 3
                nsep += 1
                break
    a = lo
    for t in range(m):
        if side[sub[t]] == 1:
            idx[a] = sub[t]
            a += 1
    b = a
    for t in range(m):
        if side[sub[t]] == 2:
            idx[b] = sub[t]
            b += 1
    c = b
    for t in range(m):
        if side[sub[t]] == 3:
            idx[c] = sub[t]
            c += 1
    for t in range(m):
        side[sub[t]] = 0
    if a - lo == 0 or b - a == 0:  # degenerate split: stop recursing
        for t in range(lo, hi):
            order[pos_out[0]] = idx[t]
            pos_out[0] += 1
        return
    _nd_recurse(idx, xs, ys, adj_ptr, adj, side, order, pos_out, lo, a, leaf)
    _nd_recurse(idx, xs, ys, adj_ptr, adj, side, order, pos_out, a, b, leaf)
    for t in range(b, c):
        order[pos_out[0]] = idx[t]
        pos_out[0] += 1


@njit(cache=True)
def _adjacency(n, pi, pj):
    deg = np.zeros(n + 1, np.int64)
    for p in range(pi.shape[0]):
        deg[pi[p] + 1] += 1
        deg[pj[p] + 1] += 1
    ptr = np.cumsum(deg)
    fill = ptr[:-1].copy()
    adj = np.empty(2 * pi.shape[0], np.int64)
    for p in range(pi.shape[0]):
        adj[fill[pi[p]]] = pj[p]
        fill[pi[p]] += 1
        adj[fill[pj[p]]] = pi[p]
        fill[pj[p]] += 1
    return ptr, adj


@njit(cache=True)
def nested_dissection(pos, n, pi, pj, leaf=8):
    """Fill-reducing elimination order: recursive coordinate bisection, separator = part-1 nodes touching part 2.

    Periodic images need no special case: the boundary vertices of a part include both cut lines.
    Returns perm (new -> old).
    """
    ptr, adj = _adjacency(n, pi, pj)
    idx = np.arange(n)
    side = np.zeros(n, np.int8)
    order = np.empty(n, np.int64)
    pos_out = np.zeros(1, np.int64)
    _nd_recurse(idx, pos[:, 0].copy(), pos[:, 1].copy(), ptr, adj, side, order, pos_out, 0, n, leaf)
    return order


# --------------------------------------------------------------------------------------------------------------
# symbolic analysis


@njit(cache=True)
def symbolic(n, pi, pj, perm):
    """Pattern of the permuted lower triangle (row form) and the elimination tree with column counts.

    Returns (arow_ptr, arow_col, arow_pair, arow_trans, parent, colptr) where row k of the permuted matrix holds
    blocks at columns arow_col (< k) taken from pair arow_pair, transposed if arow_trans.
    """
    iperm = np.empty(n, np.int64)
    for k in range(n):
        iperm[perm[k]] = k
    m = pi.shape[0]
    cnt = np.zeros(n + 1, np.int64)
    for p in range(m):
        a = iperm[pi[p]]
        b = iperm[pj[p]]
        cnt[max(a, b) + 1] += 1
    arow_ptr = np.cumsum(cnt)
    fill = arow_ptr[:-1].copy()
    arow_col = np.empty(m, np.int64)
    arow_pair = np.empty(m, np.int64)
    arow_trans = np.empty(m, np.bool_)
    for p in range(m):
        a = iperm[pi[p]]
        b = iperm[pj[p]]
        if a > b:  # row a, column b: block R[i, j]
            q = fill[a]
            arow_col[q] = b
            arow_trans[q] = False
            fill[a] += 1
        else:  # row b, column a: block R[j, i] = R[i, j]^T
            q = fill[b]
            arow_col[q] = a
            arow_trans[q] = True
            fill[b] += 1
        arow_pair[q] = p
    # elimination tree (Liu, path compression)
    parent = -np.ones(n, np.int64)
    ancestor = -np.ones(n, np.int64)
    for k in range(n):
        for q in range(arow_ptr[k], arow_ptr[k + 1]):
            i = arow_col[q]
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
        for q in range(arow_ptr[k], arow_ptr[k + 1]):
            i = arow_col[q]
            while mark[i] != k:
                colcount[i] += 1
                mark[i] = k
                i = parent[i]
    colptr = np.zeros(n + 1, np.int64)
    for k in range(n):
        colptr[k + 1] = colptr[k] + colcount[k]
    return arow_ptr, arow_col, arow_pair, arow_trans, parent, colptr


# --------------------------------------------------------------------------------------------------------------
# numeric factorisation (up-looking, 3x3 blocks)


@njit(cache=True, inline="always")
def _chol3_inv(d, out):
    """out = L^{-1} with d = L L^T (3x3, lower); returns False if d is not positive definite."""
    l00 = d[0, 0]
    if not l00 > 0.0:
        return False
    l00 = math.sqrt(l00)
    l10 = d[1, 0] / l00
    l20 = d[2, 0] / l00
    t = d[1, 1] - l10 * l10
    if not t > 0.0:
        return False
    l11 = math.sqrt(t)
    l21 = (d[2, 1] - l20 * l10) / l11
    t = d[2, 2] - l20 * l20 - l21 * l21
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


@njit(cache=True)
def factorize(n, perm, diag, off, arow_ptr, arow_col, arow_pair, arow_trans, parent, colptr, lrow, lval, dinv):
    """Numeric block Cholesky P R P^T = L L^T into (lrow, lval) by columns and dinv = L_kk^{-1}; False if not SPD."""
    x = np.zeros((n, 3, 3))
    nxt = colptr[:-1].copy()
    mark = -np.ones(n, np.int64)
    stack = np.empty(n, np.int64)
    path = np.empty(n, np.int64)
    d = np.empty((3, 3))
    lkj = np.empty((3, 3))
    for k in range(n):
        # scatter row k of A and find its pattern (ereach) in topological order
        top = n
        mark[k] = k
        for q in range(arow_ptr[k], arow_ptr[k + 1]):
            i = arow_col[q]
            blk = off[arow_pair[q]]
            if arow_trans[q]:
                for r in range(3):
                    for c in range(3):
                        x[i, r, c] = blk[c, r]
            else:
                for r in range(3):
                    for c in range(3):
                        x[i, r, c] = blk[r, c]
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
        ko = perm[k]
        for r in range(3):
            for c in range(3):
                d[r, c] = diag[ko, r, c]
        for t in range(top, n):
            j = stack[t]
            # L_kj = X_j L_jj^{-T}
            xj = x[j]
            dj = dinv[j]
            for r in range(3):
                for c in range(3):
                    s = 0.0
                    for e in range(c + 1):
                        s += xj[r, e] * dj[c, e]
                    lkj[r, c] = s
            for r in range(3):
                for c in range(3):
                    xj[r, c] = 0.0
            for q in range(colptr[j], nxt[j]):
                i = lrow[q]
                li = lval[q]
                xi = x[i]
                for r in range(3):
                    for c in range(3):
                        xi[r, c] -= lkj[r, 0] * li[c, 0] + lkj[r, 1] * li[c, 1] + lkj[r, 2] * li[c, 2]
            for r in range(3):
                for c in range(r + 1):
                    d[r, c] -= lkj[r, 0] * lkj[c, 0] + lkj[r, 1] * lkj[c, 1] + lkj[r, 2] * lkj[c, 2]
            q = nxt[j]
            lrow[q] = k
            for r in range(3):
                for c in range(3):
                    lval[q, r, c] = lkj[r, c]
            nxt[j] += 1
        if not _chol3_inv(d, dinv[k]):
            return False
    return True


@njit(cache=True)
def drop_small(n, colptr, lrow, lval, dinv, tau, pcolptr, prow, pval):
    """Copy of L without the blocks whose effect |L_kk^{-1} L_kj| is below ``tau`` (a sparser preconditioner).

    Measured on N = 500 (phi 0.76): tau = 1e-3 keeps about 60 % of the blocks and leaves the PCG residual
    history unchanged to plotting accuracy. Returns the number of blocks kept.
    """
    m = 0
    pcolptr[0] = 0
    for j in range(n):
        for q in range(colptr[j], colptr[j + 1]):
            i = lrow[q]
            li = lval[q]
            di = dinv[i]
            s = 0.0
            for r in range(3):
                for c in range(3):
                    v = di[r, 0] * li[0, c] + di[r, 1] * li[1, c] + di[r, 2] * li[2, c]
                    s += v * v
            if s >= tau * tau:
                prow[m] = i
                for r in range(3):
                    for c in range(3):
                        pval[m, r, c] = li[r, c]
                m += 1
        pcolptr[j + 1] = m
    return m


@njit(cache=True, fastmath={"contract", "reassoc"})
def apply_inverse(n, perm, colptr, lrow, lval, dinv, b, out, work, skip):
    """out = (P^T L L^T P)^{-1} b for the rows s of b (nrhs, 3N) with skip[s] False."""
    nrhs = b.shape[0]
    for s in range(nrhs):
        for k in range(n):
            ko = perm[k]
            work[s, k, 0] = b[s, 3 * ko]
            work[s, k, 1] = b[s, 3 * ko + 1]
            work[s, k, 2] = b[s, 3 * ko + 2]
    for j in range(n):
        dj = dinv[j]
        for s in range(nrhs):
            if skip[s]:
                continue
            y0 = work[s, j, 0]
            y1 = work[s, j, 1]
            y2 = work[s, j, 2]
            z0 = dj[0, 0] * y0
            z1 = dj[1, 0] * y0 + dj[1, 1] * y1
            z2 = dj[2, 0] * y0 + dj[2, 1] * y1 + dj[2, 2] * y2
            work[s, j, 0] = z0
            work[s, j, 1] = z1
            work[s, j, 2] = z2
            for q in range(colptr[j], colptr[j + 1]):
                i = lrow[q]
                li = lval[q]
                work[s, i, 0] -= li[0, 0] * z0 + li[0, 1] * z1 + li[0, 2] * z2
                work[s, i, 1] -= li[1, 0] * z0 + li[1, 1] * z1 + li[1, 2] * z2
                work[s, i, 2] -= li[2, 0] * z0 + li[2, 1] * z1 + li[2, 2] * z2
    for j in range(n - 1, -1, -1):
        dj = dinv[j]
        for s in range(nrhs):
            if skip[s]:
                continue
            y0 = work[s, j, 0]
            y1 = work[s, j, 1]
            y2 = work[s, j, 2]
            for q in range(colptr[j], colptr[j + 1]):
                i = lrow[q]
                li = lval[q]
                x0 = work[s, i, 0]
                x1 = work[s, i, 1]
                x2 = work[s, i, 2]
                y0 -= li[0, 0] * x0 + li[1, 0] * x1 + li[2, 0] * x2
                y1 -= li[0, 1] * x0 + li[1, 1] * x1 + li[2, 1] * x2
                y2 -= li[0, 2] * x0 + li[1, 2] * x1 + li[2, 2] * x2
            work[s, j, 0] = dj[0, 0] * y0 + dj[1, 0] * y1 + dj[2, 0] * y2
            work[s, j, 1] = dj[1, 1] * y1 + dj[2, 1] * y2
            work[s, j, 2] = dj[2, 2] * y2
    for s in range(nrhs):
        for k in range(n):
            ko = perm[k]
            out[s, 3 * ko] = work[s, k, 0]
            out[s, 3 * ko + 1] = work[s, k, 1]
            out[s, 3 * ko + 2] = work[s, k, 2]


@njit(cache=True, fastmath={"contract", "reassoc"})
def matvec(diag, pi, pj, off, mode, x, y, skip):
    """y = R x for the rows s of x, y (nrhs, 3N) with skip[s] False; pair blocks with mode 0 are skipped."""
    nrhs = x.shape[0]
    n = diag.shape[0]
    for s in range(nrhs):
        if skip[s]:
            continue
        for k in range(n):
            d = diag[k]
            x0 = x[s, 3 * k]
            x1 = x[s, 3 * k + 1]
            x2 = x[s, 3 * k + 2]
            y[s, 3 * k] = d[0, 0] * x0 + d[0, 1] * x1 + d[0, 2] * x2
            y[s, 3 * k + 1] = d[1, 0] * x0 + d[1, 1] * x1 + d[1, 2] * x2
            y[s, 3 * k + 2] = d[2, 0] * x0 + d[2, 1] * x1 + d[2, 2] * x2
    for p in range(pi.shape[0]):
        if mode[p] == 0:
            continue
        b = off[p]
        i3 = 3 * pi[p]
        j3 = 3 * pj[p]
        for s in range(nrhs):
            if skip[s]:
                continue
            xj0 = x[s, j3]
            xj1 = x[s, j3 + 1]
            xj2 = x[s, j3 + 2]
            xi0 = x[s, i3]
            xi1 = x[s, i3 + 1]
            xi2 = x[s, i3 + 2]
            y[s, i3] += b[0, 0] * xj0 + b[0, 1] * xj1 + b[0, 2] * xj2
            y[s, i3 + 1] += b[1, 0] * xj0 + b[1, 1] * xj1 + b[1, 2] * xj2
            y[s, i3 + 2] += b[2, 0] * xj0 + b[2, 1] * xj1 + b[2, 2] * xj2
            y[s, j3] += b[0, 0] * xi0 + b[1, 0] * xi1 + b[2, 0] * xi2
            y[s, j3 + 1] += b[0, 1] * xi0 + b[1, 1] * xi1 + b[2, 1] * xi2
            y[s, j3 + 2] += b[0, 2] * xi0 + b[1, 2] * xi1 + b[2, 2] * xi2


@njit(cache=True)
def pcg(diag, pi, pj, off, mode, perm, colptr, lrow, lval, dinv, b, x, tol, max_iter, r, z, p, ap, work):
    """Preconditioned CG for each row of b (nrhs, 3N), warm-started from x; stops when every
    ||b - R x|| <= tol ||b||. Returns the iterations used, or -1 if ``max_iter`` was not enough."""
    n = diag.shape[0]
    nrhs = b.shape[0]
    nb = np.empty(nrhs)
    rz = np.empty(nrhs)
    done = np.zeros(nrhs, np.bool_)
    matvec(diag, pi, pj, off, mode, x, ap, done)
    alldone = True
    for s in range(nrhs):
        nb[s] = math.sqrt(np.sum(b[s] * b[s]))
        rs = 0.0
        for t in range(3 * n):
            r[s, t] = b[s, t] - ap[s, t]
            rs += r[s, t] * r[s, t]
        if nb[s] == 0.0:
            x[s, :] = 0.0
            done[s] = True
        elif math.sqrt(rs) <= tol * nb[s]:
            done[s] = True
        else:
            alldone = False
    if alldone:
        return 0
    apply_inverse(n, perm, colptr, lrow, lval, dinv, r, z, work, done)
    for s in range(nrhs):
        rz[s] = np.sum(r[s] * z[s])
        p[s, :] = z[s]
    for it in range(1, max_iter + 1):
        matvec(diag, pi, pj, off, mode, p, ap, done)
        alldone = True
        for s in range(nrhs):
            if done[s]:
                continue
            pap = np.sum(p[s] * ap[s])
            alpha = rz[s] / pap
            rs = 0.0
            for t in range(3 * n):
                x[s, t] += alpha * p[s, t]
                r[s, t] -= alpha * ap[s, t]
                rs += r[s, t] * r[s, t]
            if math.sqrt(rs) <= tol * nb[s]:
                done[s] = True
            else:
                alldone = False
        if alldone:
            return it
        apply_inverse(n, perm, colptr, lrow, lval, dinv, r, z, work, done)
        for s in range(nrhs):
            if done[s]:
                continue
            rz_new = np.sum(r[s] * z[s])
            beta = rz_new / rz[s]
            rz[s] = rz_new
            for t in range(3 * n):
                p[s, t] = z[s, t] + beta * p[s, t]
    return -1


def minimum_degree_order(n: int, pi: np.ndarray, pj: np.ndarray) -> np.ndarray:
    """Multiple-minimum-degree elimination order (new -> old) of the particle graph, from SuperLU's MMD.

    On the N = 500 oracle configuration it gives 6.9k off-diagonal L blocks against 9.5k for geometric
    nested dissection and 20k for reverse Cuthill-McKee (docs/reference_sim.md).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    if n <= 2:
        return np.arange(n, dtype=np.int64)
    g = sp.coo_matrix((np.ones(pi.shape[0]), (pi, pj)), shape=(n, n))
    g = (g + g.T).tocsr()
    lap = sp.diags(np.asarray(g.sum(axis=1)).ravel() + 1.0) - g
    lu = spl.splu(lap.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
    return np.argsort(lu.perm_c).astype(np.int64)


class BlockCholesky:
    """Ordering, symbolic pattern and numeric factor of the resistance matrix for one candidate-pair list."""

    def __init__(self, n: int, pi: np.ndarray, pj: np.ndarray, perm: np.ndarray | None = None) -> None:
        self.n = n
        self.perm = minimum_degree_order(n, pi, pj) if perm is None else np.asarray(perm, np.int64)
        (self.arow_ptr, self.arow_col, self.arow_pair, self.arow_trans, self.parent,
         self.colptr) = symbolic(n, pi, pj, self.perm)
        nnz = int(self.colptr[-1])
        self.lrow = np.zeros(nnz, np.int64)
        self.lval = np.zeros((nnz, 3, 3))
        self.dinv = np.zeros((n, 3, 3))
        self.pcolptr = np.zeros(n + 1, np.int64)
        self.prow = np.zeros(nnz, np.int64)
        self.pval = np.zeros((nnz, 3, 3))

    @property
    def nnz_blocks(self) -> int:
        """Off-diagonal 3x3 blocks of L."""
        return int(self.colptr[-1])

    def factor(self, diag: np.ndarray, off: np.ndarray, drop_tol: float = 0.0) -> bool:
        """Numeric factorisation of the matrix (diag, off) and its thinned preconditioner copy; False if the
        matrix is not positive definite."""
        ok = bool(factorize(self.n, self.perm, diag, off, self.arow_ptr, self.arow_col, self.arow_pair,
                            self.arow_trans, self.parent, self.colptr, self.lrow, self.lval, self.dinv))
        if ok:
            drop_small(self.n, self.colptr, self.lrow, self.lval, self.dinv, drop_tol, self.pcolptr, self.prow,
                       self.pval)
        return ok
