"""3D configurations (generator, LF-DEM's format and axes) and the Lees-Edwards cell list in 3D."""

from __future__ import annotations

import numpy as np
import pytest

CASE_A3 = "D3N100VF0.5Bidi1.4_0.5Cubic_1_.dat"


def brute_pairs(pos, radii, lx, ly, lz, d, gap, skin):
    """Independently: pairs whose nearest of the 75 Lees-Edwards images (y -> y +- ly with x +- d) is in range."""
    from reference_sim.neighbours import interaction_range

    shifts = np.array([[kx * lx + ky * d, ky * ly, kz * lz] for ky in (-1, 0, 1) for kx in (-2, -1, 0, 1, 2)
                       for kz in (-1, 0, 1)])
    i, j = np.triu_indices(len(radii), 1)
    v = pos[j][:, None, :] + shifts[None] - pos[i][:, None, :]
    r = np.sqrt((v**2).sum(-1).min(1))
    rc = np.array([interaction_range(a, b, gap) for a, b in zip(radii[i], radii[j], strict=True)])
    keep = r < rc + skin
    return set(zip(i[keep].tolist(), j[keep].tolist(), strict=True))


@pytest.mark.parametrize("offset", [0.0, 0.37, 7.9, 17.5])
def test_cell_list_matches_brute_force_across_sheared_boundary(offset):
    from reference_sim.neighbours_3d import find_pairs_3d

    rng = np.random.default_rng(5)
    lx, ly, lz = 20.0, 16.0, 14.0
    pos = rng.uniform(0, 1, (300, 3)) * [lx, ly, lz]
    radii = np.where(rng.uniform(size=300) < 0.5, 1.0, 1.4)
    pi, pj = find_pairs_3d(pos, radii, lx, ly, lz, offset, 0.5, 0.4)
    found = set(zip(pi.tolist(), pj.tolist(), strict=True))
    assert len(found) == len(pi)
    assert found == brute_pairs(pos, radii, lx, ly, lz, offset, 0.5, 0.4)


def test_pair_vector_undoes_a_lees_edwards_wrap():
    """j placed at i + v and wrapped into the box (x -+ D when it leaves through y): d is v again."""
    from reference_sim.neighbours_3d import pair_vector_3d

    rng = np.random.default_rng(8)
    lx, ly, lz, d = 12.0, 10.0, 9.0, 4.3
    for _ in range(200):
        ri = rng.uniform(0, 1, 3) * [lx, ly, lz]
        ri[1] = rng.choice([rng.uniform(0, 1), rng.uniform(ly - 1, ly), ri[1]])
        v = rng.normal(size=3)
        v *= rng.uniform(0, 3.5) / np.linalg.norm(v)
        rj = ri + v
        if rj[1] >= ly:
            rj += [-d, -ly, 0.0]
        elif rj[1] < 0:
            rj += [d, ly, 0.0]
        rj %= [lx, ly, lz]
        dx, dy, dz, k = pair_vector_3d(np.array([ri, rj]), 0, 1, lx, ly, lz, d)
        assert np.allclose([dx, dy, dz], v, atol=1e-12)
        assert k == (1 if ri[1] + v[1] >= ly else -1 if ri[1] + v[1] < 0 else 0)  # the image used: +1 above


def test_random_configuration_bidisperse_overlap_free_seeded():
    from reference_sim import random_configuration_3d
    from reference_sim.neighbours_3d import find_pairs_3d, pair_vector_3d

    cfg = random_configuration_3d(n=500, phi=0.6, seed=1)
    assert (np.sum(cfg.radii == 1.0), np.sum(cfg.radii == 1.4)) == (366, 134)
    assert cfg.lx == cfg.ly == cfg.lz and cfg.phi == pytest.approx(0.6, rel=1e-12)
    small, large = np.sum(cfg.radii[cfg.radii == 1.0] ** 3), np.sum(cfg.radii[cfg.radii == 1.4] ** 3)
    assert small / large == pytest.approx(1.0, abs=0.01)  # equal volume fractions
    pi, pj = find_pairs_3d(cfg.positions, cfg.radii, cfg.lx, cfg.ly, cfg.lz, 0.0, 0.5, 0.0)
    r = np.array([np.linalg.norm(pair_vector_3d(cfg.positions, i, j, cfg.lx, cfg.ly, cfg.lz, 0.0)[:3])
                  for i, j in zip(pi, pj, strict=True)])
    assert (2 * r / (cfg.radii[pi] + cfg.radii[pj]) - 2).min() > 0.009
    assert np.array_equal(random_configuration_3d(n=500, phi=0.6, seed=1).positions, cfg.positions)
    assert not np.array_equal(random_configuration_3d(n=500, phi=0.6, seed=2).positions, cfg.positions)
    with pytest.raises(ValueError, match="jam near"):
        random_configuration_3d(n=100, phi=0.7)


