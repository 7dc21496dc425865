"""Geodesic index: oracles, and the fast kernels against literal reference implementations.

The references below are written from the definition in issue 4, not from the fast code:
Floyd-Warshall with node order 0..N-1 and a strict '>' update, path reconstruction through
the recorded intermediate node, then removal of every path that is a contiguous sub-chain (in
either direction) of another chosen path, then per-node counts.
"""

from __future__ import annotations

import json
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cfntool_plugins.geodesic import geodesic_exact, geodesic_sampled, kept_paths

# The oracles of issue 4 (ChemNetworks 2.2 + isolated-geodesics removal), as in
# shared/validation/geodesic_small.json, which test_oracle_file_agrees compares when present.
ORACLES = {
    "path4": {"n": 4, "edges": [[0, 1], [1, 2], [2, 3]], "total": 4, "eta": 25.0, "counts": [1, 1, 1, 1],
              "kept_paths": [[0, 1, 2, 3]]},
    "ring6": {"n": 6, "edges": [[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [0, 5]], "total": 18, "eta": 50.0,
              "counts": [3] * 6, "kept_paths": [[0, 1, 2, 3], [0, 5, 4], [1, 2, 3, 4], [2, 1, 0, 5], [3, 4, 5]]},
    "grid3x3_rowmajor": {
        "n": 9,
        "edges": [[0, 1], [1, 2], [3, 4], [4, 5], [6, 7], [7, 8], [0, 3], [3, 6], [1, 4], [4, 7], [2, 5], [5, 8]],
        "total": 35, "eta": 43.20987654320988, "counts": [3, 4, 3, 4, 6, 4, 3, 5, 3],
        "kept_paths": [[0, 1, 4, 7], [0, 1, 2, 5, 8], [2, 1, 0, 3, 6], [2, 1, 4, 7], [3, 4, 7], [3, 4, 5, 8],
                       [5, 4, 3, 6], [5, 4, 7], [6, 7, 8]]},
}
# the in-repository copy (tests/fixtures/validation) first, then shared/validation next to the repository
ORACLE_FILES = [Path(__file__).resolve().parent / "fixtures" / "validation" / "geodesic_small.json"] + [
    root / "shared" / "validation" / "geodesic_small.json" for root in Path(__file__).resolve().parents[1:3]
]


# ---------------------------------------------------------------------------- references
def floyd_warshall(n: int, edges) -> tuple[list[list[float]], list[list[int]]]:
    """Distances and intermediate nodes of the literal triple loop (strict '>' update)."""
    inf = float("inf")
    dist = [[0.0 if i == j else inf for j in range(n)] for i in range(n)]
    via = [[-1] * n for _ in range(n)]
    for i, j in edges:
        if i != j:
            dist[i][j] = dist[j][i] = 1.0
    for k in range(n):
        dk = dist[k]
        for i in range(n):
            di, dik, vi = dist[i], dist[i][k], via[i]
            if dik == inf:
                continue
            for j in range(n):
                if di[j] > dik + dk[j]:
                    di[j] = dik + dk[j]
                    vi[j] = k
    return dist, via


def fw_path(via: list[list[int]], i: int, j: int) -> list[int]:
    k = via[i][j]
    return [i, j] if k < 0 else fw_path(via, i, k)[:-1] + fw_path(via, k, j)


def chosen_paths(n: int, edges) -> dict[tuple[int, int], list[int]]:
    dist, via = floyd_warshall(n, edges)
    return {(i, j): fw_path(via, i, j) for i in range(n) for j in range(i + 1, n) if dist[i][j] < float("inf")}


def reference_chemnetworks(n: int, edges) -> tuple[int, list[int], set[tuple[int, ...]]]:
    """(total, counts, kept paths) by literal sub-chain removal over all chosen paths."""
    paths = chosen_paths(n, edges)
    sub_chains = set()
    for p in paths.values():
        for a in range(len(p)):
            for b in range(a + 2, len(p) + 1):
                if b - a < len(p):
                    sub_chains.add(tuple(p[a:b]))
                    sub_chains.add(tuple(p[a:b][::-1]))
    kept = {tuple(p) for p in paths.values() if tuple(p) not in sub_chains}
    counts = [0] * n
    for p in kept:
        for a in p:
            counts[a] += 1
    return sum(len(p) for p in kept), counts, kept


def reference_invariant(n: int, edges) -> tuple[int, np.ndarray, int]:
    """(total, counts, n_kept): pairs no geodesic of which extends; counts by enumerating geodesics."""
    dist, _ = floyd_warshall(n, edges)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from((i, j) for i, j in edges if i != j)
    total, kept, counts = 0, 0, np.zeros(n)
    for u in range(n):
        for v in range(u + 1, n):
            d = dist[u][v]
            if d == float("inf"):
                continue
            extends = any(dist[u][w] == d + 1 for w in g[v]) or any(dist[v][w] == d + 1 for w in g[u])
            if extends:
                continue
            kept += 1
            total += int(d) + 1
            geodesics = list(nx.all_shortest_paths(g, u, v))
            for p in geodesics:
                counts[p] += 1.0 / len(geodesics)
    return total, counts, kept


# ---------------------------------------------------------------------------- graphs
def _tree(rng, n):
    return [(int(rng.integers(0, k)), k) for k in range(1, n)]


def _cycle(rng, n):
    return [(k, (k + 1) % n) for k in range(n)] if n >= 3 else _tree(rng, n)


def _grid(rng, n):
    w = max(1, int(np.sqrt(n)))
    h = n // w
    return [(r * w + c, r * w + c + 1) for r in range(h) for c in range(w - 1)] + [
        (r * w + c, (r + 1) * w + c) for r in range(h - 1) for c in range(w)
    ]


def _random(rng, n):
    p = rng.uniform(0.02, 0.3)
    iu = np.triu_indices(n, 1)
    keep = rng.random(iu[0].size) < p
    return list(zip(iu[0][keep].tolist(), iu[1][keep].tolist()))


def _geometric(rng, n):
    pts = rng.random((n, 2))
    radius = rng.uniform(0.8, 1.6) / np.sqrt(n)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    i, j = np.nonzero(np.triu(d < radius, 1))
    return list(zip(i.tolist(), j.tolist()))


MAKERS = {"tree": _tree, "cycle": _cycle, "grid": _grid, "random": _random, "geometric": _geometric}


@st.composite
def graphs(draw, max_n: int = 60):
    """(n, edges): a union of up to three trees, cycles, grids, random or geometric graphs plus
    up to three isolated nodes, randomly relabelled or not. Sizes come from the drawn seed, so
    they spread evenly over 1..max_n (hypothesis alone favours tiny graphs)."""
    seed = draw(st.integers(0, 2**32 - 1))
    kinds = draw(st.lists(st.sampled_from(sorted(MAKERS)), min_size=1, max_size=3))
    isolated = draw(st.integers(0, 3))
    relabel = draw(st.booleans())
    rng = np.random.default_rng(seed)
    n_total = int(rng.integers(1, max_n + 1))
    cuts = np.sort(rng.integers(1, max(n_total - isolated, 1) + 1, size=len(kinds) - 1))
    sizes = np.diff(np.concatenate([[0], cuts, [max(n_total - isolated, 1)]]))
    edges, n = [], 0
    for kind, size in zip(kinds, sizes):
        if size >= 1:
            edges += [(a + n, b + n) for a, b in MAKERS[kind](rng, int(size))]
            n += int(size)
    n += isolated
    perm = rng.permutation(n) if relabel else np.arange(n)
    return n, [(int(perm[a]), int(perm[b])) for a, b in edges]


def _kept_as_pairs(kept_paths) -> list[list[int]]:
    return sorted(sorted((p[0], p[-1])) for p in kept_paths)


# ---------------------------------------------------------------------------- tests
@pytest.mark.parametrize("name", ["path4", "ring6", "grid3x3_rowmajor"])
@pytest.mark.parametrize("low_memory", [False, True])
def test_oracles(name: str, low_memory: bool) -> None:
    g = ORACLES[name]
    r = geodesic_exact(np.array(g["edges"]), g["n"], low_memory=low_memory, max_pairs=1000)
    assert r.total == g["total"]
    assert r.counts.tolist() == g["counts"]
    assert r.n_kept == len(g["kept_paths"])
    assert r.index == pytest.approx(g["eta"], rel=1e-12)
    if not low_memory:
        assert r.kept_pairs.tolist() == _kept_as_pairs(g["kept_paths"])
        assert kept_paths(np.array(g["edges"]), g["n"]) == sorted(g["kept_paths"])
    # the literal reference reproduces the kept paths themselves
    total, counts, kept = reference_chemnetworks(g["n"], g["edges"])
    assert (total, counts) == (g["total"], g["counts"])
    assert {tuple(p) for p in kept} == {tuple(p) for p in g["kept_paths"]}


def test_oracle_file_agrees() -> None:
    found = [p for p in ORACLE_FILES if p.exists()]
    assert found, "tests/fixtures/validation/geodesic_small.json is missing"
    assert json.loads(found[0].read_text())["graphs"] == ORACLES


def test_empty_and_tiny_graphs() -> None:
    r = geodesic_exact(np.zeros((0, 2)), 0)
    assert r.total == 0 and np.isnan(r.index)
    r = geodesic_exact(np.zeros((0, 2)), 5)
    assert (r.total, r.n_kept, r.index) == (0, 0, 0.0)
    r = geodesic_exact(np.array([[0, 1]]), 3)
    assert (r.total, r.n_kept, r.counts.tolist()) == (2, 1, [1, 1, 0])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graphs(max_n=24))
