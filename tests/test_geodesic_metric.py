"""The ``geodesic`` metric through Frames, the plugin registry and the analysis pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from cfntool import Contacts, ContactState, Frame
from cfntool.frame import Box
from cfntool_plugins.geodesic import Geodesic, geodesic_exact


def ring_frame() -> Frame:
    """Six particles on a ring whose bonds alternate between layers, plus a separate grid of nine."""
    pos = np.array([[np.cos(t), np.sin(t)] for t in np.linspace(0, 2 * np.pi, 6, endpoint=False)]) * 10 + 20
    grid = np.array([[c, r] for r in range(3) for c in range(3)], float) * 2.0 + 40
    ring = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (0, 5)]
    grid_edges = [(0, 1), (1, 2), (3, 4), (4, 5), (6, 7), (7, 8), (0, 3), (3, 6), (1, 4), (4, 7), (2, 5), (5, 8)]
    pairs = ring + [(i + 6, j + 6) for i, j in grid_edges]
    state = [ContactState.SLIDING] * 6 + [ContactState.NONSLIDING] * 12
    contacts = Contacts(pairs, state, np.ones(18), np.zeros((18, 2)))
    return Frame(np.vstack([pos, grid]), np.ones(15), Box([80.0, 80.0]), contacts=contacts, step=3)


def test_layers_of_a_frame() -> None:
    frame = ring_frame()
    m = Geodesic()
    non = m.compute(frame, "nonsliding")  # the grid alone, N = 15 particles
    assert non["total"] == 35 and non["n_kept"] == 9
    assert non["index"] == pytest.approx(100 * 35 / 15**2)
    assert non["counts"].tolist() == [0] * 6 + [3, 4, 3, 4, 6, 4, 3, 5, 3]
    sliding = m.compute(frame, "sliding")  # the 6-ring
    assert sliding["total"] == 18 and sliding["counts"].tolist() == [3] * 6 + [0] * 9
    both = m.compute(frame, "frictional")
    assert both["total"] == 35 + 18
    assert set(non) == {"index", "total", "n_kept", "counts"}


def test_variants_and_options() -> None:
    frame = ring_frame()
    inv = Geodesic(variant="invariant").compute(frame, "frictional")
    assert inv["total"] == 12 + 10
    assert inv["counts"].sum() == pytest.approx(22)
    # components of at most `samples` nodes are done exactly
    s = Geodesic(variant="sampled", of="invariant", samples=9).compute(frame, "frictional")
    assert s["total"] == pytest.approx(22) and s["index_stderr"] == 0.0
    with pytest.raises(ValueError, match="variant must be one of"):
        Geodesic(variant="bogus")
    with pytest.raises(ValueError, match="of must be one of"):
        Geodesic(variant="sampled", of="sampled")


def test_sampled_estimate_has_an_error_bar() -> None:
    rng = np.random.default_rng(5)
    n = 300
    pts = rng.random((n, 2)) * 30
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    pairs = np.argwhere(np.triu(d < 2.2, 1))
    frame = Frame(pts, np.full(n, 0.5), Box([30.0, 30.0], periodic=False),
                  contacts=Contacts(pairs, np.full(len(pairs), ContactState.NONSLIDING, np.int8)))
    exact = geodesic_exact(pairs, n)
    out = Geodesic(variant="sampled", samples=40).compute(frame, "nonsliding")
    assert out["index_stderr"] > 0
    assert abs(out["index"] - exact.index) < 5 * out["index_stderr"]
    assert out["counts"].shape == (n,)


def test_registered_and_reduced_by_the_analysis_pipeline() -> None:
    from cfntool.analysis import analyze, plan
    from cfntool.plugins import get_host
    from cfntool.synthetic import sheared_trajectory

    registry = get_host().registry
    assert registry.metrics["geodesic"] is Geodesic
    traj = sheared_trajectory(n=120, frames=4, seed=2)
    runs = plan(registry, ["geodesic"], ["nonsliding", "sliding"], {"geodesic": {"variant": "chemnetworks"}})
    summary = analyze(traj, runs).summary()
    for layer in ("nonsliding", "sliding"):
        q = summary["metrics"]["geodesic"][layer]
        assert set(q) == {"index", "total", "n_kept"}  # counts is a per-particle field, not summarised
        frames = [geodesic_exact(f.contacts.layer_pairs(layer), f.n).index for f in traj]
        assert q["index"]["mean"] == pytest.approx(np.mean(frames))
        assert q["index"]["n"] == 4 and np.isfinite(q["index"]["stderr"])
    assert summary["units"]["geodesic"]["index"].startswith("percent")


def test_cfntool_analyze_reports_the_index_per_layer(tmp_path) -> None:
    """`cfntool analyze TRAJ --metric geodesic --layer nonsliding,sliding` (the issue's acceptance)."""
    import json
    import subprocess
    import sys

    from cfntool.plugins import get_host
    from cfntool.synthetic import sheared_trajectory

    writers = get_host().registry.writers
    traj = sheared_trajectory(n=100, frames=3, seed=4)
    path = tmp_path / "run.h5md"
    writers["h5md"].write(iter(traj), str(path), metadata=traj.metadata, n_frames=len(traj))
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", "from cfntool.cli import main; main()", "analyze", str(path), "--metric", "geodesic",
           "--layer", "nonsliding,sliding", "--out", str(out), "--quiet"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    for layer in ("nonsliding", "sliding"):
        q = summary["metrics"]["geodesic"][layer]["index"]
        expected = [geodesic_exact(f.contacts.layer_pairs(layer), f.n).index for f in traj]
        assert q["mean"] == pytest.approx(np.mean(expected)) and q["n"] == 3 and "stderr" in q
