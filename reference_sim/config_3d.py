"""3D configurations: a seeded overlap-free bidisperse generator and LF-DEM's 3D configuration format.

Axes (the package boundary, stated once): reference_sim is x flow, y gradient, z vorticity; LF-DEM is
x flow, y vorticity, z gradient. A configuration file's (x, y, z) is read as our (x, z, y) and written back
the same way, with the box (lx, ly, lz) of the file becoming our (lx, lz, ly). Swapping two axes is a
reflection; the model is parity invariant, so every tensor maps by the same permutation (LF-DEM's sigma_xz
is our sigma_xy, its sigma_xy our sigma_xz, its sigma_zz our sigma_yy) and pseudovectors (angular
velocities) by the permutation and a sign change.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from .config import _fire_velocities, particle_arrays
from .neighbours_3d import pair_vector_3d

#: random overlap-free bidisperse sphere packings jam near this volume fraction
PHI_MAX_3D = 0.64
#: our axis c is LF-DEM's axis LFDEM_AXIS[c]
LFDEM_AXIS = (0, 2, 1)


@dataclass
class Configuration3D:
    """Spheres in the box [0, lx) x [0, ly) x [0, lz) (x flow, y gradient, z vorticity), Lees-Edwards offset
    ``shear_offset`` along x for the +y image. positions (N, 3) and radii (N,) in units of the small radius a."""

    positions: np.ndarray
    radii: np.ndarray
    lx: float
    ly: float
    lz: float
    shear_offset: float = 0.0

    def __post_init__(self) -> None:
        self.positions, self.radii = particle_arrays(self.positions, self.radii, 3)
        self.lx, self.ly, self.lz = float(self.lx), float(self.ly), float(self.lz)
        self.shear_offset = float(self.shear_offset) % self.lx

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.radii.shape[0])

    @property
    def phi(self) -> float:
        """Volume fraction sum(4/3 pi a^3) / (lx ly lz)."""
        return float(4.0 / 3.0 * np.pi * np.sum(self.radii**3) / (self.lx * self.ly * self.lz))


def bidisperse_counts_3d(n: int, ratio: float = 1.4) -> tuple[int, int]:
    """Numbers of small and large spheres with equal volume fractions: n_small = ratio^3 n_large
    (100 -> 73, 27 as LF-DEM's generator; 500 -> 366, 134)."""
    n_large = int(round(n / (1.0 + ratio**3)))
    return n - n_large, n_large


@njit(cache=True)
def _overlap_forces_3d(pos, radii, side, inflate, force, nc, head, nxt):
    """Harmonic overlap forces of spheres with radii times ``inflate`` (cubic periodic box, nc^3 cells or one
    cell); returns the largest relative overlap."""
    n = pos.shape[0]
    w = side / nc
    head[:] = -1
    cell = np.empty((n, 3), np.int64)
    for i in range(n):
        for a in range(3):
            cell[i, a] = min(int(pos[i, a] / w), nc - 1)
        c = (cell[i, 2] * nc + cell[i, 1]) * nc + cell[i, 0]
        nxt[i] = head[c]
        head[c] = i
    force[:] = 0.0
    worst = 0.0
    span = 1 if nc >= 3 else 0
    for i in range(n):
        for dz in range(-span, span + 1):
            for dy in range(-span, span + 1):
                for dx in range(-span, span + 1):
                    c = ((((cell[i, 2] + dz) % nc) * nc + (cell[i, 1] + dy) % nc) * nc + (cell[i, 0] + dx) % nc)
                    j = head[c]
                    while j >= 0:
                        if j > i:
                            ex, ey, ez, _ = pair_vector_3d(pos, i, j, side, side, side, 0.0)
                            s = (radii[i] + radii[j]) * inflate
                            r2 = ex * ex + ey * ey + ez * ez
                            if r2 < s * s:
                                r = math.sqrt(r2)
                                ov = s - r
                                worst = max(worst, ov / s)
                                if r > 0.0:
                                    ex, ey, ez = ex / r, ey / r, ez / r
                                else:
                                    ex, ey, ez = 1.0, 0.0, 0.0
                                force[i, 0] -= ov * ex
                                force[i, 1] -= ov * ey
                                force[i, 2] -= ov * ez
                                force[j, 0] += ov * ex
                                force[j, 1] += ov * ey
                                force[j, 2] += ov * ez
                        j = nxt[j]
    return worst


@njit(cache=True)
def _relax_overlaps_3d(pos, radii, side, inflate, max_iter):
    """FIRE minimisation of the harmonic overlap energy until no inflated spheres overlap; iterations or -1.
    The energy uses radii inflated 0.2 % further, so the minimiser need not reach exactly zero energy."""
    n = pos.shape[0]
    relax = inflate * 1.002
    accept = 1.0 - inflate / relax
    nc = int(side // (2.0 * radii.max() * relax))
    if nc < 3:
        nc = 1
    head = np.empty(nc * nc * nc, np.int64)
    nxt = np.empty(n, np.int64)
    force = np.zeros((n, 3))
    vel = np.zeros((n, 3))
    dt, dt_max, alpha, n_pos = 0.1, 0.5, 0.1, 0
    for it in range(max_iter):
        worst = _overlap_forces_3d(pos, radii, side, relax, force, nc, head, nxt)
        if worst < accept:
            return it
        dt, alpha, n_pos = _fire_velocities(force, vel, dt, dt_max, alpha, n_pos)
        for i in range(n):
            for a in range(3):
                x = (pos[i, a] + dt * vel[i, a]) % side
                pos[i, a] = x - side if x >= side else x
    return -1


def random_configuration_3d(n: int = 500, phi: float = 0.55, seed: int | None = 0, ratio: float = 1.4,
                            min_gap: float = 0.01, max_iter: int = 200000) -> Configuration3D:
    """Random overlap-free bidisperse spheres (radii 1 and ``ratio``, equal volume fractions) at volume fraction
    ``phi`` in a cube: uniform positions (seeded), then overlaps of spheres inflated by (1 + min_gap/2) relaxed
    away (FIRE), so every reduced gap is at least about ``min_gap``. Small spheres first, as LF-DEM orders them."""
    if not 0.0 < phi < PHI_MAX_3D:
        raise ValueError(f"phi must lie in (0, {PHI_MAX_3D}): random overlap-free sphere packings jam near "
                         f"{PHI_MAX_3D}")
    n_small, n_large = bidisperse_counts_3d(n, ratio)
    radii = np.concatenate([np.ones(n_small), np.full(n_large, float(ratio))])
    side = (4.0 / 3.0 * math.pi * float(np.sum(radii**3)) / phi) ** (1.0 / 3.0)
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, side, size=(n, 3))
    if _relax_overlaps_3d(pos, radii, side, 1.0 + 0.5 * min_gap, max_iter) < 0:
        raise RuntimeError(f"could not remove overlaps at phi={phi} within {max_iter} FIRE iterations; "
                           "lower phi or min_gap")
    return Configuration3D(pos, radii, side, side, side, 0.0)


def read_lfdem_config_3d(path: str | os.PathLike[str]) -> Configuration3D:
    """Read LF-DEM's 3D configuration file (ly > 0): its (x, y, z) become our (x, z, y) (see the module doc),
    its ``dispx`` the shear offset."""
    lines = Path(path).read_text().splitlines()
    if len(lines) < 2 or not lines[0].startswith("#") or not lines[1].startswith("#"):
        raise ValueError(f"{path}: expected two '#' header lines (keys, then values)")
    header = dict(zip(lines[0].lstrip("#").split(), (float(v) for v in lines[1].lstrip("#").split()), strict=False))
    for key in ("np1", "np2", "lx", "ly", "lz"):
        if key not in header:
            raise ValueError(f"{path}: header lacks {key!r}")
    if not header["ly"] > 0.0:
        raise ValueError(f"{path}: ly = {header['ly']}; a 3D configuration needs ly > 0")
    if header.get("dispy", 0.0) != 0.0:
        raise ValueError(f"{path}: dispy = {header['dispy']} != 0; only a Lees-Edwards shift along x is supported")
    rows = [ln.split() for ln in lines[2:] if ln.strip() and not ln.lstrip().startswith("#")]
    try:
        data = np.array([[float(v) for v in row[:4]] for row in rows], dtype=np.float64).reshape(-1, 4)
    except ValueError as exc:
        raise ValueError(f"{path}: particle lines must read 'x y z radius': {exc}") from None
    n = int(header["np1"]) + int(header["np2"])
    if data.shape[0] != n:
        raise ValueError(f"{path}: header says {n} particles, file has {data.shape[0]}")
    box = np.array([header["lx"], header["ly"], header["lz"]])[list(LFDEM_AXIS)]
    pos = data[:, list(LFDEM_AXIS)] % box
    return Configuration3D(pos, data[:, 3], *box, header.get("dispx", 0.0))


def write_lfdem_config_3d(cfg: Configuration3D, path: str | os.PathLike[str]) -> None:
    """Write ``cfg`` in LF-DEM's 3D configuration format (our y and z become LF-DEM's z and y)."""
    small = float(cfg.radii.min())
    is_small = np.isclose(cfg.radii, small)
    volume = cfg.lx * cfg.ly * cfg.lz
    vf1 = float(4.0 / 3.0 * np.pi * np.sum(cfg.radii[is_small] ** 3) / volume)
    vf2 = float(4.0 / 3.0 * np.pi * np.sum(cfg.radii[~is_small] ** 3) / volume)
    head = [int(is_small.sum()), int((~is_small).sum()), repr(vf1 + vf2), repr(cfg.lx), repr(cfg.lz), repr(cfg.ly),
            repr(vf1), repr(vf2), repr(cfg.shear_offset), 0]
    out = ["# np1 np2 vf lx ly lz vf1 vf2 dispx dispy", "# " + " ".join(str(v) for v in head)]
    out += [" ".join(repr(float(v)) for v in (*row[list(LFDEM_AXIS)], a))
            for row, a in zip(cfg.positions, cfg.radii, strict=True)]
    Path(path).write_text("\n".join(out) + "\n")
