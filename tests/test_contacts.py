"""Contacts from geometry against brute force over all periodic / Lees-Edwards images."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cfntool import Box, ContactState
from cfntool.contacts import classify_sliding, find_contacts


def brute_force(positions, radii, box, tol):
    """Every pair against every lattice image in a generous range: the definition, no shortcuts.

    Positions lie within 2 box lengths of each other and tilts within 2 Lx, so |k| <= 3 along
    y/z and |k| <= 10 along x reach every image that can be within the cut-off.
    """
    h = box.matrix
    ranges = [range(-10, 11) if a == 0 else range(-3, 4) if box.periodic[a] else [0] for a in range(box.dimension)]
    ranges[0] = ranges[0] if box.periodic[0] else [0]
    shifts = np.array([h @ np.array(k, dtype=float) for k in itertools.product(*ranges)])
    pairs = set()
    n = len(positions)
    for i in range(n):
        for j in range(i + 1, n):
            best = np.linalg.norm(positions[j] - positions[i] + shifts, axis=1).min()
            if best <= (radii[i] + radii[j]) * (1 + tol):
                pairs.add((i, j))
    return pairs


@st.composite
def scenes(draw, dim=2):
    n = draw(st.integers(0, 40))
    lengths = [draw(st.floats(8.0, 15.0)) for _ in range(dim)]
    periodic = [draw(st.booleans()) for _ in range(dim)]
    tilt = None
    if dim == 2 and periodic[1] and periodic[0]:
        tilt = [draw(st.floats(-lengths[0], 2 * lengths[0]))]
    if dim == 3 and all(periodic):
        tilt = [draw(st.floats(-lengths[0] / 2, lengths[0] / 2)), 0.0, 0.0]
    origin = [draw(st.floats(-5, 5)) for _ in range(dim)]
    box = Box(lengths, origin=origin, periodic=periodic, tilt=tilt)
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    # positions anywhere, also outside the primary cell: wrapping is part of the contract
    positions = np.asarray(origin) + rng.uniform(-0.5, 1.5, (n, dim)) * np.asarray(lengths)
    radii = rng.choice([1.0, 1.4], n) * draw(st.floats(0.5, 1.4))
    tol = draw(st.sampled_from([0.0, 0.05, 0.2]))
    return positions, radii, box, tol


@settings(max_examples=150, deadline=None)
@given(scenes(dim=2))
def test_2d_matches_brute_force(scene):
    positions, radii, box, tol = scene
    if len(positions) and 2 * 2 * radii.max() * (1 + tol) >= box.min_periodic_length():
        return  # the documented limit: cut-off below half the shortest periodic length
    pairs = find_contacts(positions, radii, box, tol)
    assert {tuple(p) for p in pairs.tolist()} == brute_force(positions, radii, box, tol)
    assert np.all(pairs[:, 0] < pairs[:, 1])


@settings(max_examples=60, deadline=None)
@given(scenes(dim=3))
def test_3d_matches_brute_force(scene):
    positions, radii, box, tol = scene
    if len(positions) and 2 * 2 * radii.max() * (1 + tol) >= box.min_periodic_length():
        return
    pairs = find_contacts(positions, radii, box, tol)
    assert {tuple(p) for p in pairs.tolist()} == brute_force(positions, radii, box, tol)


def test_pair_across_sheared_boundary_only_through_offset():
    """Two discs touch only through the Lees-Edwards image: the plain periodic image is far."""
    box = Box.lees_edwards([20.0, 20.0], shear_offset=7.0)
    # the image of disc 0 across the top face sits at (2, 19.5) - (7, 20) = (-5, -0.5) == (15, -0.5)
    positions = np.array([[2.0, 19.5], [15.0, 0.5]])
    radii = np.array([1.0, 1.0])
    assert find_contacts(positions, radii, box).tolist() == [[0, 1]]
    box_plain = Box([20.0, 20.0])
    assert find_contacts(positions, radii, box_plain).tolist() == []


def test_offset_equivalent_modulo_lx():
    rng = np.random.default_rng(3)
    positions = rng.random((200, 2)) * 30
    radii = np.ones(200)
    a = find_contacts(positions, radii, Box.lees_edwards([30.0, 30.0], 4.0), 0.1)
    b = find_contacts(positions, radii, Box.lees_edwards([30.0, 30.0], 34.0), 0.1)
    assert np.array_equal(a, b)


def test_box_too_small_is_an_error():
    with pytest.raises(ValueError, match="half the shortest periodic box length"):
        find_contacts(np.zeros((2, 2)) + [[0, 0], [1, 1]], np.full(2, 2.0), Box([6.0, 6.0]))


def test_memory_is_linear_in_n():
    """Ghosts are a surface layer: 4x the particles at fixed density costs ~4x memory, not 16x."""
    import tracemalloc

    def peak(n):
        rng = np.random.default_rng(0)
        side = np.sqrt(n * np.pi / 0.5)
        positions = rng.random((n, 2)) * side
        tracemalloc.start()
        find_contacts(positions, np.ones(n), Box.lees_edwards([side, side], side / 3), 0.0)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top

    assert peak(40000) < 6.0 * peak(10000)


@pytest.mark.parametrize(
    "fn, ft, expected",
    [
        (1.0, [1.0, 0.0], ContactState.SLIDING),  # exactly at the limit
        (1.0, [0.99999, 0.0], ContactState.SLIDING),  # within rtol = 1e-5 (printed %g)
        (1.0, [0.9998, 0.0], ContactState.NONSLIDING),
        (2.0, [0.0, 1.5], ContactState.NONSLIDING),
        (-2.0, [0.0, 2.0], ContactState.SLIDING),  # magnitude of Fn
    ],
)
def test_classify_sliding(fn, ft, expected):
    state = classify_sliding(np.array([fn]), np.array([ft]), mu=1.0, rtol=1e-5)
    assert state.tolist() == [expected]


def test_classify_sliding_rejects_bad_parameters():
    with pytest.raises(ValueError, match="mu"):
        classify_sliding(np.ones(1), np.ones((1, 2)), mu=-1, rtol=0)
    with pytest.raises(ValueError, match="rtol"):
        classify_sliding(np.ones(1), np.ones((1, 2)), mu=1, rtol=1.5)