def test_chosen_path_is_min_sum_of_powers(graph) -> None:
    """Floyd-Warshall's path (node order, strict '>') is the shortest path of least sum 2^v,
    and sub-chains of chosen paths are chosen paths."""
    n, edges = graph
    paths = chosen_paths(n, edges)
    g = nx.Graph(edges)
    for (i, j), p in paths.items():
        best = min(nx.all_shortest_paths(g, i, j), key=lambda q: sum(2**v for v in q))
        assert p == best
        assert sorted(p, reverse=True) == min(sorted(q, reverse=True) for q in nx.all_shortest_paths(g, i, j))
        for a in range(len(p)):
            for b in range(a + 1, len(p)):
                x, y = sorted((p[a], p[b]))
                q = paths[(x, y)]
                assert q == p[a : b + 1] or q == p[a : b + 1][::-1]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graphs(max_n=60))
def test_exact_matches_floyd_warshall_reference(graph) -> None:
    n, edges = graph
    total, counts, kept = reference_chemnetworks(n, edges)
    r = geodesic_exact(np.array(edges, dtype=np.int64).reshape(-1, 2), n, max_pairs=n * n)
    assert r.total == total
    assert r.counts.tolist() == counts
    assert r.kept_pairs.tolist() == _kept_as_pairs(kept)
    assert kept_paths(np.array(edges, dtype=np.int64).reshape(-1, 2), n) == sorted(
        p if p[0] < p[-1] else p[::-1] for p in map(list, kept))
    low = geodesic_exact(np.array(edges, dtype=np.int64).reshape(-1, 2), n, low_memory=True)
    assert (low.total, low.n_kept, low.counts.tolist()) == (total, len(kept), counts)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graphs(max_n=30))
