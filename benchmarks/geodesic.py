"""Geodesic index benchmark: time per frame, sampled speed against error, memory, caveats.

CFNs come from dense bidisperse disc packings (radii 1 and 1.4, equal area fractions, area
fraction 0.80, periodic square box) relaxed to zero overlap by steepest descent on the
harmonic overlap energy; contacts are pairs with gap <= tol (a_i + a_j), tol tuned so the mean
degree is 3, found with cfntool.contacts.find_contacts. Packings are cached in bench_out/.

Run:  .venv/bin/python benchmarks/geodesic.py            (all sizes, ~20 min on 2 shared cores)
      .venv/bin/python benchmarks/geodesic.py --quick    (N <= 2000, a minute)
Writes docs/performance_geodesic.md (or --out).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VALIDATION = ROOT / "tests" / "fixtures" / "validation"  # the in-repository copy of shared/validation
CACHE = ROOT / "bench_out" / "geodesic"
PHI = 0.80
MEAN_DEGREE = 3.0


# ------------------------------------------------------------------------------- packings
def relax_packing(n: int, seed: int, phi: float = PHI, tol_overlap: float = 1e-3) -> dict[str, np.ndarray]:
    """Random bidisperse discs at area fraction phi, pushed apart until no overlap exceeds tol_overlap."""
    from cfntool.contacts import candidate_pairs, separations
    from cfntool.frame import Box

    rng = np.random.default_rng(seed)
    n_small = int(round(n * 1.4**2 / (1 + 1.4**2)))
    radii = rng.permutation(np.concatenate([np.ones(n_small), np.full(n - n_small, 1.4)]))
    side = float(np.sqrt(np.pi * np.sum(radii**2) / phi))
    box = Box([side, side])
    pos = rng.random((n, 2)) * side
    skin = 0.5
    ref = pos.copy()
    pairs = candidate_pairs(pos, box, 2.8 + skin)
    for it in range(20000):  # noqa: B007 - reported after the loop
        if np.max(np.linalg.norm(box.minimum_image(pos - ref), axis=1)) > skin / 2:
            ref = pos.copy()
            pairs = candidate_pairs(pos, box, 2.8 + skin)
        d = separations(pos, pairs, box)
        r = np.linalg.norm(d, axis=1)
        overlap = radii[pairs[:, 0]] + radii[pairs[:, 1]] - r
        hit = overlap > 0
        if not hit.any() or overlap[hit].max() < tol_overlap:
            break
        # over-relaxed steepest descent on sum(overlap^2): each disc moves by half its overlaps
        push = (0.6 * overlap[hit] / np.maximum(r[hit], 1e-12))[:, None] * d[hit]
        i, j = pairs[hit, 0], pairs[hit, 1]
        move = np.stack([np.bincount(j, push[:, a], n) - np.bincount(i, push[:, a], n) for a in range(2)], axis=1)
        pos = box.wrap(pos + move)[0]
    return {"positions": pos, "radii": radii, "side": np.array(side), "iterations": np.array(it)}


def packing(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Cached packing and its CFN edges (mean degree MEAN_DEGREE)."""
    from cfntool.contacts import candidate_pairs, find_contacts, separations
    from cfntool.frame import Box

    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"packing_n{n}_s{seed}.npz"
    if path.exists():
        return dict(np.load(path))
    t0 = time.perf_counter()
    p = relax_packing(n, seed)
    box = Box([float(p["side"])] * 2)
    cand = candidate_pairs(p["positions"], box, 2.8 * 1.2)
    r = np.linalg.norm(separations(p["positions"], cand, box), axis=1)
    gap = np.sort(r / (p["radii"][cand[:, 0]] + p["radii"][cand[:, 1]]) - 1.0)
    tol = float(gap[int(MEAN_DEGREE * n / 2) - 1])
    p["edges"] = find_contacts(p["positions"], p["radii"], box, tol=max(tol, 0.0))
    p["tol"] = np.array(tol)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **p)
    os.replace(tmp, path)
    print(f"  made packing N={n} seed={seed} in {time.perf_counter() - t0:.1f} s, {int(p['iterations'])} steps, "
          f"tol {tol:.4g}", flush=True)
    return p


