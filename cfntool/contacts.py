"""Contacts from geometry under periodic and Lees-Edwards boundaries, and sliding classification.

Candidate pairs come from a scipy cKDTree over the wrapped particles plus ghost copies of
those within the cut-off of a periodic face (shifted by the lattice vector of that face, so
the sheared boundary is handled exactly). Memory is O(N): ghosts are a surface layer. The
final distance of every candidate is taken from :meth:`Box.minimum_image`.
"""

from __future__ import annotations

import numpy as np

from .frame import Box, Contacts, ContactState, Frame, FrameError


def with_ghosts(positions: np.ndarray, box: Box, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """Wrapped positions plus ghost images within ``cutoff`` of each periodic face.

    Returns (points, owner): owner[k] is the index of the original particle behind point k.
    Axes are processed z, y, x so that ghosts of ghosts fill the edges and corners.
    """
    points, _ = box.wrap(positions)
    owner = np.arange(points.shape[0])
    h = box.matrix
    for axis in range(box.dimension - 1, -1, -1):
        if not box.periodic[axis]:
            continue
        lo = box.origin[axis]
        hi = lo + box.lengths[axis]
        near_lo = points[:, axis] < lo + cutoff
        near_hi = points[:, axis] >= hi - cutoff
        # A tilted lattice vector moves ghosts out of the box along the lower axes: wrap them
        # back there (by lattice vectors, so they stay images) for the next passes to see them.
        ghosts = np.concatenate([points[near_lo] + h[:, axis], points[near_hi] - h[:, axis]])
        points = np.concatenate([points, box.wrap(ghosts, below=axis)[0]])
        owner = np.concatenate([owner, owner[near_lo], owner[near_hi]])
    return points, owner


def candidate_pairs(positions: np.ndarray, box: Box, cutoff: float) -> np.ndarray:
    """Unique index pairs i < j whose minimum-image distance may be <= ``cutoff`` (M, 2)."""
    from scipy.spatial import cKDTree

    n = positions.shape[0]
    if n < 2:
        return np.zeros((0, 2), np.int64)
    if 2.0 * cutoff >= box.min_periodic_length():
        raise FrameError(
            f"contact cut-off {cutoff:g} is not below half the shortest periodic box length "
            f"{box.min_periodic_length():g}: images would be ambiguous"
        )
    points, owner = with_ghosts(positions, box, cutoff)
    found = cKDTree(points).query_pairs(cutoff, output_type="ndarray")
    i, j = owner[found[:, 0]], owner[found[:, 1]]
    keep = i != j
    lo, hi = np.minimum(i[keep], j[keep]), np.maximum(i[keep], j[keep])
    keys = np.unique(lo.astype(np.int64) * n + hi)
    return np.stack([keys // n, keys % n], axis=1)


def separations(positions: np.ndarray, pairs: np.ndarray, box: Box) -> np.ndarray:
    """Minimum-image vectors r_j - r_i for each pair (M, d)."""
    return box.minimum_image(positions[pairs[:, 1]] - positions[pairs[:, 0]])


def find_contacts(positions: np.ndarray, radii: np.ndarray, box: Box, tol: float = 0.0) -> np.ndarray:
    """Pairs i < j with |r_ij| <= (a_i + a_j)(1 + tol), under the box's images (M, 2)."""
    if tol < 0 or not np.isfinite(tol):
        raise ValueError(f"contact tolerance must be finite and >= 0, got {tol}")
    if positions.shape[0] < 2:
        return np.zeros((0, 2), np.int64)
    cutoff = 2.0 * float(radii.max()) * (1.0 + tol)
    pairs = candidate_pairs(positions, box, cutoff)
    dist = np.linalg.norm(separations(positions, pairs, box), axis=1)
    touching = dist <= (radii[pairs[:, 0]] + radii[pairs[:, 1]]) * (1.0 + tol)
    return pairs[touching]


def contacts_from_geometry(frame: Frame, tol: float = 0.0) -> Contacts:
    """Geometric contacts of a frame; no forces, so every contact is FRICTIONLESS (layer ``all``)."""
    pairs = find_contacts(frame.positions, frame.radii, frame.box, tol)
    return Contacts(pairs, dimension=frame.dimension, source=frame.source)


def classify_sliding(normal_force: np.ndarray, tangential_force: np.ndarray, mu: float, rtol: float) -> np.ndarray:
    """Contact states from forces: SLIDING where |Ft| >= mu |Fn| (1 - rtol), else NONSLIDING.

    ``rtol`` absorbs the rounding of forces printed with a few digits (a contact exactly at the
    Coulomb limit must count as sliding), so an unloaded contact (Fn = Ft = 0) counts as
    sliding too. ``tangential_force`` is (M, d) or magnitudes (M,).
    """
    if not (np.isfinite(mu) and mu >= 0):
        raise ValueError(f"friction coefficient mu must be finite and >= 0, got {mu}")
    if not (0 <= rtol < 1):
        raise ValueError(f"sliding tolerance rtol must be in [0, 1), got {rtol}")
    ft = np.asarray(tangential_force, dtype=np.float64)
    ft_mag = np.linalg.norm(ft, axis=1) if ft.ndim == 2 else np.abs(ft)
    sliding = ft_mag >= mu * np.abs(np.asarray(normal_force)) * (1.0 - rtol)
    return np.where(sliding, ContactState.SLIDING, ContactState.NONSLIDING).astype(np.int8)
