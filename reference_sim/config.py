"""Initial configurations: a seeded overlap-free bidisperse generator and LF-DEM's configuration format."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from .neighbours import pair_vector

if TYPE_CHECKING:
    from .config_3d import Configuration3D

#: random overlap-free bidisperse packings jam near this area fraction in 2D
PHI_MAX = 0.84


def particle_arrays(positions: np.ndarray, radii: np.ndarray, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """positions (N, dim) and radii (N,) as contiguous float64; ValueError if their particle counts differ."""
    positions = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, dim)
    radii = np.ascontiguousarray(radii, dtype=np.float64).reshape(-1)
    if positions.shape[0] != radii.shape[0]:
        raise ValueError("positions and radii disagree on the number of particles")
    return positions, radii


@dataclass
class Configuration:
    """Discs in the box [0, lx) x [0, ly) (x flow, y gradient), Lees-Edwards offset ``shear_offset``.

    positions (N, 2) and radii (N,) in units of the small radius a.
    """

    positions: np.ndarray
    radii: np.ndarray
    lx: float
    ly: float
    shear_offset: float = 0.0

    def __post_init__(self) -> None:
        self.positions, self.radii = particle_arrays(self.positions, self.radii, 2)
        self.lx = float(self.lx)
        self.ly = float(self.ly)
        self.shear_offset = float(self.shear_offset) % self.lx

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.radii.shape[0])

    @property
    def phi(self) -> float:
        """Area fraction sum(pi a^2) / (lx ly)."""
        return float(np.pi * np.sum(self.radii**2) / (self.lx * self.ly))


def bidisperse_counts(n: int, ratio: float = 1.4) -> tuple[int, int]:
    """Numbers of small and large discs with equal area fractions: n_small = ratio^2 n_large (500 -> 331, 169)."""
    n_large = int(round(n / (1.0 + ratio**2)))
    return n - n_large, n_large


@njit(cache=True)
def _overlap_forces(pos, radii, lx, ly, inflate, force, ncx, ncy, head, nxt):
    """Harmonic overlap forces of discs with radii times ``inflate``; returns the largest relative overlap."""
    n = pos.shape[0]
    wx = lx / ncx
    wy = ly / ncy
    head[:] = -1
    for i in range(n):
        c = min(int(pos[i, 1] / wy), ncy - 1) * ncx + min(int(pos[i, 0] / wx), ncx - 1)
        nxt[i] = head[c]
        head[c] = i
    force[:] = 0.0
    worst = 0.0
    for i in range(n):
        cxi = min(int(pos[i, 0] / wx), ncx - 1)
        cyi = min(int(pos[i, 1] / wy), ncy - 1)
        for ddy in range(-1, 2):
            for ddx in range(-1, 2):
                c = ((cyi + ddy) % ncy) * ncx + (cxi + ddx) % ncx
                j = head[c]
                while j >= 0:
                    if j > i:
                        dx, dy, _ = pair_vector(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], lx, ly, 0.0)
                        s = (radii[i] + radii[j]) * inflate
                        r2 = dx * dx + dy * dy
                        if r2 < s * s:
                            r = math.sqrt(r2)
                            ov = s - r
                            worst = max(worst, ov / s)
                            ux, uy = (dx / r, dy / r) if r > 0.0 else (1.0, 0.0)
                            force[i, 0] -= ov * ux
                            force[i, 1] -= ov * uy
                            force[j, 0] += ov * ux
                            force[j, 1] += ov * uy
                    j = nxt[j]
    return worst


@njit(cache=True)
def _fire_velocities(force, vel, dt, dt_max, alpha, n_pos):
    """One FIRE update of the velocities (in place) for the relaxation of overlaps: steer along the
    force while the power is positive (growing dt after 5 such steps), else stop and halve dt.
    Returns the new dt, alpha and count of positive-power steps."""
    power = np.sum(force * vel)
    fnorm = math.sqrt(np.sum(force * force))
    vnorm = math.sqrt(np.sum(vel * vel))
    if power > 0.0:
        vel[:] = (1.0 - alpha) * vel + alpha * vnorm * force / max(fnorm, 1e-300)
        n_pos += 1
        if n_pos > 5:
            dt = min(1.1 * dt, dt_max)
            alpha *= 0.99
    else:
        vel[:] = 0.0
        dt *= 0.5
        alpha = 0.1
        n_pos = 0
    vel += dt * force
    return dt, alpha, n_pos


@njit(cache=True)
def _relax_overlaps(pos, radii, lx, ly, inflate, max_iter):
    """FIRE minimisation of the harmonic overlap energy until no inflated discs overlap; iterations or -1.

    The energy uses radii inflated 0.2 % further, so the minimiser need not reach exactly zero energy.
    """
    n = pos.shape[0]
    relax = inflate * 1.002
    accept = 1.0 - inflate / relax
    amax = radii.max() * relax
    ncx = int(lx // (2.0 * amax))
    ncy = int(ly // (2.0 * amax))
    if ncx < 3 or ncy < 3:
        ncx = 1
        ncy = 1
    head = np.empty(ncx * ncy, np.int64)
    nxt = np.empty(n, np.int64)
    force = np.zeros((n, 2))
    vel = np.zeros((n, 2))
    dt, dt_max, alpha, n_pos = 0.1, 0.5, 0.1, 0
    for it in range(max_iter):
        worst = _overlap_forces(pos, radii, lx, ly, relax, force, ncx, ncy, head, nxt)
        if worst < accept:
            return it
        dt, alpha, n_pos = _fire_velocities(force, vel, dt, dt_max, alpha, n_pos)
        for i in range(n):
            pos[i, 0] = (pos[i, 0] + dt * vel[i, 0]) % lx
            pos[i, 1] = (pos[i, 1] + dt * vel[i, 1]) % ly
            if pos[i, 0] >= lx:
                pos[i, 0] -= lx
            if pos[i, 1] >= ly:
                pos[i, 1] -= ly
    return -1


def random_configuration(
    n: int = 500,
    phi: float = 0.76,
    seed: int | None = 0,
    ratio: float = 1.4,
    min_gap: float = 0.01,
    max_iter: int = 200000,
) -> Configuration:
    """Random overlap-free bidisperse discs (radii 1 and ``ratio``, equal area fractions) at area fraction ``phi``.

    Positions are uniform at random (seeded), then overlaps of discs inflated by (1 + min_gap/2) are relaxed
    away, so every reduced gap h = 2r/(a_i + a_j) - 2 is at least about ``min_gap`` (LF-DEM's own generator leaves
    about 0.01). Square box; small discs first, as LF-DEM orders them.
    """
    if not 0.0 < phi < PHI_MAX:
        raise ValueError(f"phi must lie in (0, {PHI_MAX}): random overlap-free packings jam near {PHI_MAX} in 2D")
    n_small, n_large = bidisperse_counts(n, ratio)
    radii = np.concatenate([np.ones(n_small), np.full(n_large, float(ratio))])
    side = math.sqrt(math.pi * float(np.sum(radii**2)) / phi)
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, side, size=(n, 2))
    inflate = 1.0 + 0.5 * min_gap
    its = _relax_overlaps(pos, radii, side, side, inflate, max_iter)
    if its < 0:
        raise RuntimeError(f"could not remove overlaps at phi={phi} within {max_iter} FIRE iterations; "
                           "lower phi or min_gap")
    return Configuration(pos, radii, side, side, 0.0)


def read_lfdem_config(path: str | os.PathLike[str]) -> Configuration | Configuration3D:
    """Read LF-DEM's configuration file; LF-DEM's (x, z) become our (x, y), ``dispx`` the shear offset. A file
    with ly > 0 is 3D and gives a Configuration3D (config_3d.read_lfdem_config_3d)."""
    lines = Path(path).read_text().splitlines()
    if len(lines) < 2 or not lines[0].startswith("#") or not lines[1].startswith("#"):
        raise ValueError(f"{path}: expected two '#' header lines (keys, then values)")
    keys = lines[0].lstrip("#").split()
    values = [float(v) for v in lines[1].lstrip("#").split()]
    header = dict(zip(keys, values, strict=False))
    for key in ("np1", "np2", "lx", "lz"):
        if key not in header:
            raise ValueError(f"{path}: header lacks {key!r}")
    if header.get("ly", 0.0) != 0.0:  # a 3D configuration
        from .config_3d import read_lfdem_config_3d

        return read_lfdem_config_3d(path)
    rows = [ln.split() for ln in lines[2:] if ln.strip() and not ln.lstrip().startswith("#")]
    data = np.array([[float(v) for v in row[:4]] for row in rows], dtype=np.float64)
    n = int(header["np1"]) + int(header["np2"])
    if data.shape[0] != n:
        raise ValueError(f"{path}: header says {n} particles, file has {data.shape[0]}")
    lx, lz = header["lx"], header["lz"]
    pos = np.column_stack([data[:, 0] % lx, data[:, 2] % lz])
    return Configuration(pos, data[:, 3], lx, lz, header.get("dispx", 0.0))


def write_lfdem_config(cfg: Configuration, path: str | os.PathLike[str]) -> None:
    """Write ``cfg`` in LF-DEM's 2D configuration format (our y becomes LF-DEM's z)."""
    small = float(cfg.radii.min())
    is_small = np.isclose(cfg.radii, small)
    area = cfg.lx * cfg.ly
    vf1 = float(np.pi * np.sum(cfg.radii[is_small] ** 2) / area)
    vf2 = float(np.pi * np.sum(cfg.radii[~is_small] ** 2) / area)
    head = [int(is_small.sum()), int((~is_small).sum()), repr(vf1 + vf2), repr(cfg.lx), 0, repr(cfg.ly),
            repr(vf1), repr(vf2), repr(cfg.shear_offset), 0]
    out = ["# np1 np2 vf lx ly lz vf1 vf2 dispx dispy", "# " + " ".join(str(v) for v in head)]
    out += [f"{float(x)!r} 0 {float(y)!r} {float(a)!r}" for (x, y), a in zip(cfg.positions, cfg.radii, strict=True)]
    Path(path).write_text("\n".join(out) + "\n")
