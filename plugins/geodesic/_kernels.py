"""numba kernels of the geodesic index (imported lazily: importing this module compiles or loads them).

Graphs arrive as CSR arrays (``indptr``, ``indices``, int32) whose nodes are renumbered for
memory locality and grouped by connected component (``comp_ptr``: component c holds nodes
comp_ptr[c] .. comp_ptr[c+1]-1). ``rank[x]`` is the rank of node x's original label within
its component: the only thing the chosen-path rule looks at, so every answer is the answer
on the original labels.

The chosen path P(u, v) minimises sum_{x in P} 2^rank[x] over the shortest u-v paths. Its
prefixes are chosen paths, so the paths from u form a tree T_u, built here by BFS: the parent
of a node is its predecessor of smallest key. Keys are compared without big integers through
the *record chain* of a path: the vertices whose label exceeds every label after them. Two
paths from u compare as their record chains do, lexicographically (docs/geodesic.md proves
it). Each node x has one word ``info[x] = rank << 42 | rdep << 21 | rp``: rp is its nearest
ancestor of larger rank (the root counts as +infinity) and rdep its depth in the tree of rp
links, so a comparison lifts both nodes to where their chains part, one load per step.

Visited marks: ``seen[x] - mark`` is the BFS level of x when ``seen[x] >= mark``; each search
takes a fresh ``mark`` above every value written before, so nothing is reset between sources
(until the int32 marks would overflow). Discovery is written without branches: whether a
neighbour is new is unpredictable, and mispredictions dominated the running time.
"""

from __future__ import annotations

import numpy as np
from numba import njit

BITS = 21
FIELD = (1 << BITS) - 1
HIGH = ~np.int64((1 << (2 * BITS)) - 1)  # the rank field of an info word
MAX_RANK = FIELD  # components must have fewer nodes than this
MARK_LIMIT = 2**31 - 2


@njit(cache=True, inline="always")
def _key_less(x, y, info):
    """True if the chosen path to x has a smaller key than the one to y (same level, x != y)."""
    ix = info[x]
    iy = info[y]
    while ((ix >> BITS) & FIELD) > ((iy >> BITS) & FIELD):
        ix = info[ix & FIELD]
    while ((iy >> BITS) & FIELD) > ((ix >> BITS) & FIELD):
        iy = info[iy & FIELD]
    while (ix & FIELD) != (iy & FIELD):
        ix = info[ix & FIELD]
        iy = info[iy & FIELD]
    return ix < iy  # the ranks, in the high bits, decide


@njit(cache=True)
def canonical_tree(indptr, indices, u, mark, seen, parent, info, queue):
    """Build T_u: parent links and record chains; nodes in BFS order in queue[:n]; returns n."""
    seen[u] = mark
    parent[u] = -1
    info[u] &= HIGH
    queue[0] = u
    head = 0
    tail = 1
    while head < tail:
        x = queue[head]
        head += 1
        if x != u:
            lx = info[x] & HIGH
            a = parent[x]
            ia = info[a]
            while a != u and ia < lx:
                a = ia & FIELD
                ia = info[a]
            info[x] = lx | ((((ia >> BITS) & FIELD) + 1) << BITS) | a
        d1 = seen[x] + 1
        for e in range(indptr[x], indptr[x + 1]):
            w = indices[e]
            sw = seen[w]
            new = np.int64(sw < mark)
            queue[tail] = w  # the queue has a spare slot
            tail += new
            seen[w] = sw + new * (d1 - sw)
            pw = parent[w]
            parent[w] = pw + new * (x - pw)
            if sw == d1 and _key_less(x, pw, info):
                parent[w] = x
    return tail


