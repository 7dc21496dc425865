"""Void domains: invariants (hypothesis) and agreement with a brute-force geometric reference."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_voids import frame_from_mask

from cfntool import Box, Contacts, ContactState, Frame
from cfntool_plugins.voids import void_grid


def reference_partition(empty: np.ndarray, box: Box, full: bool) -> np.ndarray:
    """For every cell, the smallest flat index in its void domain (-1 when occupied), from the
    geometric definition: cells a, b are neighbours when closed cell a meets closed cell b
    translated by some lattice vector (T = 0 included), sharing a (d-1)-face of positive measure
    (face connectivity) or any point (full connectivity). Brute force over all pairs and images."""
    shape = empty.shape
    h = box.lengths / np.asarray(shape)
    cells = np.argwhere(empty)
    lo = cells * h
    steps = [range(-5, 6) if p else range(1) for p in box.periodic]
    graph = nx.Graph()
    graph.add_nodes_from(range(len(cells)))
    eps = 1e-7 * h.min()
    for m in itertools.product(*steps):
        t = box.matrix @ np.asarray(m, dtype=float)
        if np.any(np.abs(t) > box.lengths + h):  # the translated grid cannot meet the grid
            continue
        a_lo, b_lo = lo[:, None, :], lo[None, :, :] + t
        extent = np.minimum(a_lo, b_lo) + h - np.maximum(a_lo, b_lo)  # (A, B, d) overlap lengths
        meet = np.all(extent > -eps, axis=2)
        touch = np.sum(np.abs(extent) <= eps, axis=2)
        adjacent = meet if full else meet & (touch == 1)
        graph.add_edges_from(zip(*np.nonzero(adjacent)))
    out = np.full(shape, -1)
    flat = np.ravel_multi_index(tuple(cells.T), shape)
    for component in nx.connected_components(graph):
        members = sorted(component)
        out.ravel()[flat[members]] = flat[members].min()
    return out


def partition_of(labels: np.ndarray) -> np.ndarray:
    """Same representation from our labels: smallest flat index per label, -1 for label 0."""
    flat = labels.ravel()
    out = np.full(flat.shape, -1)
    for lab in np.unique(flat[flat > 0]):
        members = np.flatnonzero(flat == lab)
        out[members] = members.min()
    return out.reshape(labels.shape)


@st.composite
def random_grids(draw):
    d = draw(st.sampled_from([2, 3]))
    shape = tuple(draw(st.integers(1, 6 if d == 2 else 4)) for _ in range(d))
    periodic = tuple(draw(st.booleans()) for _ in range(d))
    lengths = tuple(n * draw(st.sampled_from([1.0, 1.5, 0.75])) for n in shape)
    tilt_axes = (1,) if d == 2 else (1, 2, 2)
    tilt = [
        draw(st.sampled_from([0.0, 0.5, -1.0, 1.25, 2.0, -2.75, 7.3])) * (lengths[0] if k < 2 else lengths[1]) / 4
        if periodic[axis] else 0.0
        for k, axis in enumerate(tilt_axes)
    ]
    seed = draw(st.integers(0, 2**31))
    fill = draw(st.sampled_from([0.2, 0.45, 0.6]))
    occupied = np.random.default_rng(seed).random(shape) < fill
    full = draw(st.booleans())
    return occupied, Box(lengths, periodic=periodic, tilt=tilt), full


@settings(max_examples=150, deadline=None)
@given(random_grids())
def test_domains_match_brute_force_geometry(case):
    occupied, box, full = case
    frame = frame_from_mask(occupied, box.lengths, box.periodic, box.tilt)
    conn = {2: (4, 8), 3: (6, 26)}[box.dimension][int(full)]
    grid = void_grid(frame, "nonsliding", cells=occupied.shape, connectivity=conn)
    np.testing.assert_array_equal(grid.occupied, occupied)
    np.testing.assert_array_equal(partition_of(grid.labels), reference_partition(~occupied, box, full))


def random_network(seed: int, d: int, sheared: bool) -> tuple[Frame, tuple[int, ...]]:
    """Random discs/spheres with random non-sliding and sliding contacts in a periodic box of
    whole cells of side 1.5, centres kept 5% of a cell away from cell edges."""
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(3, 9 if d == 2 else 6, d))
    h = 1.5
    n = int(rng.integers(2, 3 * np.prod(shape)))
    positions = (rng.integers(0, shape, (n, d)) + rng.uniform(0.05, 0.95, (n, d))) * h
    radii = rng.uniform(0.2, 1.3, n)
    pairs = np.unique(np.sort(rng.integers(0, n, (n, 2)), axis=1), axis=0)
    pairs = pairs[pairs[:, 0] < pairs[:, 1]]
    state = rng.choice([ContactState.NONSLIDING, ContactState.SLIDING], len(pairs)).astype(np.int8)
    lengths = np.asarray(shape) * h
    tilt = None
    if sheared:
        tilt = [rng.uniform(-1, 1) * lengths[0]] + ([0.0, 0.0] if d == 3 else [])
    box = Box(lengths, tilt=tilt)
    return Frame(positions, radii, box, contacts=Contacts(pairs, state, dimension=d)), shape


def counts(frame: Frame, shape, rule: str, conn: int | None) -> tuple:
    grid = void_grid(frame, "nonsliding", cells=shape, rule=rule, connectivity=conn)
    return int(grid.occupied.sum()), grid.n_domains, tuple(sorted(grid.domain_sizes.tolist()))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    d=st.sampled_from([2, 3]),
    sheared=st.booleans(),
    rule=st.sampled_from(["center", "overlap"]),
    full=st.booleans(),
    data=st.data(),
)
def test_counts_invariant_under_translation_by_whole_cells(seed, d, sheared, rule, full, data):
    """Shifting every particle by whole cells along a periodic axis (only x in a sheared box,
    where a y shift moves the grid relative to the offset) changes no count."""
    frame, shape = random_network(seed, d, sheared)
    axis = 0 if sheared else data.draw(st.integers(0, d - 1))
    k = data.draw(st.integers(-2 * shape[axis], 2 * shape[axis]))
    shift = np.zeros(d)
    shift[axis] = k * frame.box.lengths[axis] / shape[axis]
    moved = Frame(frame.positions + shift, frame.radii, frame.box, contacts=frame.contacts)
    conn = {2: (4, 8), 3: (6, 26)}[d][int(full)]
    assert counts(moved, shape, rule, conn) == counts(frame, shape, rule, conn)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), d=st.sampled_from([2, 3]), sheared=st.booleans(),
       rule=st.sampled_from(["center", "overlap"]))
def test_grid_invariant_under_particle_relabelling(seed, d, sheared, rule):
    frame, shape = random_network(seed, d, sheared)
    perm = np.random.default_rng(seed + 1).permutation(frame.n)
    new_index = np.empty(frame.n, np.int64)
    new_index[perm] = np.arange(frame.n)  # particle perm[i] becomes particle i
    pairs = np.sort(new_index[frame.contacts.pairs], axis=1)
    relabelled = Frame(frame.positions[perm], frame.radii[perm], frame.box, ids=frame.ids[perm],
                       contacts=Contacts(pairs, frame.contacts.state, dimension=d))
    a = void_grid(frame, "nonsliding", cells=shape, rule=rule)
    b = void_grid(relabelled, "nonsliding", cells=shape, rule=rule)
    np.testing.assert_array_equal(a.counts, b.counts)
    np.testing.assert_array_equal(a.labels, b.labels)
