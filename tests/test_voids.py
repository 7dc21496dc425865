"""Void domains on hand-built frames with known counts and areas, 2D and 3D (issue 5 hard cases)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cfntool import Box, Contacts, ContactState, Frame
from cfntool.contacts import contacts_from_geometry
from cfntool.plugins import get_host
from cfntool_plugins.voids import Voids, void_grid


def frame_from_mask(occupied: np.ndarray, lengths, periodic=True, tilt=None) -> Frame:
    """Network particles (non-sliding chain) at the centres of the occupied cells of a grid of
    occupied.shape cells over the box, plus one particle without contacts in an empty cell."""
    occupied = np.asarray(occupied, bool)
    box = Box(lengths, periodic=periodic, tilt=tilt)
    h = box.lengths / np.asarray(occupied.shape)
    centres = (np.argwhere(occupied) + 0.5) * h
    if len(centres) == 1:
        centres = np.repeat(centres, 2, axis=0)
    m = max(len(centres) - 1, 0)
    pairs = np.stack([np.arange(m), np.arange(1, m + 1)], axis=1)
    state = np.full(m, ContactState.NONSLIDING, np.int8)
    loose = np.argwhere(~occupied)[:1]
    positions = np.concatenate([centres, (loose + 0.5) * h]).reshape(-1, box.dimension)
    radii = np.full(len(positions), 0.1 * h.min())
    return Frame(positions, radii, box, contacts=Contacts(pairs, state, dimension=box.dimension))


def grid_of(occupied, lengths=None, periodic=True, tilt=None, **options):
    occupied = np.asarray(occupied, bool)
    lengths = occupied.shape if lengths is None else lengths
    frame = frame_from_mask(occupied, lengths, periodic, tilt)
    return void_grid(frame, "nonsliding", cells=occupied.shape, **options)


def plus(shape) -> np.ndarray:
    """Occupied middle planes (2D: a row and a column) that cut the box into 2^d pieces."""
    occ = np.zeros(shape, bool)
    for axis, n in enumerate(shape):
        index = [slice(None)] * len(shape)
        index[axis] = n // 2
        occ[tuple(index)] = True
    return occ


# -- grid geometry -------------------------------------------------------------------------
def test_default_grid_is_the_papers_13_by_13():
    frame = Frame([[1.0, 1.0], [3.0, 1.0], [30.0, 30.0]], [1.0, 1.0, 1.4], Box([52.0, 52.0]),
                  contacts=Contacts([[0, 1]], [ContactState.NONSLIDING]))
    grid = void_grid(frame, "nonsliding")
    assert grid.shape == (13, 13)
    np.testing.assert_allclose(grid.cell_size, [4.0, 4.0])
    assert grid.n_cells - int(grid.occupied.sum()) == 168  # both network discs in cell (0, 0)
    assert grid.n_domains == 1


@pytest.mark.parametrize(
    ("lengths", "cell", "shape"),
    [((50.0, 49.0), 4.0, (13, 12)), ((10.0, 10.0), 4.0, (3, 3)), ((3.0, 1.9), 4.0, (1, 1)),
     ((52.0, 52.0, 26.0), 4.0, (13, 13, 7)), ((50.0, 49.0, 3.0), 4.0, (13, 12, 1))],
)
def test_side_not_a_multiple_of_the_cell_stretches_cells(lengths, cell, shape):
    """n = max(1, floor(L / cell + 1/2)) cells of side L / n: no partial cells (12.5 rounds up)."""
    d = len(lengths)
    frame = Frame(np.full((2, d), 0.5), [1.0, 1.0], Box(lengths), contacts=Contacts([[0, 1]], [2]))
    grid = void_grid(frame, "nonsliding", cell=cell)
    assert grid.shape == shape
    np.testing.assert_allclose(grid.cell_size * np.asarray(shape), lengths)
    np.testing.assert_allclose(grid.cell_volume * grid.n_cells, np.prod(lengths))
    side = Voids(cell=cell).compute(frame, "nonsliding")["cell_side"]  # reported: what was used
    assert side == pytest.approx(np.prod(np.asarray(lengths) / np.asarray(shape)) ** (1.0 / d))


def test_side_not_a_multiple_places_particles_by_stretched_cells():
    # L = 50 with cell 4 -> 13 cells of 50/13 = 3.846: x = 49.9 is in the last cell, x = 3.9 in the second
    frame = Frame([[49.9, 1.0], [3.9, 1.0]], [1.0, 1.0], Box([50.0, 50.0]), contacts=Contacts([[0, 1]], [2]))
    grid = void_grid(frame, "nonsliding")
    assert grid.occupied[12, 0] and grid.occupied[1, 0] and grid.occupied.sum() == 2


def test_cells_option_per_axis_and_radius_unit():
    frame = Frame([[0.5, 0.5], [1.5, 0.5]], [1.0, 2.0], Box([20.0, 10.0]), contacts=Contacts([[0, 1]], [2]))
    assert void_grid(frame, cells=(5, 7)).shape == (5, 7)
    assert void_grid(frame, cells=4).shape == (4, 4)
    assert void_grid(frame, cell=2.0, radius_unit=0.5).shape == (20, 10)
    with pytest.raises(ValueError, match="not both"):
        void_grid(frame, cell=2.0, cells=4)


# -- hard cases, 2D ------------------------------------------------------------------------
def test_empty_layer_is_one_domain_the_whole_box():
    frame = frame_from_mask(plus((8, 8)), (16.0, 16.0))
    grid = void_grid(frame, "sliding", cells=8)  # every contact is non-sliding
    assert grid.n_domains == 1 and grid.domain_sizes.tolist() == [64]
    values = Voids(cells=8).compute(frame, "sliding")
    assert values["empty_cells"] == 64 and values["void_fraction"] == 1.0 and values["largest_domain"] == 64
    assert values["void_volume"] == pytest.approx(256.0)
    assert values["domain_size_histogram"][6] == 1 and values["domain_size_histogram"].sum() == 1


def test_frame_without_particles_needs_cells():
    frame = Frame(np.zeros((0, 2)), np.zeros(0), Box([10.0, 10.0]), contacts=Contacts.empty(2))
    assert void_grid(frame, cells=3).domain_sizes.tolist() == [9]
    with pytest.raises(ValueError, match="give cells"):
        void_grid(frame)


@pytest.mark.parametrize("rule", ["center", "overlap"])
@pytest.mark.parametrize("shape", [(6, 5), (4, 3, 5)])
def test_fully_occupied_grid_has_no_domain(rule, shape):
    frame = frame_from_mask(np.ones(shape, bool), np.asarray(shape) * 2.0)
    grid = void_grid(frame, "nonsliding", cells=shape, rule=rule)
    assert grid.n_domains == 0 and not grid.labels.any()
    values = Voids(cells=shape, rule=rule).compute(frame, "nonsliding")
    assert values["empty_cells"] == 0 and values["void_domains"] == 0 and values["largest_domain"] == 0
    assert not values["domain_size_histogram"].any()


@pytest.mark.parametrize(
    ("periodic", "sizes"),
    [((True, True), [49]), ((True, False), [21, 28]), ((False, True), [21, 28]), ((False, False), [9, 12, 12, 16])],
)
def test_plus_pattern_wraps_periodic_axes_only(periodic, sizes):
    """A full row and column cut the torus into one domain wrapping both axes, counted once;
    each non-periodic axis splits it further."""
    grid = grid_of(plus((8, 8)), periodic=periodic)
    assert sorted(grid.domain_sizes.tolist()) == sizes
    assert (grid.labels > 0).sum() == 49 and set(np.unique(grid.labels)) == set(range(len(sizes) + 1))


def test_empty_row_wrapping_one_axis_is_one_domain():
    occ = np.ones((7, 5), bool)
    occ[:, 2] = False  # row y = 2 is empty all along x
    for conn in (4, 8):
        assert grid_of(occ, connectivity=conn).domain_sizes.tolist() == [7]


def test_labels_mark_occupied_cells_zero_and_match_sizes():
    grid = grid_of(plus((8, 6)), periodic=(False, False))
    np.testing.assert_array_equal(grid.labels == 0, grid.occupied)
    np.testing.assert_array_equal(np.bincount(grid.labels.ravel())[1:], grid.domain_sizes)
    assert grid.cell_centres().shape == (8, 6, 2)
    np.testing.assert_allclose(grid.cell_centres()[0, 0], [0.5, 0.5])


def test_diagonal_cells_join_with_full_connectivity_only():
    occ = np.ones((6, 6), bool)
    occ[1, 1] = occ[2, 2] = False
    assert grid_of(occ, connectivity=4).n_domains == 2
    assert grid_of(occ, connectivity=8).n_domains == 1
    occ = np.ones((6, 6), bool)
    occ[5, 5] = occ[0, 0] = False  # diagonal through the periodic corner
    assert grid_of(occ, connectivity=8).n_domains == 1
    assert grid_of(occ, periodic=(False, False), connectivity=8).n_domains == 2


# -- the sheared boundary ------------------------------------------------------------------
def seam_mask() -> np.ndarray:
    """8 x 8 grid, empty only at top-row cell x = 2 and bottom-row cell x = 5."""
    occ = np.ones((8, 8), bool)
    occ[2, 7] = occ[5, 0] = False
    return occ


@pytest.mark.parametrize(
    ("offset", "domains"),
    [(0.0, 2), (-3.0, 1), (5.0, 1), (-3.0 + 8 * 7, 1), (-3.5, 1), (-2.5, 1), (-3.9, 1), (-2.1, 1),
     (-1.5, 2), (-4.5, 2), (-5.5, 2)],
)
def test_domain_connected_only_through_the_sheared_boundary(offset, domains):
    """Top-row cell i faces the bottom-row cells overlapping [i - s, i + 1 - s), s = xy / h:
    with s = -3 that is cell 5; with a fractional s the two cells it straddles."""
    grid = grid_of(seam_mask(), tilt=[offset])
    assert grid.n_domains == domains
    assert grid.domain_sizes.sum() == 2


@pytest.mark.parametrize(("offset", "face", "full"), [(-2.0, 2, 1), (-2.0 + 1e-9, 2, 1), (-4.0, 2, 1), (-1.0, 2, 2),
                                                      (-2.5, 1, 1), (-1.5, 2, 2)])
def test_sheared_boundary_with_whole_and_fractional_offsets(offset, face, full):
    """Whole offsets (within 1e-6 cells) behave as an aligned grid: full connectivity adds the
    diagonal neighbours; fractional ones have the two straddled cells in both connectivities."""
    assert grid_of(seam_mask(), tilt=[offset], connectivity=4).n_domains == face
    assert grid_of(seam_mask(), tilt=[offset], connectivity=8).n_domains == full


def test_sheared_boundary_scales_with_stretched_cells():
    # 8 cells over Lx = 12 (h = 1.5): offset -4.5 is s = -3 cells
    assert grid_of(seam_mask(), lengths=(12.0, 8.0), tilt=[-4.5]).n_domains == 1
    assert grid_of(seam_mask(), lengths=(12.0, 8.0), tilt=[-3.0]).n_domains == 2


def test_overlap_rule_follows_the_sheared_image():
    """A disc sticking out of the top face occupies the bottom-row cells under its image,
    displaced by -xy: at x in [2.217, 2.783] - 3.25 = [6.967, 7.533] (mod 8)."""
    frame = Frame([[2.5, 7.9], [2.5, 7.9]], [0.3, 0.3], Box.lees_edwards([8.0, 8.0], 3.25),
                  contacts=Contacts([[0, 1]], [2]))
    occ = void_grid(frame, "nonsliding", cells=8, rule="overlap").occupied
    assert sorted(map(tuple, np.argwhere(occ).tolist())) == [(2, 7), (6, 0), (7, 0)]
    centre = void_grid(frame, "nonsliding", cells=8, rule="center").occupied
    assert np.argwhere(centre).tolist() == [[2, 7]]


def test_centre_beyond_the_sheared_face_wraps_with_the_offset():
    frame = Frame([[2.5, 8.5], [2.5, 8.5]], [0.1, 0.1], Box.lees_edwards([8.0, 8.0], 3.25),
                  contacts=Contacts([[0, 1]], [2]))
    assert np.argwhere(void_grid(frame, "nonsliding", cells=8).occupied).tolist() == [[7, 0]]


# -- occupancy rules and non-periodic boxes -----------------------------------------------
@pytest.mark.parametrize(("radius", "cells"), [(0.5, 1), (0.6, 5), (0.75, 9), (1.2, 9), (1.6, 21)])
def test_overlap_rule_counts_cells_the_disc_enters(radius, cells):
    """A disc centred in a unit cell enters 5 cells below the corner distance 0.707, 9 above it;
    radius 1.6 reaches 21 (tangency does not count)."""
    frame = Frame([[4.5, 4.5], [4.5, 4.5]], [radius, radius], Box([9.0, 9.0]), contacts=Contacts([[0, 1]], [2]))
    assert void_grid(frame, "nonsliding", cells=9, rule="overlap").occupied.sum() == cells


def test_overlap_rule_wraps_discs_across_plain_periodic_faces():
    frame = Frame([[0.2, 0.2], [0.2, 0.2]], [0.5, 0.5], Box([8.0, 8.0]), contacts=Contacts([[0, 1]], [2]))
    occ = void_grid(frame, "nonsliding", cells=8, rule="overlap").occupied
    assert sorted(map(tuple, np.argwhere(occ).tolist())) == [(0, 0), (0, 7), (7, 0), (7, 7)]


def test_non_periodic_box_ignores_outside_centres_and_clips_discs():
    positions = [[0.2, 0.2], [-0.3, 3.5], [8.0, 3.5], [3.5, 3.5]]
    frame = Frame(positions, [0.5, 0.5, 0.1, 0.1], Box([8.0, 8.0], periodic=False),
                  contacts=Contacts([[0, 1], [2, 3]], [2, 2]))
    centre = void_grid(frame, "nonsliding", cells=8).occupied
    assert sorted(map(tuple, np.argwhere(centre).tolist())) == [(0, 0), (3, 3), (7, 3)]  # x = L is inside
    overlap = void_grid(frame, "nonsliding", cells=8, rule="overlap").occupied
    assert sorted(map(tuple, np.argwhere(overlap).tolist())) == [(0, 0), (0, 3), (3, 3), (7, 3)]


def test_non_periodic_wall_of_occupied_cells_splits_the_box():
    occ = np.zeros((8, 8), bool)
    occ[3, :] = True  # a column of occupied cells at x = 3
    assert grid_of(occ, periodic=(True, True)).n_domains == 1
    assert sorted(grid_of(occ, periodic=(False, True)).domain_sizes.tolist()) == [24, 32]


# -- hard cases, 3D ------------------------------------------------------------------------
@pytest.mark.parametrize("conn", [6, 26])
def test_3d_empty_layer_is_one_domain(conn):
    frame = frame_from_mask(plus((4, 5, 6)), (4.0, 5.0, 6.0))
    grid = void_grid(frame, "sliding", cells=(4, 5, 6), connectivity=conn)
    assert grid.domain_sizes.tolist() == [120]
    assert Voids(cells=(4, 5, 6)).compute(frame, "sliding")["void_volume"] == pytest.approx(120.0)


@pytest.mark.parametrize(
    ("periodic", "sizes"),
    [((True, True, True), [343]), ((True, True, False), [147, 196]),
     ((False, False, False), [27, 36, 36, 36, 48, 48, 48, 64])],
)
def test_3d_middle_planes_wrap_all_periodic_axes(periodic, sizes):
    grid = grid_of(plus((8, 8, 8)), periodic=periodic)
    assert sorted(grid.domain_sizes.tolist()) == sizes


def test_3d_diagonal_voxels_join_with_26_connectivity_only():
    occ = np.ones((5, 5, 5), bool)
    occ[1, 1, 1] = occ[2, 2, 2] = False
    assert grid_of(occ, connectivity=6).n_domains == 2
    assert grid_of(occ, connectivity=26).n_domains == 1
    with pytest.raises(ValueError, match="not valid in 3D"):
        grid_of(occ, connectivity=8)


@pytest.mark.parametrize(("tilt", "domains"), [((0.0, 0.0, 0.0), 2), ((-3.0, 0.0, 0.0), 1), ((-3.5, 0.0, 0.0), 1),
                                               ((-1.5, 0.0, 0.0), 2)])
def test_3d_domain_connected_only_through_the_sheared_y_face(tilt, domains):
    occ = np.ones((8, 8, 3), bool)
    occ[2, 7, :] = occ[5, 0, :] = False  # two empty columns along z, at the top and bottom rows
    assert grid_of(occ, tilt=tilt).n_domains == domains


@pytest.mark.parametrize(("tilt", "conn", "domains"), [((0.0, 2.0, 1.0), 6, 1), ((0.0, 2.5, 1.5), 6, 1),
                                                       ((0.0, 0.0, 0.0), 6, 2), ((0.0, 1.0, 0.0), 26, 1),
                                                       ((0.0, 1.0, 0.0), 6, 2), ((0.0, 1.5, 0.5), 6, 1)])
def test_3d_domain_connected_only_through_the_tilted_z_face(tilt, conn, domains):
    """Across +z the image is displaced by (xz, yz): voxel (i, j, top) faces the bottom voxels
    overlapping [i - xz, i + 1 - xz) x [j - yz, j + 1 - yz)."""
    occ = np.ones((6, 6, 6), bool)
    occ[3, 3, 5] = occ[1, 2, 0] = False
    assert grid_of(occ, tilt=tilt, connectivity=conn).n_domains == domains


@pytest.mark.parametrize("rule", ["center", "overlap"])
@pytest.mark.parametrize("conn", [6, 26])
@pytest.mark.parametrize(("periodic_z", "k"), [(True, 1), (True, 3), (False, 3)])
def test_3d_slabs_of_touching_spheres_split_space_into_k_domains(rule, conn, periodic_z, k):
    """k layers of touching unit spheres (a square lattice of spacing 2 at heights z_s) split a
    24^3 box (12^3 voxels of side 2) into k domains when z is periodic, k + 1 when it is not."""
    heights = [3.2 + 8.0 * s for s in range(k)]
    xy = np.stack(np.meshgrid(np.arange(1.0, 24.0, 2.0), np.arange(1.0, 24.0, 2.0), indexing="ij"), -1).reshape(-1, 2)
    positions = np.concatenate([np.column_stack([xy, np.full(len(xy), z)]) for z in heights])
    box = Box([24.0, 24.0, 24.0], periodic=(True, True, periodic_z))
    frame = Frame(positions, np.ones(len(positions)), box)
    frame.contacts = contacts_from_geometry(frame, tol=1e-6)
    assert len(frame.contacts) == k * 2 * 144  # four in-plane neighbours each
    grid = void_grid(frame, "all", cell=2.0, rule=rule, connectivity=conn)
    layers_per_slab = 1 if rule == "center" else 2  # z = 3.2 +- 1 spans voxels 1 and 2
    expected = k + (0 if periodic_z else 1)
    assert grid.n_domains == expected
    assert grid.domain_sizes.sum() == 144 * (12 - layers_per_slab * k)
    values = Voids(cell=2.0, rule=rule, connectivity=conn).compute(frame, "all")
    assert values["void_volume"] == pytest.approx(8.0 * 144 * (12 - layers_per_slab * k))
    assert values["void_fraction"] == pytest.approx(1 - layers_per_slab * k / 12)


# -- the metric ------------------------------------------------------------------------------
def test_metric_is_registered_with_units_for_every_quantity():
    cls = get_host().registry.metric("voids")
    assert cls is Voids
    frame = frame_from_mask(plus((6, 6)), (24.0, 24.0))
    values = Voids(cells=6).compute(frame, "nonsliding")
    assert set(values) == set(Voids.units)
    assert values["domain_size_histogram"].shape == (16,)


@pytest.mark.parametrize(
    "options",
    [{"cell": 2.0, "cells": 4}, {"rule": "centre"}, {"connectivity": 5}, {"cell": -1.0}, {"cells": 0},
     {"size_bins": 0}, {"radius_unit": 0.0}],
)
def test_metric_rejects_bad_options(options):
    with pytest.raises(ValueError, match="voids"):
        Voids.create(options)


def test_metric_options_from_json_and_parameters():
    metric = Voids.create({"cells": [13, 13], "connectivity": 8})
    assert metric.cells == (13, 13) and metric.cell is None
    assert Voids().parameters()["cell"] == 4.0
    with pytest.raises(ValueError, match="not valid in 2D"):
        Voids(cells=4, connectivity=26).compute(frame_from_mask(plus((4, 4)), (4.0, 4.0)), "nonsliding")


def test_histogram_bins_and_reduce_over_frames():
    occ = np.ones((8, 8), bool)
    occ[0, 0] = False  # 1 cell
    occ[2, 2:4] = False  # 2 cells
    occ[4, 2:7] = False  # 5 cells
    metric = Voids(cells=8, size_bins=3)
    values = metric.compute(frame_from_mask(occ, (8.0, 8.0)), "nonsliding")
    np.testing.assert_array_equal(values["domain_size_histogram"], [1, 1, 1])  # 5 falls in the last bin
    other = metric.compute(frame_from_mask(plus((8, 8)), (8.0, 8.0)), "nonsliding")
    summary = metric.reduce([values, other])
    assert summary["void_domains"]["mean"] == 2.0 and summary["domain_size_histogram"]["mean"] == [0.5, 0.5, 1.0]


def test_cli_analyze_reports_empty_cells_and_domains_with_errors(tmp_path: Path):
    from click.testing import CliRunner

    from cfntool.cli import cli
    from cfntool.synthetic import sheared_trajectory

    traj = sheared_trajectory(n=120, frames=4)
    path = tmp_path / "t.h5md"
    get_host().registry.writer_for(str(path)).write(iter(traj), path, metadata=traj.metadata)
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["analyze", str(path), "--metric", "voids", "--layer", "nonsliding",
                                      "--out", str(out), "--option", "voids.cell=3"])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    row = summary["metrics"]["voids"]["nonsliding"]
    for q in ("empty_cells", "void_domains"):
        assert row[q]["n"] == 4 and np.isfinite(row[q]["mean"]) and np.isfinite(row[q]["stderr"])
    assert summary["parameters"]["metrics"]["voids"]["cell"] == 3.0