@njit(cache=True)
def bfs_sigma(indptr, indices, u, mark, seen, sigma, succ, queue):
    """BFS from u with shortest-path counts sigma; returns the number of nodes reached.

    ``succ[x] == mark`` when x has a neighbour one level further (x is no sink).
    """
    seen[u] = mark
    sigma[u] = 1.0
    queue[0] = u
    head = 0
    tail = 1
    while head < tail:
        x = queue[head]
        head += 1
        d1 = seen[x] + 1
        sx = sigma[x]
        ahead = np.int64(0)
        for e in range(indptr[x], indptr[x + 1]):
            w = indices[e]
            sw = seen[w]
            new = np.int64(sw < mark)
            nxt = new | np.int64(sw == d1)
            queue[tail] = w
            tail += new
            seen[w] = sw + new * (d1 - sw)
            sg = sigma[w]
            sigma[w] = sx if new else sg + nxt * sx
            ahead |= nxt
        if ahead:
            succ[x] = mark
    return tail


@njit(cache=True, inline="always")
def _search(invariant, indptr, indices, u, mark, seen, sigma, cand, parent, info, queue):
    """From source u: the BFS DAG with path counts (``invariant``) or the canonical tree T_u."""
    if invariant:
        return bfs_sigma(indptr, indices, u, mark, seen, sigma, cand, queue)
    return canonical_tree(indptr, indices, u, mark, seen, parent, info, queue)


@njit(cache=True, inline="always")
def _settle_tree(w, keep, parent, sub, cand, mark, counts, weight):
    """Reverse-sweep step at w in T_u: w's kept endpoints below (plus ``keep`` for w itself) go
    to counts[w] and to its parent. Leaves sub[w] = 0 for the next source; flags the parent."""
    s = sub[w] + keep
    sub[w] = 0
    p = parent[w]
    cand[p] = mark
    counts[w] += weight * s
    sub[p] += s


@njit(cache=True, inline="always")
def _settle_dag(indptr, indices, w, keep, seen, sigma, delta, counts, weight):
    """Reverse-sweep step at w in the BFS DAG: w's expected visits by uniform geodesics to kept
    endpoints go to counts[w] and to its predecessors in proportion to sigma. Leaves delta[w] = 0."""
    dw = delta[w] + keep
    delta[w] = 0.0
    counts[w] += weight * dw
    dp = seen[w] - 1
    f = dw / sigma[w]
    for e in range(indptr[w], indptr[w + 1]):  # branch-free: non-predecessors get + 0
        q = indices[e]
        delta[q] += (sigma[q] * f) * (seen[q] == dp)


@njit(cache=True, inline="always")
def _settle_root(u, invariant, sub, delta, counts, weight):
    """Count the source itself, which lies on every kept path from it."""
    if invariant:
        counts[u] += weight * delta[u]
        delta[u] = 0.0
    else:
        counts[u] += weight * sub[u]
        sub[u] = 0


@njit(cache=True)
def _tile_offsets(m):
    """Word offsets of the column blocks of the lower-triangular bit matrix B[v, u] (v > u).

    Block c holds the words B[v, 64c .. 64c + 63] for rows v = 64c .. m-1 contiguously, so the
    64 sources of one block write into one compact region and a source reads one word per block.
    """
    nb = (m + 63) >> 6
    off = np.empty(nb + 1, np.int64)
    off[0] = 0
    for c in range(nb):
        off[c + 1] = off[c] + (m - (c << 6))
    return off


@njit(cache=True)
def _work(rank):
    """Per-search arrays: seen, cand, queue, parent, info, sub, sigma, delta."""
    n = rank.shape[0]
    return (
        np.full(n, -1, np.int32),
        np.full(n, -1, np.int32),
        np.empty(n + 1, np.int32),
        np.zeros(n, np.int32),
        rank.astype(np.int64) << (2 * BITS),
        np.zeros(n, np.int32),
        np.zeros(n, np.float64),
        np.zeros(n, np.float64),
    )


