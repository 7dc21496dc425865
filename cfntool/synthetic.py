"""Synthetic disc packings and sheared trajectories with known structure, for tests and examples.

These are geometry, not physics: bidisperse discs (radii 1 and 1.4, equal area fractions)
relaxed by steepest descent on a soft overlap energy, sheared affinely through a
Lees-Edwards box, contacts from geometry and random forces that put a chosen fraction of
contacts exactly at the Coulomb limit. Use the reference simulator for physical data.
"""

from __future__ import annotations

import numpy as np

from .contacts import candidate_pairs, classify_sliding, find_contacts, separations
from .frame import Box, Contacts, Frame
from .trajectory import MemoryTrajectory


def bidisperse_radii(n: int, ratio: float = 1.4) -> np.ndarray:
    """Radii 1 and ``ratio`` with equal total areas (N = 500 gives 331 small + 169 large)."""
    n_small = int(round(n * ratio**2 / (1.0 + ratio**2)))
    return np.concatenate([np.ones(n_small), np.full(n - n_small, ratio)])


def relax(positions: np.ndarray, radii: np.ndarray, box: Box, iterations: int = 200, step: float = 0.25) -> np.ndarray:
    """Push overlapping discs apart (gradient descent on sum of overlap^2), returns wrapped positions."""
    pos = box.wrap(positions)[0]
    for _ in range(iterations):
        pairs = candidate_pairs(pos, box, 2.0 * radii.max())
        if len(pairs) == 0:
            break
        d = separations(pos, pairs, box)
        r = np.linalg.norm(d, axis=1)
        overlap = radii[pairs[:, 0]] + radii[pairs[:, 1]] - r
        hit = overlap > 0
        if not hit.any():
            break
        push = (step * overlap[hit] / np.maximum(r[hit], 1e-12))[:, None] * d[hit]
        move = np.zeros_like(pos)
        np.add.at(move, pairs[hit, 0], -push)
        np.add.at(move, pairs[hit, 1], push)
        pos = box.wrap(pos + move)[0]
    return pos


def disc_packing(n: int, phi: float, seed: int = 0, shear_offset: float = 0.0) -> tuple[np.ndarray, np.ndarray, Box]:
    """Relaxed random bidisperse discs at area fraction ``phi`` in a square periodic box."""
    rng = np.random.default_rng(seed)
    radii = bidisperse_radii(n)
    side = float(np.sqrt(np.pi * np.sum(radii**2) / phi))
    box = Box.lees_edwards([side, side], shear_offset)
    positions = relax(rng.random((n, 2)) * side, radii, box)
    return positions, radii, box


def random_contact_forces(
    positions: np.ndarray, box: Box, pairs: np.ndarray, mu: float, sliding_fraction: float, rng: np.random.Generator
) -> Contacts:
    """Contacts for ``pairs`` with exponential normal forces and tangential forces |Ft| <= mu Fn,
    a ``sliding_fraction`` of them exactly at the Coulomb limit."""
    m = len(pairs)
    normal = separations(positions, pairs, box)
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-12)[:, None]
    tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
    fn = rng.exponential(1.0, m)
    at_limit = rng.random(m) < sliding_fraction
    magnitude = np.where(at_limit, mu * fn, mu * fn * rng.uniform(0.0, 0.95, m))
    ft = tangent * (magnitude * rng.choice([-1.0, 1.0], m))[:, None]
    return Contacts(pairs, classify_sliding(fn, ft, mu, 1e-9), fn, ft)


def sheared_trajectory(
    n: int = 200,
    phi: float = 0.78,
    frames: int = 10,
    strain_per_frame: float = 0.05,
    contact_tol: float = 0.03,
    mu: float = 1.0,
    sliding_fraction: float = 0.3,
    seed: int = 0,
) -> MemoryTrajectory:
    """Frames of a packing sheared affinely (x += strain * y, Lees-Edwards offset = strain * Ly)
    with small random displacements, re-relaxed each frame; contacts within ``contact_tol``."""
    rng = np.random.default_rng(seed)
    positions, radii, box = disc_packing(n, phi, seed)
    lx, ly = box.lengths
    out = []
    for k in range(frames):
        strain = k * strain_per_frame
        box = Box.lees_edwards([lx, ly], (strain * ly) % lx)
        if k:
            positions = positions.copy()
            positions[:, 0] += strain_per_frame * (positions[:, 1] - box.origin[1])
            positions += rng.normal(0.0, 0.05, positions.shape)
            positions = relax(positions, radii, box, iterations=50)
        pairs = find_contacts(positions, radii, box, contact_tol)
        contacts = random_contact_forces(positions, box, pairs, mu, sliding_fraction, rng)
        out.append(Frame(positions, radii, box, contacts=contacts, step=k, time=float(k), strain=strain,
                         source=f"synthetic frame {k}"))
    metadata = {"generator": "cfntool.synthetic.sheared_trajectory", "phi": phi, "mu": mu, "n": n,
                "contact_tol": contact_tol, "seed": seed}
    return MemoryTrajectory(out, metadata, path="synthetic")
