"""The data model: Box images and wrapping, validation errors that say what and where."""

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cfntool import Box, Contacts, ContactState, Frame, FrameError


def test_minimum_image_lees_edwards_by_hand():
    box = Box.lees_edwards([10.0, 10.0], 3.0)
    # crossing +y carries the +3 x offset: (1, 9.5) is (-2, -0.5) from the image
    assert np.allclose(box.minimum_image(np.array([1.0, 9.5])), [-2.0, -0.5])
    assert np.allclose(box.minimum_image(np.array([9.0, 0.0])), [-1.0, 0.0])


def test_wrap_returns_image_shifts():
    box = Box.lees_edwards([10.0, 10.0], 3.0)
    raw = np.array([[1.0, 10.5], [-1.0, -0.5], [25.0, 3.0]])
    wrapped, shifts = box.wrap(raw)
    assert np.all((wrapped >= 0) & (wrapped < 10))
    assert np.allclose(wrapped + shifts @ box.matrix.T, raw)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-30, 30), st.floats(-30, 30), st.floats(-20, 20), st.integers(-3, 3), st.integers(-3, 3),
)
def test_minimum_image_is_invariant_under_lattice_shifts(dx, dy, offset, ka, kb):
    box = Box.lees_edwards([12.0, 9.0], offset)
    d = np.array([dx, dy])
    shifted = d + ka * box.matrix[:, 0] + kb * box.matrix[:, 1]
    a, b = box.minimum_image(d), box.minimum_image(shifted)
    assert np.allclose(a, b, atol=1e-9) or np.isclose(abs(a[0]), 6.0) or np.isclose(abs(a[1]), 4.5)
    assert abs(a[1]) <= 4.5 + 1e-12 and abs(a[0]) <= 6.0 + 1e-12


def test_box_validation():
    with pytest.raises(FrameError, match="lengths must be finite and > 0"):
        Box([1.0, 0.0])
    with pytest.raises(FrameError, match="shape"):
        Box([1.0])
    with pytest.raises(FrameError, match="needs a periodic axis y"):
        Box([1.0, 1.0], periodic=[True, False], tilt=[0.3])


def test_box_equality_hash_pickle():
    a = Box([3.0, 4.0, 5.0], origin=[1, 2, 3], periodic=[True, True, False], tilt=[0.5, 0, 0])
    b = pickle.loads(pickle.dumps(a))
    assert a == b and hash(a) == hash(b)
    assert Box.from_dict(a.to_dict()) == a
    assert a.volume == 60.0


def frame(**kw):
    base = dict(positions=np.zeros((3, 2)) + [[0, 0], [1, 1], [2, 2]], radii=np.ones(3), box=Box([10.0, 10.0]))
    base.update(kw)
    return Frame(**base)


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(positions=np.zeros((3, 3))), r"'positions' has shape \(3, 3\); expected \(n, 2\)"),
        (dict(positions=np.array([[0, 0], [np.nan, 1], [2, 2]])), "'positions' has 1 non-finite value.*row 1"),
        (dict(radii=np.array([1.0, -1.0, 1.0])), "radius of particle 1 is -1.0"),
        (dict(radii=np.ones(4)), r"'radii' has shape \(4,\)"),
        (dict(ids=np.array([5, 7, 5])), "ids must be unique; 1 id.*5"),
        (dict(contacts=Contacts([[0, 3]])), "contact 0 refers to particle index 3; the frame has 3 particles"),
        (dict(velocities=np.zeros((2, 2))), "'velocities' has shape"),
    ],
)
def test_frame_validation_messages(kw, message):
    with pytest.raises(FrameError, match=message):
        frame(source="run.h5md, frame 4", **kw)
    with pytest.raises(FrameError, match="^run.h5md, frame 4: "):
        frame(source="run.h5md, frame 4", **kw)


@pytest.mark.parametrize(
    "args, message",
    [
        (([[1, 0]],), r"contact 0 is \(1, 0\); pairs must have i < j"),
        (([[0, 1], [0, 1]],), r"contact pair \[0, 1\] appears more than once"),
        (([[0, 1]], [7]), "contact 0 has state 7"),
        (([[0, 1]], [2], [1.0], None), "need both normal and tangential"),
        (([[0, 1]], [2], [np.inf], [[0.0, 0.0]]), "normal_force"),
    ],
)
def test_contacts_validation_messages(args, message):
    with pytest.raises(FrameError, match=message):
        Contacts(*args)


def test_layers_select_states():
    c = Contacts([[0, 1], [1, 2], [0, 2]], [ContactState.NONSLIDING, ContactState.SLIDING, ContactState.FRICTIONLESS])
    assert c.layer_pairs("nonsliding").tolist() == [[0, 1]]
    assert c.layer_pairs("sliding").tolist() == [[1, 2]]
    assert c.layer_pairs("frictional").tolist() == [[0, 1], [1, 2]]
    assert len(c.layer_pairs("all")) == 3
    with pytest.raises(ValueError, match="unknown layer 'static'; known layers: nonsliding, sliding"):
        c.mask("static")


def test_reduced_box_has_the_same_images():
    box = Box.lees_edwards([10.0, 8.0], 27.0)
    red = box.reduced()
    assert red.shear_offset == -3.0 and red.lengths.tolist() == [10.0, 8.0]
    d = np.array([[3.0, 7.5], [-9.0, 2.0], [4.4, -7.9]])
    assert np.allclose(box.minimum_image(d), red.minimum_image(d))
    assert Box([5.0, 5.0]).reduced() == Box([5.0, 5.0])