@njit(cache=True, inline="always")
def _next_mark(seen, queue, nvis, others):
    """The mark of the next search, after a reset of ``seen`` and ``others`` near int32 overflow."""
    mark = seen[queue[nvis - 1]] + 1
    if mark > MARK_LIMIT - seen.shape[0]:
        seen[:] = -1
        others[:] = -1
        mark = 0
    return mark


def _make_exact(invariant):
    """The exact kernel for one variant (``invariant`` is a compile-time constant in it)."""

    @njit(cache=True)
    def exact(indptr, indices, rank, comp_ptr, counts, pairs_out):
        """Exact index of every component: returns (total, n_kept), adds per-node counts to ``counts``
        (float64; whole numbers for the ChemNetworks rule).

        Sources are streamed in node order. When v is an endpoint candidate of T_u (a leaf; for
        ``invariant`` a sink of the BFS DAG) and v > u, bit (v, u) of a lower-triangular bit matrix
        (stored in column blocks, see _tile_offsets) records it; at source v the pair is kept if u
        is a candidate of T_v too. One reverse sweep
        over the BFS order finds the leaves (children come first), applies the rule and adds the
        kept endpoints below each node to its count. The first rows of ``pairs_out`` receive kept
        pairs while room lasts.
        """
        ncomp = comp_ptr.shape[0] - 1
        maxm = 0
        for c in range(ncomp):
            maxm = max(maxm, comp_ptr[c + 1] - comp_ptr[c])
        off = _tile_offsets(maxm)
        bits = np.zeros(off[-1] + maxm + 1, np.uint64)  # padded: reads may fall just past a block
        seen, cand, queue, parent, info, sub, sigma, delta = _work(rank)
        total = 0
        n_kept = 0
        cap = pairs_out.shape[0]
        mark = 0
        one = np.uint64(1)
        for c in range(ncomp):
            base = comp_ptr[c]
            m = comp_ptr[c + 1] - base
            if m < 2:
                continue
            off = _tile_offsets(m)
            bits[: off[-1]] = 0
            for u in range(base, base + m):
                nvis = _search(invariant, indptr, indices, u, mark, seen, sigma, cand, parent, info, queue)
                lu = u - base
                cu = lu >> 6
                column = off[cu] - (cu << 6)  # word of B[v, u] is bits[column + v]
                for k in range(nvis - 1, 0, -1):
                    w = queue[k]
                    lw = w - base
                    candidate = cand[w] != mark
                    if candidate and lw > lu:
                        bits[column + lw] |= one << np.uint64(lu & 63)
                    # read B[u, w] unconditionally (in bounds); it only counts for candidates w < u
                    cw = lw >> 6
                    hit = np.int64((bits[off[cw] - (cw << 6) + lu] >> np.uint64(lw & 63)) & one)
                    keep = hit * np.int64(candidate) * np.int64(lw < lu)
                    if keep:
                        if n_kept < cap:
                            pairs_out[n_kept, 0] = w
                            pairs_out[n_kept, 1] = u
                        n_kept += 1
                        total += seen[w] - mark + 1
                    if invariant:
                        _settle_dag(indptr, indices, w, keep, seen, sigma, delta, counts, 1.0)
                    else:
                        _settle_tree(w, keep, parent, sub, cand, mark, counts, 1.0)
                _settle_root(u, invariant, sub, delta, counts, 1.0)
                mark = _next_mark(seen, queue, nvis, cand)
        return total, n_kept

    return exact