def test_lfdem_axes_and_round_trip(tmp_path, validation_dir):
    """LF-DEM's (x, y, z) = (flow, vorticity, gradient) is read as our (x, z, y); writing maps it back."""
    from reference_sim import Configuration3D, read_lfdem_config, read_lfdem_config_3d, write_lfdem_config_3d

    src = validation_dir / CASE_A3
    cfg = read_lfdem_config_3d(src)
    raw = np.loadtxt(src, comments="#")
    assert np.allclose(cfg.positions, raw[:, [0, 2, 1]] % cfg.lx)
    assert np.array_equal(cfg.radii, raw[:, 3])
    assert isinstance(read_lfdem_config(src), Configuration3D)  # the 2D reader hands a 3D file over
    box = Configuration3D(cfg.positions * [1.0, 0.5, 0.8], cfg.radii, cfg.lx, cfg.ly / 2, cfg.lz * 0.8, 2.5)
    write_lfdem_config_3d(box, tmp_path / "c.dat")
    header = (tmp_path / "c.dat").read_text().splitlines()[1].split()
    assert float(header[5]) == box.lz and float(header[6]) == box.ly  # file ly (vorticity) = our lz, file lz = ly
    back = read_lfdem_config_3d(tmp_path / "c.dat")
    assert np.array_equal(back.positions, box.positions) and np.array_equal(back.radii, box.radii)
    assert (back.lx, back.ly, back.lz, back.shear_offset) == (box.lx, box.ly, box.lz, 2.5)


def test_writer_reproduces_lfdem_generated_file(tmp_path, validation_dir):
    """Read and written back, LF-DEM's own a3 file comes out with its own numbers: header and every row (the
    format LF-DEM reads; benchmarks/lfdem_side_by_side.py --dim 3 feeds LF-DEM files written this way)."""
    from reference_sim import read_lfdem_config_3d, write_lfdem_config_3d

    src = validation_dir / CASE_A3
    write_lfdem_config_3d(read_lfdem_config_3d(src), tmp_path / "c.dat")
    ours, theirs = ((p.read_text().splitlines()) for p in (tmp_path / "c.dat", src))
    assert ours[0] == theirs[0]
    mine, orig = (np.array(h[1].lstrip("#").split(), float) for h in (ours, theirs))
    keys = ours[0].lstrip("#").split()
    exact = [keys.index(k) for k in ("np1", "np2", "lx", "ly", "lz", "dispx", "dispy")]
    assert np.array_equal(mine[exact], orig[exact])
    vf, vf1, vf2 = (mine[keys.index(k)] for k in ("vf", "vf1", "vf2"))
    assert vf == pytest.approx(orig[keys.index("vf")], rel=1e-12) and vf1 + vf2 == pytest.approx(vf, rel=1e-14)
    assert np.array_equal(np.loadtxt(tmp_path / "c.dat"), np.loadtxt(src))


def test_lfdem_reader_errors(tmp_path):
    from reference_sim import read_lfdem_config_3d

    bad = tmp_path / "b.dat"
    bad.write_text("# np1 np2 vf lx ly lz vf1 vf2 dispx dispy\n# 1 0 0.1 10 10 10 0.1 0 0 0.5\n1 1 1 1\n")
    with pytest.raises(ValueError, match="dispy"):
        read_lfdem_config_3d(bad)
    bad.write_text("# np1 np2 vf lx ly lz vf1 vf2 dispx dispy\n# 2 0 0.1 10 10 10 0.1 0 0 0\n1 1 1 1\n")
    with pytest.raises(ValueError, match="header says 2 particles, file has 1"):
        read_lfdem_config_3d(bad)
    bad.write_text("# np1 np2 vf lx ly lz vf1 vf2 dispx dispy\n# 1 0 0.1 10 0 10 0.1 0 0 0\n1 0 1 1\n")
    with pytest.raises(ValueError, match="needs ly > 0"):
        read_lfdem_config_3d(bad)