def lfdem_configuration(path: Path, mean_degree: float = MEAN_DEGREE) -> tuple[int, np.ndarray]:
    """Edges of an LF-DEM 2D configuration file (x, y, z, radius; box lx x lz), mean degree tuned."""
    from cfntool.contacts import candidate_pairs, find_contacts, separations
    from cfntool.frame import Box

    header = path.read_text().splitlines()[1].lstrip("#").split()
    lx, lz = float(header[3]), float(header[5])
    data = np.loadtxt(path)
    pos, radii = data[:, [0, 2]], data[:, 3]
    box = Box([lx, lz])
    cand = candidate_pairs(pos, box, 2.8 * 1.2)
    r = np.linalg.norm(separations(pos, cand, box), axis=1)
    gap = np.sort(r / (radii[cand[:, 0]] + radii[cand[:, 1]]) - 1.0)
    tol = float(gap[int(mean_degree * len(pos) / 2) - 1])
    return len(pos), find_contacts(pos, radii, box, tol=max(tol, 0.0))


# ------------------------------------------------------------------------------- baselines
def _fw_baseline_kernel():
    from numba import njit

    @njit(cache=True)
    def fw_remove(n, edges):
        """Floyd-Warshall (order 0..n-1, strict '>'), then sub-path removal over all chosen paths."""
        inf = 1 << 30
        dist = np.full((n, n), inf, np.int32)
        via = np.full((n, n), -1, np.int32)
        for i in range(n):
            dist[i, i] = 0
        for e in range(edges.shape[0]):
            dist[edges[e, 0], edges[e, 1]] = 1
            dist[edges[e, 1], edges[e, 0]] = 1
        for k in range(n):
            for i in range(n):
                dik = dist[i, k]
                if dik == inf:
                    continue
                for j in range(n):
                    if dist[i, j] > dik + dist[k, j]:
                        dist[i, j] = dik + dist[k, j]
                        via[i, j] = k
        removed = np.zeros((n, n), np.bool_)
        path = np.empty(n, np.int32)
        stack = np.empty(2 * n, np.int32)
        counts = np.zeros(n, np.int64)
        for phase in range(2):
            for i in range(n):
                for j in range(i + 1, n):
                    if dist[i, j] == inf or (phase == 1 and removed[i, j]):
                        continue
                    # unfold the path i -> j through the recorded intermediate nodes
                    length = 0
                    path[0] = i
                    top = 0
                    stack[0], stack[1] = i, j
                    top = 2
                    while top:
                        b, a = stack[top - 1], stack[top - 2]
                        top -= 2
                        k = via[a, b]
                        if k < 0:
                            length += 1
                            path[length] = b
                        else:
                            stack[top], stack[top + 1] = k, b
                            stack[top + 2], stack[top + 3] = a, k
                            top += 4
                    if phase == 0:  # mark every proper sub-chain's pair as removed
                        for a in range(length + 1):
                            for b in range(a + 1, length + 1):
                                if b - a < length:
                                    x, y = min(path[a], path[b]), max(path[a], path[b])
                                    removed[x, y] = True
                    else:
                        for a in range(length + 1):
                            counts[path[a]] += 1
        return counts

    return fw_remove


def networkx_apsp(n: int, edges: np.ndarray) -> float:
    """Seconds for networkx's all-pairs shortest paths (one path per pair, no canonical choice)."""
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(edges.tolist())
    t0 = time.perf_counter()
    for _ in nx.all_pairs_shortest_path(g):
        pass
    return time.perf_counter() - t0


def timed(fn, repeat: int = 1) -> tuple[float, float, object]:
    """(best CPU seconds, best wall seconds, result) over ``repeat`` calls."""
    cpu, wall, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpu, wall = min(cpu, time.process_time() - c0), min(wall, time.perf_counter() - w0)
    return cpu, wall, out


# ------------------------------------------------------------------------------- measurements
def compile_times() -> dict[str, float]:
    """Cold numba compile (empty cache dir) and warm cache load, each in a fresh interpreter (s)."""
    code = (
        "import time, numpy as np; t=time.perf_counter();"
        "from cfntool_plugins.geodesic import geodesic_exact, geodesic_sampled;"
        "e=np.array([[0,1],[1,2],[2,3],[3,0]]);"
        "[geodesic_exact(e, 4, v) for v in ('chemnetworks','invariant')];"
        "[geodesic_sampled(e, 4, 2, of=v) for v in ('chemnetworks','invariant')];"
        "print(time.perf_counter()-t)"
    )
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        for label in ("cold", "cached"):
            res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            out[label] = float(res.stdout.strip().splitlines()[-1])
    return out


