"""Void voxels of a real 3D LAMMPS granular shear run (tests/fixtures/lammps/3d), read through the
``lammps`` reader, against independent brute-force occupancy and connectivity."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from test_voids_properties import reference_partition

from cfntool import Frame
from cfntool.network import degrees
from cfntool.plugins import get_host
from cfntool_plugins.voids import Voids, void_grid

DUMP = Path(__file__).parent / "fixtures" / "lammps" / "3d" / "shear3d.lammpstrj"
MU = 0.5  # as in in.shear3d


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> list[Frame]:
    mp = pytest.MonkeyPatch()
    mp.setenv("CFNTOOL_CACHE_DIR", str(tmp_path_factory.mktemp("lammps-cache")))
    try:
        return list(get_host().registry.reader("lammps").open(str(DUMP), mu=MU))
    finally:
        mp.undo()


def reference_occupancy(frame: Frame, layer: str, shape: tuple[int, ...], rule: str) -> np.ndarray:
    """Occupied voxels from first principles: the voxel holding a wrapped network centre, or every
    voxel closer than a radius to some lattice image of a network sphere."""
    net = degrees(frame, layer) > 0
    box = frame.box
    h = box.lengths / np.asarray(shape)
    if rule == "center":
        occ = np.zeros(shape, bool)
        idx = np.floor((box.wrap(frame.positions[net])[0] - box.origin) / h).astype(int) % np.asarray(shape)
        occ[tuple(idx.T)] = True
        return occ
    corners = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 1, 3) * h
    centres = box.wrap(frame.positions[net])[0] - box.origin
    dist2 = np.full((corners.shape[0], centres.shape[0]), np.inf)
    for m in itertools.product(range(-1, 2), repeat=3):
        image = centres + box.matrix @ np.asarray(m, float)
        gap = np.maximum(np.maximum(corners - image, image - corners - h), 0)
        dist2 = np.minimum(dist2, np.sum(gap**2, axis=-1))
    return np.any(dist2 < frame.radii[net] ** 2, axis=1).reshape(shape)


def test_fixture_is_a_sheared_3d_granular_run(frames):
    assert len(frames) == 3 and all(f.dimension == 3 for f in frames)
    assert any(f.box.tilt[0] != 0 for f in frames)  # the Lees-Edwards (xy) face is exercised
    assert all(f.contacts is not None and len(f.contacts.layer_pairs("sliding")) for f in frames[1:])


@pytest.mark.parametrize("rule", ["center", "overlap"])
@pytest.mark.parametrize("conn", [6, 26])
@pytest.mark.parametrize("layer", ["nonsliding", "sliding"])
def test_lammps_voxels_match_brute_force(frames, rule, conn, layer):
    """Cell 2 small radii = 1.0 length unit: 8^3 voxels of 7.65/8 on the 7.65^3 box, so the
    sheared offsets xy = 2.295, -3.06 are not whole cells (straddling seam voxels)."""
    for frame in frames:
        grid = void_grid(frame, layer, cell=2.0, rule=rule, connectivity=conn)
        assert grid.shape == (8, 8, 8)
        np.testing.assert_allclose(grid.origin, frame.box.origin)
        np.testing.assert_array_equal(grid.occupied, reference_occupancy(frame, layer, grid.shape, rule))
        reference = reference_partition(~grid.occupied, frame.box, conn == 26)
        np.testing.assert_array_equal(grid.labels > 0, reference >= 0)
        flat = grid.labels.ravel()
        ref = reference.ravel()
        for lab in range(1, grid.n_domains + 1):
            assert len(set(ref[flat == lab])) == 1  # each domain is one reference component...
        assert len(set(ref[ref >= 0])) == grid.n_domains  # ...and there are as many


def test_lammps_metric_over_the_trajectory(frames):
    metric = Voids(cell=2.0)
    rows = [metric.compute(f, "nonsliding") for f in frames]
    summary = metric.reduce(rows)
    assert summary["void_domains"]["n"] == 3
    assert all(0 < r["void_fraction"] < 1 and r["void_domains"] >= 1 for r in rows)
    cell_volume = np.prod(frames[0].box.lengths / 8)
    assert rows[0]["void_volume"] == pytest.approx(rows[0]["empty_cells"] * cell_volume)
