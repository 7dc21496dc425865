"""numba kernels of the geodesic index (imported lazily: importing this module compiles or loads them).

Graphs arrive as CSR arrays (``indptr``, ``indices``, int32) whose nodes are grouped by
connected component (``comp_ptr``: component c holds nodes comp_ptr[c] .. comp_ptr[c+1]-1),
with the original node order kept inside each component. Only the order of nodes enters the
chosen-path rule, so every answer equals the answer on the original labels.

The chosen path P(u, v) minimises sum_{x in P} 2^x over the shortest u-v paths. Its prefixes
are chosen paths, so the paths from u form a tree T_u, built here by BFS: the parent of a node
is its predecessor of smallest key. Keys are compared without big integers through the
*record chain* of a path: the vertices that exceed every vertex after them on it. Two paths
from u compare as their record chains do, lexicographically (see docs/geodesic.md). Each node
stores ``rp`` (its nearest ancestor with a larger index; the root u counts as +infinity) and
``rdep`` (its depth in the tree of ``rp`` links), so a comparison lifts both nodes to the
first place where their chains differ.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _key_less(x, y, rp, rdep):
    """True if the chosen path to x has a smaller key than the one to y (same level, x != y)."""
    while rdep[x] > rdep[y]:
        x = rp[x]
    while rdep[y] > rdep[x]:
        y = rp[y]
    while rp[x] != rp[y]:
        x = rp[x]
        y = rp[y]
    return x < y


@njit(cache=True)
def canonical_tree(indptr, indices, u, mark, stamp, dist, parent, rp, rdep, queue):
    """Build T_u; returns the number of nodes reached, listed in BFS order in queue[:n].

    ``stamp[w] == mark`` flags the nodes of this tree (no reset between sources).
    """
    stamp[u] = mark
    dist[u] = 0
    parent[u] = -1
    rp[u] = -1
    rdep[u] = 0
    queue[0] = u
    head = 0
    tail = 1
    while head < tail:
        x = queue[head]
        head += 1
        if x != u:
            a = parent[x]
            while a != u and a < x:
                a = rp[a]
            rp[x] = a
            rdep[x] = rdep[a] + 1
        d1 = dist[x] + 1
        for e in range(indptr[x], indptr[x + 1]):
            w = indices[e]
            if stamp[w] != mark:
                stamp[w] = mark
                dist[w] = d1
                parent[w] = x
                queue[tail] = w
                tail += 1
            elif dist[w] == d1:
                p = parent[w]
                if _key_less(x, p, rp, rdep):
                    parent[w] = x
    return tail


@njit(cache=True)
def bfs_sigma(indptr, indices, u, mark, stamp, dist, sigma, succ_mark, queue):
    """BFS from u with shortest-path counts sigma (float64); returns the number of nodes reached.

    ``succ_mark[x] == mark`` when x has a neighbour one level further (x is no sink).
    """
    stamp[u] = mark
    dist[u] = 0
    sigma[u] = 1.0
    queue[0] = u
    head = 0
    tail = 1
    while head < tail:
        x = queue[head]
        head += 1
        d1 = dist[x] + 1
        for e in range(indptr[x], indptr[x + 1]):
            w = indices[e]
            if stamp[w] != mark:
                stamp[w] = mark
                dist[w] = d1
                sigma[w] = 0.0
                queue[tail] = w
                tail += 1
            if dist[w] == d1:
                sigma[w] += sigma[x]
                succ_mark[x] = mark
    return tail


@njit(cache=True)
def _bfs_dist(indptr, indices, u, mark, stamp, dist, queue):
    stamp[u] = mark
    dist[u] = 0
    queue[0] = u
    head = 0
    tail = 1
    while head < tail:
        x = queue[head]
        head += 1
        d1 = dist[x] + 1
        for e in range(indptr[x], indptr[x + 1]):
            w = indices[e]
            if stamp[w] != mark:
                stamp[w] = mark
                dist[w] = d1
                queue[tail] = w
                tail += 1
    return tail


@njit(cache=True)
def _tree_sums(queue, nvis, parent, sub, counts, weight):
    """Add weight * (kept endpoints below a) to counts[a] for every node a of the tree.

    ``sub`` holds 1 at kept endpoints and 0 elsewhere on entry; returns sum_a sub-total.
    """
    total = 0
    for k in range(nvis - 1, -1, -1):
        w = queue[k]
        s = sub[w]
        if s:
            counts[w] += weight * s
            total += s
            if k:
                sub[parent[w]] += s
    return total


@njit(cache=True)
def _brandes_sums(indptr, indices, queue, nvis, dist, sigma, delta, counts, weight):
    """Add weight * (expected visits of a by a uniform geodesic to a kept endpoint) to counts[a].

    ``delta`` holds 1.0 at kept endpoints and 0.0 elsewhere on entry (same tree stamp).
    """
    for k in range(nvis - 1, -1, -1):
        w = queue[k]
        dw = delta[w]
        if dw != 0.0:
            counts[w] += weight * dw
            dp = dist[w] - 1
            f = dw / sigma[w]
            for e in range(indptr[w], indptr[w + 1]):
                p = indices[e]
                if dist[p] == dp:
                    delta[p] += sigma[p] * f


@njit(cache=True)
def _triangle_offsets(m):
    """Word offsets of the rows of a lower-triangular bit matrix: row r holds columns 0..r-1."""
    off = np.empty(m + 1, np.int64)
    off[0] = 0
    for r in range(m):
        off[r + 1] = off[r] + ((r + 63) >> 6)
    return off


@njit(cache=True)
def exact(indptr, indices, comp_ptr, invariant, counts, pairs_out):
    """Exact index of every component: returns (total, n_kept), adds per-node counts to ``counts``.

    Sources are streamed in increasing order. When v is an endpoint candidate of T_u (a leaf,
    or a sink of the BFS DAG for ``invariant``) with v > u, bit (v, u) of a lower-triangular
    bit matrix records it; later, at source v, the pair is kept if u is a candidate of T_v too.
    The first rows of ``pairs_out`` receive kept pairs (smaller, larger node) while room lasts.
    """
    n = indptr.shape[0] - 1
    ncomp = comp_ptr.shape[0] - 1
    maxm = 0
    for c in range(ncomp):
        maxm = max(maxm, comp_ptr[c + 1] - comp_ptr[c])
    off = _triangle_offsets(maxm)
    bits = np.zeros(off[maxm], np.uint64)
    stamp = np.full(n, -1, np.int32)
    cand = np.full(n, -1, np.int32)  # cand[x] == mark: x has a child (tree) / successor (DAG)
    dist = np.empty(n, np.int32)
    queue = np.empty(n, np.int32)
    parent = np.empty(n, np.int32)
    rp = np.empty(n, np.int32)
    rdep = np.empty(n, np.int32)
    sub = np.zeros(n, np.int64)
    sigma = np.empty(n, np.float64)
    delta = np.zeros(n, np.float64)
    total = 0
    n_kept = 0
    cap = pairs_out.shape[0]
    for c in range(ncomp):
        base = comp_ptr[c]
        m = comp_ptr[c + 1] - base
        if m < 2:
            continue
        bits[: off[m]] = 0
        for u in range(base, base + m):
            if invariant:
                nvis = bfs_sigma(indptr, indices, u, u, stamp, dist, sigma, cand, queue)
            else:
                nvis = canonical_tree(indptr, indices, u, u, stamp, dist, parent, rp, rdep, queue)
                for k in range(1, nvis):
                    cand[parent[queue[k]]] = u
            lu = u - base
            row = off[lu]
            for k in range(1, nvis):
                w = queue[k]
                keep = 0
                if cand[w] != u:
                    lw = w - base
                    if lw > lu:
                        bits[off[lw] + (lu >> 6)] |= np.uint64(1) << np.uint64(lu & 63)
                    elif (bits[row + (lw >> 6)] >> np.uint64(lw & 63)) & np.uint64(1):
                        keep = 1
                        if n_kept < cap:
                            pairs_out[n_kept, 0] = w
                            pairs_out[n_kept, 1] = u
                        n_kept += 1
                        total += dist[w] + 1
                if invariant:
                    delta[w] = keep
                else:
                    sub[w] = keep
            if invariant:
                delta[u] = 0.0
                _brandes_sums(indptr, indices, queue, nvis, dist, sigma, delta, counts, 1.0)
            else:
                sub[u] = 0
                _tree_sums(queue, nvis, parent, sub, counts, 1)
    return total, n_kept


@njit(cache=True)
def source_totals(indptr, indices, sources, invariant, weights, counts):
    """S(u) = sum of (d(u, v) + 1) over the kept pairs (u, v), for each u in ``sources``.

    No bit matrix: whether u is an endpoint candidate of T_v is read off the trees (or BFS) of
    u's neighbours x: u has a child x in T_v iff d(x, v) = d(u, v) + 1 and P(x, v) starts x, u.
    ``counts`` receives weights[i] times the per-node participation of source i's kept paths.
    Returns (S, K) as int64 arrays, K(u) = number of kept pairs (u, v). Summed over all sources
    both are twice the exact answers.
    """
    n = indptr.shape[0] - 1
    stamp = np.full(n, -1, np.int32)
    cand = np.full(n, -1, np.int32)
    dist = np.empty(n, np.int32)
    queue = np.empty(n, np.int32)
    parent = np.empty(n, np.int32)
    rp = np.empty(n, np.int32)
    rdep = np.empty(n, np.int32)
    sub = np.zeros(n, np.int64)
    sigma = np.empty(n, np.float64)
    delta = np.zeros(n, np.float64)
    # the neighbour's tree
    stamp2 = np.full(n, -1, np.int32)
    dist2 = np.empty(n, np.int32)
    queue2 = np.empty(n, np.int32)
    parent2 = np.empty(n, np.int32)
    rp2 = np.empty(n, np.int32)
    rdep2 = np.empty(n, np.int32)
    branch = np.empty(n, np.int32)
    blocked = np.full(n, -1, np.int32)  # blocked[v] == i: u is no endpoint candidate of T_v
    out = np.zeros(sources.shape[0], np.int64)
    nk = np.zeros(sources.shape[0], np.int64)
    mark2 = 0
    for i in range(sources.shape[0]):
        u = sources[i]
        if invariant:
            nvis = bfs_sigma(indptr, indices, u, i, stamp, dist, sigma, cand, queue)
        else:
            nvis = canonical_tree(indptr, indices, u, i, stamp, dist, parent, rp, rdep, queue)
            for k in range(1, nvis):
                cand[parent[queue[k]]] = i
        for e in range(indptr[u], indptr[u + 1]):
            x = indices[e]
            if invariant:
                nv2 = _bfs_dist(indptr, indices, x, mark2, stamp2, dist2, queue2)
                for k in range(nv2):
                    v = queue2[k]
                    if dist2[v] == dist[v] + 1:
                        blocked[v] = i
            else:
                nv2 = canonical_tree(indptr, indices, x, mark2, stamp2, dist2, parent2, rp2, rdep2, queue2)
                for k in range(1, nv2):
                    v = queue2[k]
                    p = parent2[v]
                    branch[v] = v if p == x else branch[p]
                    if branch[v] == u and dist2[v] == dist[v] + 1:
                        blocked[v] = i
            mark2 += 1
        s = 0
        for k in range(1, nvis):
            w = queue[k]
            keep = 1 if (cand[w] != i and blocked[w] != i) else 0
            s += keep * (dist[w] + 1)
            nk[i] += keep
            if invariant:
                delta[w] = keep
            else:
                sub[w] = keep
        out[i] = s
        if invariant:
            delta[u] = 0.0
            _brandes_sums(indptr, indices, queue, nvis, dist, sigma, delta, counts, weights[i])
        else:
            sub[u] = 0
            _tree_sums(queue, nvis, parent, sub, counts, weights[i])
    return out, nk