def test_invariant_matches_reference(graph) -> None:
    n, edges = graph
    total, counts, kept = reference_invariant(n, edges)
    e = np.array(edges, dtype=np.int64).reshape(-1, 2)
    for low in (False, True):
        r = geodesic_exact(e, n, "invariant", low_memory=low)
        assert (r.total, r.n_kept) == (total, kept)
        np.testing.assert_allclose(r.counts, counts, rtol=1e-12, atol=1e-12)
        assert r.counts.sum() == pytest.approx(r.total, rel=1e-12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graphs(max_n=60), st.integers(0, 2**32 - 1))
def test_invariant_variant_ignores_labels(graph, seed) -> None:
    n, edges = graph
    e = np.array(edges, dtype=np.int64).reshape(-1, 2)
    perm = np.random.default_rng(seed).permutation(n)
    a = geodesic_exact(e, n, "invariant")
    b = geodesic_exact(perm[e] if e.size else e, n, "invariant")
    assert (a.total, a.n_kept) == (b.total, b.n_kept)
    np.testing.assert_allclose(b.counts[perm], a.counts, rtol=1e-12, atol=1e-12)
    # kept invariant pairs are kept chemnetworks pairs under any labelling
    c = geodesic_exact(perm[e] if e.size else e, n, "chemnetworks")
    assert a.total <= c.total and a.n_kept <= c.n_kept


@pytest.mark.parametrize("variant", ["chemnetworks", "invariant"])
def test_sampled_with_all_sources_is_exact(variant: str) -> None:
    rng = np.random.default_rng(3)
    n, edges = 80, _geometric(rng, 80) + _cycle(rng, 5)
    e = np.array(edges)
    exact = geodesic_exact(e, n, variant)
    r = geodesic_sampled(e, n, samples=10 * n, of=variant)
    assert r.n_sources == 0 and r.total_stderr == 0.0
    assert r.total == pytest.approx(exact.total, rel=1e-12)
    assert r.n_kept == pytest.approx(exact.n_kept, rel=1e-12)
    np.testing.assert_allclose(r.counts, exact.counts, rtol=1e-12, atol=1e-9)


