"""The edges metric and the network against hand-counted small cases."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cfntool import Box, Contacts, ContactState, Frame, FrameError
from cfntool.analysis import FrameOptions, MetricRun, analyze_frame
from cfntool.network import degrees, to_graph
from cfntool_plugins.edges import Edges

NS, SL, FL = ContactState.NONSLIDING, ContactState.SLIDING, ContactState.FRICTIONLESS


def star_frame():
    """Particle 0 touches 1, 2 (non-sliding) and 3 (sliding); 3-4 frictionless; 5 is isolated."""
    contacts = Contacts([[0, 1], [0, 2], [0, 3], [3, 4]], [NS, NS, SL, FL])
    return Frame(np.arange(12.0).reshape(6, 2), np.ones(6), Box([50.0, 50.0]), contacts=contacts)


def test_hand_counted_layers():
    frame = star_frame()
    edges = Edges(kmax=4)
    ns = edges.compute(frame, "nonsliding")
    assert ns["degree_distribution"].tolist() == [3 / 6, 2 / 6, 1 / 6, 0, 0]
    assert ns["mean_coordination"] == pytest.approx(4 / 6)  # 2 edges * 2 ends / 6 particles
    assert ns["network_fraction"] == pytest.approx(3 / 6)
    assert ns["sliding_fraction"] == pytest.approx(1 / 3)
    fr = edges.compute(frame, "frictional")
    assert fr["degree_distribution"].tolist() == [2 / 6, 3 / 6, 0, 1 / 6, 0]
    al = edges.compute(frame, "all")
    assert al["network_fraction"] == pytest.approx(5 / 6)
    assert degrees(frame, "all").tolist() == [3, 1, 1, 2, 1, 0]


def test_overflow_bin_and_no_frictional_contacts():
    contacts = Contacts([[0, k] for k in range(1, 6)], [FL] * 5)
    frame = Frame(np.zeros((6, 2)) + np.arange(6)[:, None], np.ones(6), Box([50.0, 50.0]), contacts=contacts)
    out = Edges(kmax=3).compute(frame, "all")
    assert out["degree_distribution"].tolist() == [0, 5 / 6, 0, 1 / 6]  # k = 5 lands in the k >= 3 bin
    assert np.isnan(out["sliding_fraction"])


def test_graph_keeps_isolated_particles_and_ids():
    frame = star_frame()
    g = to_graph(frame, "frictional")
    assert g.vcount() == 6 and g.ecount() == 3 and g.degree() == [3, 1, 1, 1, 0, 0]
    assert g.vs["id"] == list(range(6))


@settings(max_examples=50, deadline=None)
@given(st.integers(2, 30), st.integers(0, 2**31))
def test_degree_distribution_is_relabelling_invariant(n, seed):
    rng = np.random.default_rng(seed)
    pairs = np.array(sorted({tuple(sorted(p)) for p in rng.integers(0, n, (3 * n, 2)) if p[0] != p[1]}))
    pairs = pairs.reshape(-1, 2)
    state = rng.choice([NS, SL], len(pairs))
    box = Box([100.0, 100.0])
    frame = Frame(rng.random((n, 2)) * 100, np.ones(n), box, contacts=Contacts(pairs, state))
    perm = rng.permutation(n)
    inverse = np.argsort(perm)
    new_pairs = np.sort(inverse[pairs], axis=1) if len(pairs) else pairs
    order = np.lexsort((new_pairs[:, 1], new_pairs[:, 0])) if len(pairs) else []
    relabelled = Frame(frame.positions[perm], np.ones(n), box, contacts=Contacts(new_pairs[order], state[order]))
    for layer in ("nonsliding", "sliding", "frictional"):
        a, b = Edges().compute(frame, layer), Edges().compute(relabelled, layer)
        assert np.allclose(a["degree_distribution"], b["degree_distribution"])
        assert a["mean_coordination"] == pytest.approx(b["mean_coordination"])


def test_frames_without_contacts_need_a_tolerance():
    frame = Frame([[0.0, 0.0], [2.05, 0.0], [10.0, 10.0]], np.ones(3), Box([30.0, 30.0]), source="x.dump, frame 2")
    run = MetricRun("edges", Edges(), ("all",))
    with pytest.raises(FrameError, match="x.dump, frame 2: metric 'edges' needs contacts.*--contact-tol"):
        analyze_frame(frame, 0, [run], FrameOptions())
    result = analyze_frame(frame, 0, [run], FrameOptions(contact_tol=0.05))
    assert result.values[("edges", "all")]["mean_coordination"] == pytest.approx(2 / 3)
