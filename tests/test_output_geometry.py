"""Geometry of the inspection outputs: drawn cell, half-segments, outline, void cells, mobilisation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cfntool import Box, Contacts, ContactState, Frame
from cfntool.output.geometry import (
    HALF_AT_I,
    HALF_AT_J,
    VTK_HEXAHEDRON,
    VTK_QUAD,
    WHOLE,
    box_outline,
    cell_matrix,
    contact_segments,
    mobilisation,
    void_block,
    wrap_into_cell,
)
from cfntool.output.scene import Stamp, choose_time


def crossing_frame() -> Frame:
    """Two touching discs whose bond crosses the sheared y face (offset 3) of a 10 x 10 box,
    plus a pair touching inside the cell."""
    box = Box.lees_edwards([10.0, 10.0], 3.0)
    positions = [[2.0, 0.5], [5.2, 9.6], [6.0, 5.0], [6.9, 5.0]]
    contacts = Contacts([[0, 1], [2, 3]], [ContactState.SLIDING, ContactState.NONSLIDING],
                        [2.0, 1.0], [[1.0, 0.0], [0.0, -0.25]])
    return Frame(positions, [0.5] * 4, box, contacts=contacts, strain=0.3)


def test_crossing_contact_is_two_half_segments_summing_to_the_bond():
    frame = crossing_frame()
    centres = wrap_into_cell(frame.positions, frame.box)
    seg = contact_segments(centres, frame.contacts.pairs, frame.box)
    bond = frame.box.minimum_image(frame.positions[1] - frame.positions[0])
    assert np.allclose(bond, [0.2, -0.9])
    first = np.flatnonzero(seg.contact == 0)
    assert first.size == 2
    assert seg.kind[first].tolist() == [HALF_AT_I, HALF_AT_J]
    ends = seg.coordinates()[first]
    lengths = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    assert lengths.sum() == pytest.approx(np.linalg.norm(bond))
    assert np.allclose(ends[0, 0], centres[0]) and np.allclose(ends[1, 0], centres[1])
    assert np.allclose(ends[0, 1], centres[0] + bond / 2) and np.allclose(ends[1, 1], centres[1] - bond / 2)
    # the two midpoints are images of each other under the box lattice
    frac = np.linalg.solve(frame.box.matrix, ends[0, 1] - ends[1, 1])
    assert np.allclose(frac, np.round(frac)) and np.any(np.round(frac) != 0)
    inside = np.flatnonzero(seg.contact == 1)
    assert inside.size == 1 and seg.kind[inside[0]] == WHOLE
    assert seg.points.shape == (4 + 2, 2)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    tilt=st.floats(-30.0, 30.0),
    n=st.integers(2, 40),
)
def test_segments_never_span_the_box_and_sum_to_the_bond(seed, tilt, n):
    rng = np.random.default_rng(seed)
    box = Box.lees_edwards([12.0, 9.0], tilt)
    positions = rng.uniform(-20, 20, (n, 2))
    pairs = np.array([(i, j) for i in range(n) for j in range(i + 1, n)])[: 3 * n]
    centres = wrap_into_cell(positions, box)
    seg = contact_segments(centres, pairs, box)
    bond = np.linalg.norm(box.minimum_image(positions[pairs[:, 1]] - positions[pairs[:, 0]]), axis=1)
    ends = seg.coordinates()
    lengths = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    total = np.bincount(seg.contact, weights=lengths, minlength=len(pairs))
    assert np.allclose(total, bond)
    assert np.all(lengths <= np.hypot(6.0, 4.5) + 1e-9)  # at most the longest minimum-image bond
    counts = np.bincount(seg.contact, minlength=len(pairs))
    assert set(counts.tolist()) <= {1, 2}
    assert np.array_equal(counts == 2, np.isin(np.arange(len(pairs)), seg.contact[seg.kind == HALF_AT_I]))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), tilt=st.floats(-50.0, 50.0))
def test_wrap_into_cell_moves_by_lattice_vectors_into_the_cell(seed, tilt):
    box = Box.lees_edwards([7.0, 5.0], tilt, origin=[1.0, -2.0])
    positions = np.random.default_rng(seed).uniform(-40, 40, (30, 2))
    h = cell_matrix(box)
    assert abs(h[0, 1]) <= 3.5 + 1e-12
    wrapped = wrap_into_cell(positions, box)
    moved = np.linalg.solve(box.matrix, (positions - wrapped).T).T
    assert np.allclose(moved, np.round(moved), atol=1e-8)
    frac = np.linalg.solve(h, (wrapped - box.origin).T).T
    assert np.all(frac >= -1e-12) and np.all(frac <= 1 + 1e-12)


def test_box_outline_is_the_sheared_parallelogram_and_a_3d_parallelepiped():
    outline = box_outline(Box.lees_edwards([10.0, 8.0], 13.0))  # reduced to tilt 3
    assert outline.cells.tolist() == [[0, 1], [1, 2], [2, 3], [3, 0]]
    assert np.allclose(outline.points[:, :2], [[0, 0], [10, 0], [13, 8], [3, 8]])
    box3 = Box([4.0, 5.0, 6.0], tilt=[1.0, 0.0, 0.5])
    outline3 = box_outline(box3)
    assert outline3.n_points == 8 and outline3.n_cells == 12
    lengths = np.linalg.norm(np.diff(outline3.points[outline3.cells], axis=1)[:, 0], axis=1)
    expected = np.linalg.norm(box3.matrix, axis=0)
    assert sorted(np.round(lengths, 9).tolist()) == sorted(np.round(np.repeat(expected, 4), 9).tolist())


def test_mobilisation_rule():
    frame = Frame([[0, 0], [1, 0], [2, 0], [3, 0]], [0.5] * 4, Box([10.0, 10.0]),
                  contacts=Contacts([[0, 1], [1, 2], [2, 3]], [2, 3, 2], [2.0, 1.0, 0.0],
                                    [[0.0, 1.0], [0.0, -0.5], [0.0, 0.0]]))
    assert np.allclose(mobilisation(frame, 1.0), [0.5, 0.5, np.nan], equal_nan=True)
    assert np.allclose(mobilisation(frame, 0.5), [1.0, 1.0, np.nan], equal_nan=True)
    assert np.all(np.isnan(mobilisation(frame, None)))
    no_forces = Frame(frame.positions, frame.radii, frame.box, contacts=Contacts(frame.contacts.pairs))
    assert np.all(np.isnan(mobilisation(no_forces, 1.0)))


@pytest.mark.parametrize("d", [2, 3])
def test_void_cells_carry_domains_and_sit_in_the_drawn_cell(d):
    from cfntool_plugins.voids import void_grid

    rng = np.random.default_rng(3)
    box = Box.lees_edwards([12.0] * d, 4.0)
    positions = rng.uniform(0, 12, (30, d))
    frame = Frame(positions, [0.5] * 30, box, contacts=Contacts([[0, 1], [2, 3], [4, 5]]))
    grid = void_grid(frame, "all", cells=4)
    block = void_block(grid, box)
    assert block.cell_type == (VTK_QUAD if d == 2 else VTK_HEXAHEDRON)
    assert block.n_cells == int((grid.labels > 0).sum())
    assert sorted(np.unique(block.cell_data["domain"]).tolist()) == list(range(1, grid.n_domains + 1))
    assert np.array_equal(block.cell_data["domain_size"], grid.domain_sizes[block.cell_data["domain"] - 1])
    centres = block.points[block.cells].mean(axis=1)[:, :d]
    frac = np.linalg.solve(cell_matrix(box), (centres - box.origin).T).T
    assert np.all((frac >= -1e-9) & (frac <= 1 + 1e-9))
    sides = np.ptp(block.points[block.cells][..., :d], axis=1)
    assert np.allclose(sides, grid.cell_size)


def test_time_axis_is_strain_then_time_then_index():
    def stamps(strains, times):
        return [Stamp(k, k, t, s) for k, (s, t) in enumerate(zip(strains, times))]

    assert choose_time(stamps([0.0, 0.1], [5.0, 6.0]))[0] == "strain"
    assert choose_time(stamps([np.nan, 0.1], [5.0, 6.0]))[0] == "time"
    assert choose_time(stamps([0.2, 0.1], [5.0, 6.0]))[0] == "time"  # strain not increasing
    name, values = choose_time(stamps([np.nan, np.nan], [np.nan, 1.0]))
    assert name == "frame" and values.tolist() == [0.0, 1.0]