def exact_in_subprocess(n: int, variant: str = "chemnetworks") -> dict[str, float]:
    """One exact run in a fresh interpreter: CPU and wall time, and the peak resident memory it adds.

    The peak (VmHWM) is reset just before the run (writing 5 to /proc/self/clear_refs), so the
    figure is peak during the run minus resident memory before it (numba's allocations are
    invisible to tracemalloc).
    """
    code = f"""
import sys, time, numpy as np
sys.path.insert(0, {str(ROOT / 'benchmarks')!r})
from geodesic import packing
from cfntool_plugins.geodesic import geodesic_exact
def status(key):
    return next(int(ln.split()[1]) for ln in open('/proc/self/status') if ln.startswith(key)) / 1024
e = packing({n})["edges"]
geodesic_exact(np.array([[0, 1], [1, 2]]), 3, {variant!r})
before = status('VmRSS:')
open('/proc/self/clear_refs', 'w').write('5')
c, w = time.process_time(), time.perf_counter()
r = geodesic_exact(e, {n}, {variant!r})
c, w = time.process_time() - c, time.perf_counter() - w
print(before, status('VmHWM:'), c, w, r.total, r.n_kept)
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    before, after, cpu, wall, total, kept = res.stdout.split()
    return {"baseline_mib": float(before), "peak_mib": float(after), "delta_mib": float(after) - float(before),
            "cpu": float(cpu), "wall": float(wall), "total": int(total), "n_kept": int(kept)}


def giant_size(n: int, edges: np.ndarray) -> int:
    from cfntool_plugins.geodesic.core import component_graph

    return int(component_graph(edges, n).sizes[-1])


def bench_exact(sizes: list[int], big: int) -> list[dict]:
    """Exact times per frame (both variants) with the baselines where they apply."""
    from cfntool_plugins.geodesic import geodesic_exact

    fw = _fw_baseline_kernel()
    fw(3, np.array([[0, 1], [1, 2]], np.int64))  # compile outside the timing
    rows = []
    for n in sizes:
        e = packing(n)["edges"]
        row = {"n": n, "edges": len(e), "mean_degree": 2 * len(e) / n, "giant": giant_size(n, e)}
        if n < big:
            reps = 20 if n <= 1000 else 5 if n <= 2000 else 1
            for v in ("chemnetworks", "invariant"):
                cpu, wall, r = timed(lambda v=v, e=e, n=n: geodesic_exact(e, n, v), reps)
                row[v] = {"cpu": cpu, "wall": wall, "total": r.total, "n_kept": r.n_kept, "index": r.index}
            if n <= 2000:
                cpu, wall, _ = timed(lambda e=e, n=n: geodesic_exact(e, n, low_memory=True), 1)
                row["low_memory"] = {"cpu": cpu, "wall": wall}
        else:
            m = exact_in_subprocess(n)
            row["chemnetworks"] = {**m, "index": 100 * m["total"] / n**2}
        if n <= 1000:
            cpu, wall, counts = timed(lambda e=e, n=n: fw(n, e.astype(np.int64)), 1)
            assert counts.sum() == row["chemnetworks"]["total"], "Floyd-Warshall baseline disagrees"
            row["floyd_warshall"] = {"cpu": cpu, "wall": wall}
        if n <= 2000:
            row["networkx_apsp"] = {"wall": networkx_apsp(n, e)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def bench_sampled(rows: list[dict], ks: dict[int, list[int]], seeds: dict[int, int]) -> list[dict]:
    """k sources vs time vs error, both designs, against the exact totals of ``rows``."""
    from cfntool_plugins.geodesic import geodesic_sampled

    out = []
    for row in rows:
        n = row["n"]
        if n not in ks:
            continue
        e = packing(n)["edges"]
        exact = row["chemnetworks"]["total"]
        for design, pilot in (("weighted", None), ("uniform", 0)):
            for k in ks[n]:
                errs, ses, cpus = [], [], []
                for seed in range(seeds[n]):
                    cpu, _, r = timed(lambda s=seed, e=e, n=n, k=k, p=pilot: geodesic_sampled(e, n, k, seed=s, pilot=p))
                    errs.append(r.total / exact - 1)
                    ses.append(r.total_stderr / exact)
                    cpus.append(cpu)
                rec = {"n": n, "design": design, "k": k, "cpu": float(np.median(cpus)), "rel_se": float(np.mean(ses)),
                       "rms_error": float(np.sqrt(np.mean(np.square(errs)))), "seeds": len(errs)}
                out.append(rec)
                print(json.dumps(rec), flush=True)
    return out


def grid_edges(w: int, h: int) -> np.ndarray:
    return np.array([(r * w + c, r * w + c + 1) for r in range(h) for c in range(w - 1)]
                    + [(r * w + c, (r + 1) * w + c) for r in range(h - 1) for c in range(w)])


def label_dependence(cfn_sizes: list[int], relabellings: int) -> dict:
    """Index under renumberings: every numbering of the 3x3 grid, random ones of larger grids and CFNs."""
    from itertools import permutations

    from cfntool_plugins.geodesic import _kernels, geodesic_exact
    from cfntool_plugins.geodesic.core import component_graph

    out: dict = {}
    g = component_graph(grid_edges(3, 3), 9)
    totals = np.empty(362_880, np.int64)
    counts = np.zeros(9)
    none = np.zeros((0, 2), np.int64)
    for k, perm in enumerate(permutations(range(9))):
        rank = np.array(perm, np.int64)[g.order]  # node with original id i gets label perm[i]
        totals[k] = _kernels.exact_tree(g.indptr, g.indices, rank, g.comp_ptr, counts, none)[0]
    eta = 100 * totals / 81
    out["grid3"] = {"rowmajor": 100 * 35 / 81, "min": eta.min(), "max": eta.max(), "mean": eta.mean(),
                    "distinct": int(np.unique(totals).size),
                    "invariant": geodesic_exact(grid_edges(3, 3), 9, "invariant").index}
    rng = np.random.default_rng(1)
    for side in (10, 30):
        e, n = grid_edges(side, side), side * side
        rand = [geodesic_exact(rng.permutation(n)[e], n).index for _ in range(relabellings)]
        out[f"grid{side}"] = {"rowmajor": geodesic_exact(e, n).index, "random_mean": float(np.mean(rand)),
                              "random_std": float(np.std(rand, ddof=1)), "random_min": min(rand),
                              "random_max": max(rand), "invariant": geodesic_exact(e, n, "invariant").index}
    for n in cfn_sizes:
        p = packing(n)
        e = p["edges"]
        rand = [geodesic_exact(rng.permutation(n)[e], n).index for _ in range(relabellings)]
        spatial = np.empty(n, np.int64)
        spatial[np.lexsort((p["positions"][:, 0], np.floor(p["positions"][:, 1] / 2.8)))] = np.arange(n)
        out[f"cfn{n}"] = {"given": geodesic_exact(e, n).index, "random_mean": float(np.mean(rand)),
                          "random_std": float(np.std(rand, ddof=1)), "random_min": min(rand),
                          "random_max": max(rand), "spatial_rows": geodesic_exact(spatial[e], n).index,
                          "invariant": geodesic_exact(e, n, "invariant").index}
    print(json.dumps(out, default=float), flush=True)
    return out


def size_dependence(sizes: list[int], seeds: dict[int, int]) -> list[dict]:
    """Index of both variants against N on packings of the same area fraction and mean degree."""
    from cfntool_plugins.geodesic import geodesic_exact

    out = []
    for n in sizes:
        vals: dict[str, list[float]] = {"chemnetworks": [], "invariant": [], "kept_fraction": [], "mean_d": []}
        for seed in range(seeds.get(n, 1)):
            e = packing(n, seed)["edges"]
            for v in ("chemnetworks", "invariant"):
                r = geodesic_exact(e, n, v)
                vals[v].append(r.index)
                if v == "chemnetworks":
                    vals["kept_fraction"].append(r.n_kept / (n * (n - 1) / 2))
                    vals["mean_d"].append(r.total / r.n_kept - 1)
        rec = {"n": n, "seeds": seeds.get(n, 1), **{k: float(np.mean(v)) for k, v in vals.items()},
               "chem_std": float(np.std(vals["chemnetworks"], ddof=1)) if len(vals["chemnetworks"]) > 1 else 0.0}
        out.append(rec)
        print(json.dumps(rec), flush=True)
    return out


def variant_comparison(sizes: list[int]) -> list[dict]:
    """chemnetworks vs invariant on CFNs: index, kept pairs, correlation of the per-node counts."""
    from cfntool_plugins.geodesic import geodesic_exact

    config = VALIDATION / "D2N500VF0.76Bidi1.4_0.5Square_1_.dat"
    cases = [("LF-DEM config e (N=500, phi 0.76)", *lfdem_configuration(config))] if config.exists() else []
    cases += [(f"packing N={n} (phi {PHI})", n, packing(n)["edges"]) for n in sizes]
    out = []
    for name, n, e in cases:
        c, i = geodesic_exact(e, n), geodesic_exact(e, n, "invariant")
        rec = {"case": name, "chem_index": c.index, "inv_index": i.index, "ratio": i.index / c.index,
               "kept_ratio": i.n_kept / c.n_kept, "counts_corr": float(np.corrcoef(c.counts, i.counts)[0, 1])}
        out.append(rec)
        print(json.dumps(rec), flush=True)
    return out


def _ms(sec: float) -> str:
    return f"{sec * 1e3:.1f} ms" if sec < 1 else f"{sec:.2f} s"


def _exact_row(r: dict) -> str:
    c, inv, low, fw, nx_ = (r.get(k) for k in ("chemnetworks", "invariant", "low_memory", "floyd_warshall",
                                                "networkx_apsp"))
    cells = [str(r["n"]), str(r["edges"]), str(r["giant"]), f"{_ms(c['cpu'])} ({_ms(c['wall'])})",
             _ms(inv["cpu"]) if inv else "-", _ms(low["cpu"]) if low else "-", _ms(fw["cpu"]) if fw else "-",
             _ms(nx_["wall"]) if nx_ else "-", f"{fw['cpu'] / c['cpu']:.0f}x" if fw else "-",
             f"{nx_['wall'] / c['cpu']:.0f}x" if nx_ else "-"]
    return "| " + " | ".join(cells) + " |"


def _goal_rows(res: dict) -> list[str]:
    exact = {r["n"]: r["chemnetworks"]["cpu"] for r in res["exact"]}
    rows = [(f"N = {n}: exact <= {_ms(limit)}", exact.get(n), limit)
            for n, limit in ((500, 0.010), (10_000, 5.0), (100_000, 600.0))]
    good = [r for r in res["sampled"] if r["n"] == 100_000 and r["design"] == "weighted" and r["rel_se"] <= 0.01]
    best = min(good, key=lambda r: r["cpu"]) if good else None
    out = [f"| {label} | {_ms(t) if t is not None else '-'} | {'yes' if t is not None and t <= lim else 'no'} |"
           for label, t, lim in rows]
    out.append("| N = 100000: sampled, 1 % error, <= 10 s | "
               + (f"{_ms(best['cpu'])} (k = {best['k']}, est. SE {100 * best['rel_se']:.2f} %, "
                  f"actual {100 * best['rms_error']:.2f} %) | {'yes' if best['cpu'] <= 10 else 'no'} |"
                  if best else "- | no |"))
    return out


def render(res: dict) -> str:
    """The markdown fragment docs/performance_geodesic.md."""
    m = res["machine"]
    lines = [
        "# Geodesic index: performance",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores shared with other jobs (load average {m['load_start']:.1f} at "
        f"the start, {m['load_end']:.1f} at the end); Python {m['python']}, numba {m['numba']}. Date: {m['date']}.",
        f"Command: `{m['command']}` ({m['minutes']:.0f} min).",
        "",
        "All times are one thread. *CPU* is the process CPU time (what one core spends; the machine was",
        "shared, so wall time is longer when other jobs compete); best of 20 runs for N <= 1000, of 5 at",
        "N = 2000, one run above.",
        f"CFNs: bidisperse disc packings (radii 1 and 1.4, equal area fractions) at area fraction {PHI},",
        "relaxed to zero overlap; contacts are pairs within gap tol (a_i + a_j), tol tuned to mean degree 3",
        "(`cfntool.contacts.find_contacts`). Cached in bench_out/geodesic/.",
        "",
        f"numba compile (first use, empty cache): {res['compile']['cold']:.1f} s; loading the cached kernels: "
        f"{res['compile']['cached']:.2f} s (both include importing numba and igraph).",
        "",
        "## Goals (one core)",
        "",
        "| goal | measured (CPU) | met |",
        "|---|---|---|",
        *_goal_rows(res),
        "",
        "## Exact, time per frame",
        "",
        "| N | edges | giant comp. | chemnetworks CPU (wall) | invariant CPU | low-memory chem. CPU "
        "| own Floyd-Warshall + removal | networkx APSP only | FW / ours | networkx / ours |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *(_exact_row(r) for r in res["exact"]),
        "",
        "The Floyd-Warshall baseline (numba, in this script) is O(N^3) with N^2 int32 distance and via",
        "matrices plus an N^2 bool matrix of removed pairs; its counts sum to the same total. networkx",
        "finds one shortest path per pair (not the canonical one) and removes nothing: a lower bound",
        "for a networkx-based implementation. ChemNetworks' own program holds at most 10^6 paths.",
        "",
        "## Memory (exact, chemnetworks)",
        "",
        "| N | giant comp. m | peak RSS added by the run | of which bit matrix m^2/16 bytes | CPU |",
        "|---|---|---|---|---|",
        *(f"| {r['n']} | {r['giant']} | {r['delta_mib']:.0f} MiB | {r['giant'] ** 2 / 16 / 2**20:.1f} MiB "
          f"| {_ms(r['cpu'])} |" for r in res["memory"]),
        "",
        "The rest is O(N * max degree): the CSR graph, eight work arrays of N entries, the counts.",
        "`low_memory=True` drops the bit matrix at the cost of building the trees of each source's",
        "neighbours too.",
        "",
        "## Sampled: sources k against error and time",
        "",
        "*weighted* (the default): k sources drawn with probabilities from 2k pilot trees (Hansen-Hurwitz",
        "estimator); *uniform* (`pilot=0`): k sources uniformly without replacement. Error of the total",
        "relative to the exact one, RMS over the seeds; the estimated relative standard error is the",
        "mean of what each run reports. CPU time per frame includes the pilot trees.",
        "",
        "| N | design | k | CPU per frame | estimated rel. SE | actual RMS rel. error | seeds |",
        "|---|---|---|---|---|---|---|",
        *(f"| {r['n']} | {r['design']} | {r['k']} | {_ms(r['cpu'])} | {100 * r['rel_se']:.2f} % | "
          f"{100 * r['rms_error']:.2f} % | {r['seeds']} |" for r in res["sampled"]),
    ]
    g3 = res["labels"]["grid3"]
    lines += [
        "",
        "## Caveat: label dependence",
        "",
        f"3x3 grid, all 9! = 362880 numberings: the ChemNetworks index ranges from {g3['min']:.2f} to "
        f"{g3['max']:.2f} (mean {g3['mean']:.2f}, {g3['distinct']} distinct totals); row-major gives "
        f"{g3['rowmajor']:.4f}. The invariant index is {g3['invariant']:.2f} for every numbering.",
        "",
        "| graph | given (CFN) / row-major (grid) numbering | random numberings: mean +- std [min, max] "
        "| spatial rows | invariant |",
        "|---|---|---|---|---|",
    ]
    for key, v in res["labels"].items():
        if key != "grid3":
            lines.append(f"| {key} | {v.get('rowmajor', v.get('given')):.2f} | {v['random_mean']:.2f} +- "
                         f"{v['random_std']:.2f} [{v['random_min']:.2f}, {v['random_max']:.2f}] | "
                         + (f"{v['spatial_rows']:.2f}" if "spatial_rows" in v else "-")
                         + f" | {v['invariant']:.2f} |")
    lines += [
        "",
        f"({res['relabellings']} random relabellings each. 'spatial rows' numbers the particles row by",
        "row in bands one large diameter high, as a cell list or lattice generator would.)",
        "",
        "## Caveat: not intensive in N",
        "",
        "Same area fraction and mean degree, larger boxes (mean over independent packings):",
        "",
        "| N | packings | chemnetworks index | invariant index | kept pairs / all pairs | mean kept path length |",
        "|---|---|---|---|---|---|",
        *(f"| {r['n']} | {r['seeds']} | {r['chemnetworks']:.1f} | {r['invariant']:.1f} | {r['kept_fraction']:.4f} "
          f"| {r['mean_d']:.1f} |" for r in res["size"]),
        "",
        "## chemnetworks against invariant",
        "",
        "| CFN | chemnetworks index | invariant index | ratio | kept-pair ratio | corr. of per-node counts |",
        "|---|---|---|---|---|---|",
        *(f"| {r['case']} | {r['chem_index']:.2f} | {r['inv_index']:.2f} | {r['ratio']:.3f} | {r['kept_ratio']:.3f} "
          f"| {r['counts_corr']:.3f} |" for r in res["variants"]),
    ]
    if res.get("notes"):  # remarks added to the results file by hand, kept across --render-only
        lines += ["", "## Notes", "", *res["notes"]]
    return "\n".join(lines) + "\n"


def machine_info() -> dict:
    import numba

    lscpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines()
    cpu = next((ln.split(":", 1)[1].strip() for ln in lscpu if ln.startswith("Model name")), "unknown")
    return {"cpu": cpu, "cores": os.cpu_count(), "python": sys.version.split()[0], "numba": numba.__version__,
            "date": datetime.date.today().isoformat(), "load_start": os.getloadavg()[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N <= 2000 only, fewer repetitions")
    ap.add_argument("--out", default=str(ROOT / "docs" / "performance_geodesic.md"))
    ap.add_argument("--results", default=str(CACHE / "results.json"), help="raw results (JSON)")
    ap.add_argument("--render-only", action="store_true", help="rewrite --out from --results")
    ap.add_argument("--update-exact", metavar="N,N", help="re-time the exact rows of these sizes in --results")
    args = ap.parse_args()
    if args.render_only or args.update_exact:
        res = json.loads(Path(args.results).read_text())
        if args.update_exact:
            fresh = {r["n"]: r for r in bench_exact([int(x) for x in args.update_exact.split(",")], 50_000)}
            res["exact"] = [fresh.get(r["n"], r) for r in res["exact"]]
            Path(args.results).write_text(json.dumps(res, indent=1, default=float))
    else:
        t0 = time.perf_counter()
        big = 50_000  # exact runs at or above this size go to a fresh process, which also gives the peak
        sizes = [500, 1000, 2000] if args.quick else [500, 1000, 2000, 10_000, 100_000]
        res = {"machine": machine_info(), "relabellings": 5 if args.quick else 20}
        res["machine"]["command"] = ".venv/bin/python benchmarks/geodesic.py" + (" --quick" if args.quick else "")
        res["compile"] = compile_times()
        print(res["compile"], flush=True)
        res["exact"] = bench_exact(sizes, big)
        res["memory"] = [{"n": r["n"], "giant": r["giant"],
                          **(exact_in_subprocess(r["n"]) if r["n"] < big else r["chemnetworks"])}
                         for r in res["exact"] if r["n"] >= 10_000]
        ks = {1000: [16, 64, 256], 2000: [16, 64, 256, 1024], 10_000: [16, 64, 256, 1024],
              100_000: [64, 128, 256, 512, 1024]}
        seeds = {1000: 20, 2000: 20, 10_000: 5, 100_000: 2} if not args.quick else {1000: 5, 2000: 5}
        res["sampled"] = bench_sampled(res["exact"], ks, seeds)
        res["labels"] = label_dependence([2000] if args.quick else [2000, 10_000], res["relabellings"])
        res["size"] = size_dependence([s for s in sizes if s <= 10_000], {500: 5, 1000: 4, 2000: 3})
        res["variants"] = variant_comparison([s for s in sizes if s <= 10_000])
        res["machine"]["load_end"] = os.getloadavg()[0]
        res["machine"]["minutes"] = (time.perf_counter() - t0) / 60
        Path(args.results).parent.mkdir(parents=True, exist_ok=True)
        Path(args.results).write_text(json.dumps(res, indent=1, default=float))
    text = render(res)
    tmp = Path(args.out).with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, args.out)
    print(text)


if __name__ == "__main__":
    main()
