"""Pair geometry under Lees-Edwards boundaries and a cell list that stays valid across the sheared boundary.

Box [0, lx) x [0, ly), periodic in x, Lees-Edwards in y: the image of a particle one box above sits at
(x + D, y + ly), with D the shear offset in [0, lx).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def pair_vector(xi, yi, xj, yj, lx, ly, shear_offset):
    """d = r_j - r_i for the nearest image (y first, then x) and the image index k in {-1, 0, 1}.

    k = -1: j's image below (x - D, y - ly) is used; k = +1: the one above. LF-DEM's convention.
    """
    dx = xj - xi
    dy = yj - yi
    k = 0
    if dy > 0.5 * ly:
        dy -= ly
        dx -= shear_offset
        k = -1
    elif dy < -0.5 * ly:
        dy += ly
        dx += shear_offset
        k = 1
    # one shift by lx covers positions in [0, lx) (|dx| < lx) and takes a fraction of floor(dx / lx + 0.5)'s cost,
    # with the same image away from |dx| = lx/2 (beyond every pair range); a larger |dx| (an offset D outside
    # [0, lx)) falls back to the floor, and a non-finite one stays non-finite
    if dx > 0.5 * lx:
        dx -= lx
        if dx > 0.5 * lx:
            dx -= lx * np.floor(dx / lx + 0.5)
    elif dx < -0.5 * lx:
        dx += lx
        if dx < -0.5 * lx:
            dx -= lx * np.floor(dx / lx + 0.5)
    return dx, dy, k


@njit(cache=True, inline="always")
def interaction_range(ai, aj, lub_max_gap):
    """LF-DEM's pair range r_c: (2 + g)(a_i + a_j)/2 for 1/2 < a_i/a_j < 2, else a_i + a_j + g min(a_i, a_j)."""
    ratio = ai / aj
    if 0.5 < ratio < 2.0:
        return (2.0 + lub_max_gap) * (ai + aj) * 0.5
    return ai + aj + lub_max_gap * min(ai, aj)


@njit(cache=True, inline="always")
def _append(pi, pj, m, i, j):
    """Store pair m = (i, j), doubling the arrays when full; returns the (possibly new) arrays."""
    if m == pi.shape[0]:
        grown_i = np.empty(2 * m, np.int64)
        grown_j = np.empty(2 * m, np.int64)
        grown_i[:m] = pi[:m]
        grown_j[:m] = pj[:m]
        pi, pj = grown_i, grown_j
    pi[m] = i
    pj[m] = j
    return pi, pj


@njit(cache=True)
def _pairs_brute(pos, radii, lx, ly, shear_offset, lub_max_gap, skin):
    n = pos.shape[0]
    pi = np.empty(16 * n + 16, np.int64)
    pj = np.empty(16 * n + 16, np.int64)
    m = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy, _ = pair_vector(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], lx, ly, shear_offset)
            rl = interaction_range(radii[i], radii[j], lub_max_gap) + skin
            if dx * dx + dy * dy < rl * rl:
                pi, pj = _append(pi, pj, m, i, j)
                m += 1
    return pi[:m].copy(), pj[:m].copy()


@njit(cache=True, inline="always")
def _cell_row(cy, ncy, shear_offset):
    """Cell row ``cy`` wrapped into [0, ncy) and the x shift of its images: a row above the top holds
    images of bottom-row particles at x + D, a row below the bottom images of top-row ones at x - D."""
    if cy >= ncy:
        return cy - ncy, shear_offset
    if cy < 0:
        return cy + ncy, -shear_offset
    return cy, 0.0


@njit(cache=True)
def _pairs_cells(pos, radii, lx, ly, shear_offset, lub_max_gap, skin, rmax, ncx, ncy):
    n = pos.shape[0]
    wx = lx / ncx
    wy = ly / ncy
    head = -np.ones(ncx * ncy, np.int64)
    nxt = -np.ones(n, np.int64)
    cxs = np.empty(n, np.int64)
    cys = np.empty(n, np.int64)
    for i in range(n):
        cx = min(int(pos[i, 0] / wx), ncx - 1)
        cy = min(int(pos[i, 1] / wy), ncy - 1)
        cx = max(cx, 0)
        cy = max(cy, 0)
        cxs[i] = cx
        cys[i] = cy
        c = cy * ncx + cx
        nxt[i] = head[c]
        head[c] = i
    pi = np.empty(16 * n + 16, np.int64)
    pj = np.empty(16 * n + 16, np.int64)
    m = 0
    for i in range(n):
        for dcy in range(-1, 2):
            cy, shift = _cell_row(cys[i] + dcy, ncy, shear_offset)
            xc = pos[i, 0] - shift  # where to look in the unshifted row
            c0 = int(np.floor((xc - rmax) / wx))
            c1 = int(np.floor((xc + rmax) / wx))
            for cxr in range(c0, c1 + 1):
                cx = cxr % ncx
                j = head[cy * ncx + cx]
                while j >= 0:
                    if j > i:
                        dx, dy, _ = pair_vector(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], lx, ly, shear_offset)
                        rl = interaction_range(radii[i], radii[j], lub_max_gap) + skin
                        if dx * dx + dy * dy < rl * rl:
                            pi, pj = _append(pi, pj, m, i, j)
                            m += 1
                    j = nxt[j]
    return pi[:m].copy(), pj[:m].copy()


@njit(cache=True)
def _sort_pairs(pi, pj, n):
    key = pi * n + pj
    order = np.argsort(key)
    return pi[order].copy(), pj[order].copy()


def find_pairs(
    pos: np.ndarray, radii: np.ndarray, lx: float, ly: float, shear_offset: float, lub_max_gap: float, skin: float
) -> tuple[np.ndarray, np.ndarray]:
    """All pairs i < j with r < r_c(i, j) + skin, sorted by (i, j); cell list when the box holds 3+ cells a side."""
    amax = float(radii.max()) if radii.size else 1.0
    rmax = interaction_range(amax, amax, lub_max_gap) + skin
    ncx = int(lx // rmax)
    ncy = int(ly // rmax)
    if ncx >= 3 and ncy >= 3 and pos.shape[0] > 64:
        pi, pj = _pairs_cells(pos, radii, lx, ly, shear_offset, lub_max_gap, skin, rmax, ncx, ncy)
    else:
        pi, pj = _pairs_brute(pos, radii, lx, ly, shear_offset, lub_max_gap, skin)
    return _sort_pairs(pi, pj, pos.shape[0])
