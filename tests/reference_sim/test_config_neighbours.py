"""Configurations (generator, LF-DEM format) and the Lees-Edwards cell list."""

from __future__ import annotations

import numpy as np
import pytest


def _all_pairs_brute(pos, radii, lx, ly, d, gap, skin):
    from reference_sim.neighbours import interaction_range, pair_vector

    out = set()
    n = len(radii)
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy, _ = pair_vector(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], lx, ly, d)
            if np.hypot(dx, dy) < interaction_range(radii[i], radii[j], gap) + skin:
                out.add((i, j))
    return out


def test_random_configuration_bidisperse_overlap_free_seeded():
    from reference_sim import random_configuration
    from reference_sim.neighbours import find_pairs

    cfg = random_configuration(n=500, phi=0.76, seed=1)
    assert (np.sum(cfg.radii == 1.0), np.sum(cfg.radii == 1.4)) == (331, 169)
    assert cfg.phi == pytest.approx(0.76, rel=1e-12)
    small = np.pi * np.sum(cfg.radii[cfg.radii == 1.0] ** 2)
    large = np.pi * np.sum(cfg.radii[cfg.radii == 1.4] ** 2)
    assert small / large == pytest.approx(1.0, abs=0.01)  # equal area fractions
    pi, pj = find_pairs(cfg.positions, cfg.radii, cfg.lx, cfg.ly, 0.0, 0.5, 0.0)
    d = cfg.positions[pj] - cfg.positions[pi]
    d -= np.round(d / cfg.lx) * cfg.lx
    h = 2 * np.hypot(d[:, 0], d[:, 1]) / (cfg.radii[pi] + cfg.radii[pj]) - 2
    assert h.min() > 0.009  # overlap-free with LF-DEM's minimal gap of about 0.01
    again = random_configuration(n=500, phi=0.76, seed=1)
    assert np.array_equal(again.positions, cfg.positions)
    other = random_configuration(n=500, phi=0.76, seed=2)
    assert not np.array_equal(other.positions, cfg.positions)


def test_lfdem_format_round_trip(tmp_path, validation_dir):
    from reference_sim import read_lfdem_config, write_lfdem_config

    src = validation_dir / "D2N100VF0.70Bidi1.4_0.5Square_py1_.dat"
    if not src.exists():
        pytest.skip(f"{src} missing")
    cfg = read_lfdem_config(src)
    assert cfg.n == 100 and cfg.shear_offset == 0.0
    raw = np.loadtxt(src, comments="#")
    assert np.allclose(cfg.positions[:, 1], raw[:, 2])  # LF-DEM's z is our y
    cfg.shear_offset = 3.25
    write_lfdem_config(cfg, tmp_path / "c.dat")
    back = read_lfdem_config(tmp_path / "c.dat")
    assert np.array_equal(back.positions, cfg.positions) and np.array_equal(back.radii, cfg.radii)
    assert back.shear_offset == 3.25 and back.lx == cfg.lx and back.ly == cfg.ly


@pytest.mark.parametrize("offset", [0.0, 0.37, 7.9, 23.0])
def test_cell_list_matches_brute_force_across_sheared_boundary(offset):
    from reference_sim.neighbours import find_pairs

    rng = np.random.default_rng(5)
    lx, ly = 30.0, 24.0
    pos = rng.uniform(0, 1, (400, 2)) * [lx, ly]
    radii = np.where(rng.uniform(size=400) < 0.5, 1.0, 1.4)
    pi, pj = find_pairs(pos, radii, lx, ly, offset, 0.5, 0.4)
    assert set(zip(pi.tolist(), pj.tolist(), strict=True)) == _all_pairs_brute(pos, radii, lx, ly, offset, 0.5, 0.4)


@pytest.mark.parametrize("n", [40, 100])  # 40: brute-force search; 100: cell list
def test_pair_arrays_grow_past_their_initial_capacity(n):
    """Crushed clusters (an overlapping start) have more than the 16 N + 16 pairs first allocated."""
    from reference_sim.neighbours import find_pairs

    rng = np.random.default_rng(2)
    lx = ly = 40.0
    pos = rng.uniform(10.0, 11.0, (n, 2))  # every particle within reach of every other
    radii = np.ones(n)
    pi, pj = find_pairs(pos, radii, lx, ly, 3.0, 0.5, 0.1)
    assert len(pi) == n * (n - 1) // 2 > 16 * n + 16
    assert set(zip(pi.tolist(), pj.tolist(), strict=True)) == {(i, j) for i in range(n) for j in range(i + 1, n)}


def test_pair_vector_takes_the_nearest_x_image_for_any_offset():
    """The x wrap shifts once by lx for positions in the box and falls back to rounding for an offset D outside
    [0, lx): the nearest image, |dx| <= lx/2, for D anywhere in (-3 lx, 3 lx); a non-finite position stays
    non-finite (no endless wrapping)."""
    from reference_sim.neighbours import pair_vector

    lx, ly = 30.0, 25.0
    rng = np.random.default_rng(7)
    for _ in range(2000):
        xi, xj = rng.uniform(0.0, lx, 2)
        yi, yj = rng.uniform(0.0, ly, 2)
        d = rng.uniform(-3.0 * lx, 3.0 * lx)
        dx, dy, k = pair_vector(xi, yi, xj, yj, lx, ly, d)
        raw = xj - xi + (-d if k == -1 else d if k == 1 else 0.0)
        assert abs(dx) <= 0.5 * lx + 1e-12
        assert (raw - dx) / lx == pytest.approx(round((raw - dx) / lx), abs=1e-9)
    assert not np.isfinite(pair_vector(0.0, 0.0, np.inf, 0.0, lx, ly, 0.0)[0])