@pytest.fixture(scope="module")
def cfn() -> tuple[int, np.ndarray]:
    """A small CFN: 400 bidisperse discs at area fraction 0.8 relaxed to no overlap; contacts are
    the 600 closest pairs (mean degree 3), found from geometry."""
    from cfntool.contacts import candidate_pairs, find_contacts, separations
    from cfntool.synthetic import disc_packing, relax

    pos, radii, box = disc_packing(400, 0.8, seed=3)
    pos = relax(pos, radii, box, iterations=1500, step=0.5)
    pairs = candidate_pairs(pos, box, 3.4)
    gaps = np.linalg.norm(separations(pos, pairs, box), axis=1) / radii[pairs].sum(axis=1) - 1
    tol = max(float(np.sort(gaps)[599]), 0.0)
    return 400, find_contacts(pos, radii, box, tol)


@pytest.mark.parametrize("variant", ["chemnetworks", "invariant"])
@pytest.mark.parametrize("pilot", [None, 0])
def test_sampled_is_unbiased(cfn, variant: str, pilot: int | None) -> None:
    """Mean over seeds lies within a few standard errors of the exact total; z-scores ~ N(0, 1)."""
    n, e = cfn
    exact = geodesic_exact(e, n, variant)
    runs = [geodesic_sampled(e, n, samples=40, of=variant, seed=s, pilot=pilot) for s in range(300)]
    est = np.array([r.total for r in runs])
    se = np.array([r.total_stderr for r in runs])
    assert abs(est.mean() - exact.total) < 4 * est.std(ddof=1) / np.sqrt(len(est))
    z = (est - exact.total) / se
    assert 0.8 < z.std() < 1.35
    assert np.mean(np.abs(z) > 2) < 0.12
    assert se.mean() == pytest.approx(est.std(), rel=0.25)
    counts = np.mean([r.counts for r in runs], axis=0)
    assert abs(counts.sum() - exact.counts.sum()) < 4 * est.std(ddof=1) / np.sqrt(len(est))
    kept = np.mean([r.n_kept for r in runs])
    assert kept == pytest.approx(exact.n_kept, rel=0.05)


@pytest.mark.parametrize("variant", ["chemnetworks", "invariant"])
def test_exact_routes_agree_on_a_cfn(cfn, variant: str) -> None:
    """Bit-matrix route (several 64-column blocks) against the route that rebuilds neighbour trees."""
    n, e = cfn
    a, b = geodesic_exact(e, n, variant), geodesic_exact(e, n, variant, low_memory=True)
    assert (a.total, a.n_kept) == (b.total, b.n_kept)
    np.testing.assert_allclose(a.counts, b.counts, rtol=1e-9)


def test_exact_matches_reference_beyond_one_block() -> None:
    """A 150-node graph (three 64-column blocks of the bit matrix) against the literal reference."""
    rng = np.random.default_rng(8)
    edges = _geometric(rng, 150) + _tree(rng, 150)[:40]
    total, counts, kept = reference_chemnetworks(150, edges)
    r = geodesic_exact(np.array(edges), 150, max_pairs=10**5)
    assert r.total == total and r.counts.tolist() == counts
    assert r.kept_pairs.tolist() == _kept_as_pairs(kept)


def test_weighted_sampling_beats_uniform(cfn) -> None:
    n, e = cfn
    exact = geodesic_exact(e, n).total
    spread = {pilot: np.std([geodesic_sampled(e, n, 40, seed=s, pilot=pilot).total for s in range(100)]) / exact
              for pilot in (None, 0)}
    assert spread[None] < 0.6 * spread[0]


def test_label_dependence_on_grid() -> None:
    """The ChemNetworks index of a 3x3 grid changes with the numbering; the invariant one does not."""
    rowmajor = np.array(_grid(None, 9))
    spiral = np.array([0, 1, 2, 7, 8, 3, 6, 5, 4])  # new label of row-major node k
    a = geodesic_exact(rowmajor, 9)
    b = geodesic_exact(spiral[rowmajor], 9)
    assert a.total == 35 and b.total != a.total
    assert geodesic_exact(spiral[rowmajor], 9, "invariant").total == geodesic_exact(rowmajor, 9, "invariant").total


@pytest.mark.slow
def test_long_path_wraps_the_visit_marks() -> None:
    """A 70 000-node path: sum of eccentricities > 2^31, so the int32 visit marks are reset mid-run."""
    n = 70_000
    e = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    r = geodesic_exact(e, n)
    assert (r.total, r.n_kept) == (n, 1)
    assert (r.counts == 1).all()