def _make_source_totals(invariant):
    """The bit-matrix-free per-source kernel for one variant."""

    @njit(cache=True)
    def source_totals(indptr, indices, rank, sources, weights, counts):
        """S(u) = sum of (d(u, v) + 1) over the kept pairs (u, v), for each u in ``sources``.

        No bit matrix: whether u is an endpoint candidate of T_v is read off the trees (or BFS) of
        u's neighbours x: u has a child x in T_v iff d(x, v) = d(u, v) + 1 and P(x, v) starts x, u
        (for ``invariant``: u is no sink of the BFS from v iff some x has d(x, v) = d(u, v) + 1).
        ``counts`` receives weights[i] times the participation counts of source i's kept paths.
        Returns (S, K) as int64 arrays, K(u) = number of kept pairs (u, v). Summed over all sources
        both are twice the exact answers.
        """
        seen, cand, queue, parent, info, sub, sigma, delta = _work(rank)
        # blocked[v] == mark: u no candidate of T_v; sigma2 and (for ``invariant``) parent2 are scratch
        seen2, blocked, queue2, parent2, _, _, sigma2, _ = _work(rank)
        branch = np.empty(rank.shape[0], np.int32)
        out = np.zeros(sources.shape[0], np.int64)
        nk = np.zeros(sources.shape[0], np.int64)
        mark = 0
        mark2 = 0
        for i in range(sources.shape[0]):
            u = sources[i]
            nvis = _search(invariant, indptr, indices, u, mark, seen, sigma, cand, parent, info, queue)
            for e in range(indptr[u], indptr[u + 1]):
                x = indices[e]
                if invariant:
                    nv2 = bfs_sigma(indptr, indices, x, mark2, seen2, sigma2, parent2, queue2)
                    for k in range(nv2):
                        v = queue2[k]
                        if seen2[v] - mark2 == seen[v] - mark + 1:
                            blocked[v] = mark
                else:
                    # T_x after T_u: the info words of T_u are not needed any more
                    nv2 = canonical_tree(indptr, indices, x, mark2, seen2, parent2, info, queue2)
                    for k in range(1, nv2):
                        v = queue2[k]
                        p = parent2[v]
                        branch[v] = v if p == x else branch[p]
                        if branch[v] == u and seen2[v] - mark2 == seen[v] - mark + 1:
                            blocked[v] = mark
                mark2 = seen2[queue2[nv2 - 1]] + 1
                if mark2 > MARK_LIMIT - seen2.shape[0]:
                    seen2[:] = -1
                    mark2 = 0
            s_u = 0
            for k in range(nvis - 1, 0, -1):
                w = queue[k]
                keep = 0
                if cand[w] != mark and blocked[w] != mark:
                    keep = 1
                    nk[i] += 1
                    s_u += seen[w] - mark + 1
                if invariant:
                    _settle_dag(indptr, indices, w, keep, seen, sigma, delta, counts, weights[i])
                else:
                    _settle_tree(w, keep, parent, sub, cand, mark, counts, weights[i])
            _settle_root(u, invariant, sub, delta, counts, weights[i])
            out[i] = s_u
            mark = seen[queue[nvis - 1]] + 1
            if mark > MARK_LIMIT - seen.shape[0]:
                seen[:] = -1
                cand[:] = -1
                blocked[:] = -1
                mark = 0
        return out, nk

    return source_totals


exact_tree, exact_dag = _make_exact(False), _make_exact(True)
totals_tree, totals_dag = _make_source_totals(False), _make_source_totals(True)


def _make_pilot(invariant):
    """One-sided proxy kernel: q[v] = sum over the pilot sources u for which v is an endpoint
    candidate of T_u (a leaf; for ``invariant`` a sink) of d(u, v) + 1. q tracks S closely."""

    @njit(cache=True)
    def pilot(indptr, indices, rank, sources):
        seen, cand, queue, parent, info, sub, sigma, delta = _work(rank)
        q = np.zeros(rank.shape[0])
        mark = 0
        for i in range(sources.shape[0]):
            u = sources[i]
            nvis = _search(invariant, indptr, indices, u, mark, seen, sigma, cand, parent, info, queue)
            for k in range(nvis - 1, 0, -1):
                w = queue[k]
                if cand[w] != mark:
                    q[w] += seen[w] - mark + 1
                if not invariant:
                    cand[parent[w]] = mark
            mark = _next_mark(seen, queue, nvis, cand)
        return q

    return pilot


pilot_tree, pilot_dag = _make_pilot(False), _make_pilot(True)
