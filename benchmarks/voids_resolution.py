"""Resolution study and cost of the ``voids`` metric.

For cell sizes 1..8 small radii and both occupancy rules: mean void fraction and domain
count (with standard errors over frames) and the cost per frame; then the overlap rule on
finer cells against 1 - (network disc area) / (box area); then the cost at N = 500
and N = 20000 against contact detection on the same frame (the baseline). Prints the tables
and writes docs/performance_voids.md.

Frames: bidisperse disc packings (cfntool.synthetic.disc_packing, radii 1 and 1.4, random
Lees-Edwards offsets) relaxed until overlap-free, contacts within a small gap, split at random
into non-sliding / sliding with several non-sliding fractions (sparse to dense networks: a
null model without force chains); and, with ``--traj PATH`` (repeatable), frames of any
trajectory the registry reads, e.g. the bundled simulator's ``sim:phi=0.78,stress=10,strain=2``.

    .venv/bin/python benchmarks/voids_resolution.py [--frames 24] [--traj PATH --skip-strain 0.5] [--no-packings]
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from cfntool import Box, Contacts, ContactState, Frame
from cfntool.atomic import write_text
from cfntool.contacts import find_contacts, separations
from cfntool.network import degrees
from cfntool.stats import summarize
from cfntool.synthetic import bidisperse_radii, disc_packing, relax
from cfntool_plugins.voids import Voids, void_grid

CELLS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
FINE = (1.0, 0.5, 0.25, 0.125, 0.0625)
NONSLIDING_FRACTIONS = (0.05, 0.15, 0.3, 0.6)
CONTACT_TOL = 0.02
PHI_3D = 0.55
MAX_OVERLAP = 1e-3  # small radii


def max_overlap(positions: np.ndarray, radii: np.ndarray, box: Box) -> float:
    """Largest overlap a_i + a_j - |r_ij| of any pair (0 when none overlaps)."""
    pairs = find_contacts(positions, radii, box)
    if len(pairs) == 0:
        return 0.0
    dist = np.linalg.norm(separations(positions, pairs, box), axis=1)
    return float(np.max(radii[pairs[:, 0]] + radii[pairs[:, 1]] - dist))


def remove_overlaps(positions: np.ndarray, radii: np.ndarray, box: Box) -> np.ndarray:
    """Relax further (soft repulsion, cfntool.synthetic.relax) until no overlap exceeds MAX_OVERLAP."""
    for _ in range(20):
        if max_overlap(positions, radii, box) <= MAX_OVERLAP:
            break
        positions = relax(positions, radii, box, iterations=200, step=0.5)
    return positions


def packings(n: int, phi: float, frames: int) -> list[tuple[np.ndarray, np.ndarray, Box, np.ndarray]]:
    """Independent overlap-free packings (random Lees-Edwards offsets) and their contact pairs."""
    out = []
    for seed in range(frames):
        offset = float(np.random.default_rng(1000 + seed).uniform(0.0, 50.0))
        positions, radii, box = disc_packing(n, phi, seed, shear_offset=offset)
        positions = remove_overlaps(positions, radii, box)
        out.append((positions, radii, box, find_contacts(positions, radii, box, CONTACT_TOL)))
    return out


def split_contacts(packs: list, p_nonsliding: float) -> list[Frame]:
    """Frames whose contacts are non-sliding with probability ``p_nonsliding``, else sliding."""
    out = []
    for seed, (positions, radii, box, pairs) in enumerate(packs):
        rng = np.random.default_rng(2000 + seed)
        state = np.where(rng.random(len(pairs)) < p_nonsliding, ContactState.NONSLIDING, ContactState.SLIDING)
        out.append(Frame(positions, radii, box, contacts=Contacts(pairs, state.astype(np.int8)),
                         source=f"packing seed {seed}"))
    return out


def trajectory_frames(path: str, fmt: str | None, contact_tol: float | None, mu: float | None,
                      frames: int, skip_strain: float | None) -> list[Frame]:
    """Up to ``frames`` frames evenly spread over a trajectory read through the registry,
    leaving out frames with strain below ``skip_strain``."""
    from cfntool.analysis import prepare_frame
    from cfntool.plugins import get_host
    from cfntool.sources import SourceOptions, open_source

    source = open_source(path, SourceOptions(format=fmt, contact_tol=contact_tol, mu=mu), get_host().registry)
    usable = source.indices
    if skip_strain is not None:  # one streamed pass for the strains, then read only the chosen frames
        strains = [f.strain for f in source.trajectory.frames(usable)]
        usable = [k for k, strain in zip(usable, strains) if strain >= skip_strain]
    if not usable:
        raise ValueError(f"{path}: no frame with strain >= {skip_strain}")
    picks = np.unique(np.linspace(0, len(usable) - 1, min(frames, len(usable))).astype(int))
    return [prepare_frame(f, source.frame_options) for f in source.trajectory.frames([usable[k] for k in picks])]


def per_frame_cost(fn: Callable[[], object], repeat: int) -> float:
    """Best-of-3 mean wall time of ``fn`` in ms (shared machine: the minimum is the least noisy)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        best = min(best, (time.perf_counter() - t0) / repeat)
    return 1e3 * best


def mean_err(values: Sequence[float]) -> str:
    s = summarize(np.asarray(values, dtype=float))
    err = s["stderr"]
    return f"{s['mean']:.3f} ± {err:.3f}" if np.isfinite(err) else f"{s['mean']:.3f}"


def resolution_rows(frames: list[Frame], layer: str) -> list[dict]:
    rows = []
    for rule in ("center", "overlap"):
        for cell in CELLS:
            metric = Voids(cell=cell, rule=rule)
            values = [metric.compute(f, layer) for f in frames]
            cost = per_frame_cost(lambda m=metric: [m.compute(f, layer) for f in frames], 1) / len(frames)
            grid = metric.grid(frames[0], layer)
            rows.append({
                "rule": rule, "cell": cell, "shape": "x".join(map(str, grid.shape)),
                "void_fraction": [v["void_fraction"] for v in values],
                "void_domains": [v["void_domains"] for v in values],
                "cost_ms": cost,
            })
    return rows


def steady_cells(rows: list[dict], rule: str, quantity: str) -> str:
    """Consecutive cell sizes between which ``quantity`` changes by less than twice the combined
    standard error or 5 % of its value, leaving out degenerate grids (mean void fraction above
    0.95, nearly all empty, or below 0.005, nearly all occupied): e.g. "3-4, 4-5" or "none"."""
    series = [r for r in rows if r["rule"] == rule]
    steady = []
    for a, b in zip(series, series[1:]):
        vf = [np.mean(a["void_fraction"]), np.mean(b["void_fraction"])]
        if min(vf) < 0.005 or max(vf) > 0.95:
            continue
        sa, sb = (summarize(np.asarray(r[quantity], float)) for r in (a, b))
        diff = abs(sa["mean"] - sb["mean"])
        if diff <= 2 * np.hypot(np.nan_to_num(sa["stderr"]), np.nan_to_num(sb["stderr"])) or diff <= 0.05 * max(
            sa["mean"], sb["mean"]
        ):
            steady.append(f"{a['cell']:g}-{b['cell']:g}")
    return ", ".join(steady) or "none"


def network_void_fraction(frame: Frame, layer: str) -> float:
    """1 - (area of the network discs) / (box area): the exact void fraction for non-overlapping discs."""
    net = degrees(frame, layer) > 0
    return 1.0 - float(np.pi * np.sum(frame.radii[net] ** 2) / frame.box.volume)


def fine_rows(frame: Frame, layer: str) -> list[tuple[float, str, float, int, float]]:
    out = []
    for cell in FINE:
        grid = void_grid(frame, layer, cell=cell, rule="overlap")
        cost = per_frame_cost(lambda c=cell: void_grid(frame, layer, cell=c, rule="overlap"), 1)
        out.append((cell, "x".join(map(str, grid.shape)), int(grid.domain_sizes.sum()) / grid.n_cells,
                    grid.n_domains, cost))
    return out


def sphere_packing(n: int, phi: float, seed: int, shear_offset: float) -> tuple[np.ndarray, np.ndarray, Box]:
    """Bidisperse spheres (radii 1, 1.4) at volume fraction ``phi`` in a sheared cube, overlaps relaxed."""
    radii = bidisperse_radii(n)
    side = float((4.0 / 3.0 * np.pi * np.sum(radii**3) / phi) ** (1.0 / 3.0))
    box = Box.lees_edwards([side] * 3, shear_offset)
    positions = relax(np.random.default_rng(seed).random((n, 3)) * side, radii, box, iterations=100)
    return positions, radii, box


def timing_rows(sizes: Sequence[int], phi: float) -> list[tuple]:
    out = []
    for d, n in itertools.product((2, 3), sizes):
        if d == 2:
            positions, radii, box = disc_packing(n, phi, 7, shear_offset=0.37 * np.sqrt(n))
        else:
            positions, radii, box = sphere_packing(n, PHI_3D, 7, shear_offset=0.37 * n ** (1 / 3))
        pairs = find_contacts(positions, radii, box, CONTACT_TOL)
        state = np.where(np.random.default_rng(7).random(len(pairs)) < 0.3, ContactState.NONSLIDING,
                         ContactState.SLIDING).astype(np.int8)
        frame = Frame(positions, radii, box, contacts=Contacts(pairs, state))
        repeat = max(1, 20000 // n)
        base = per_frame_cost(lambda p=positions, r=radii, b=box: find_contacts(p, r, b, CONTACT_TOL), repeat)
        face, full = (4, 8) if d == 2 else (6, 26)
        for rule, cell, conn in (("center", 4.0, face), ("center", 4.0, full), ("overlap", 4.0, face),
                                 ("overlap", 1.0, face)):
            metric = Voids(cell=cell, rule=rule, connectivity=conn)
            cost = per_frame_cost(lambda m=metric, f=frame: m.compute(f, "nonsliding"), repeat)
            shape = "x".join(map(str, metric.grid(frame, "nonsliding").shape))
            out.append((f"{d}D", n, rule, cell, conn, shape, cost, base, cost / base))
    return out


def machine() -> str:
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        model = next((line.split(":", 1)[1].strip() for line in text.splitlines() if "Model name" in line), "")
    except OSError:
        model = ""
    return f"{model or platform.processor() or 'unknown CPU'}, 2-core shared VM, Python {platform.python_version()}"


def table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--traj", action="append", default=[],
                    help="trajectory to study as well (any registered format, sim: specs too); repeatable")
    ap.add_argument("--no-packings", action="store_true", help="study only the --traj trajectories")
    ap.add_argument("--format", help="reader name for --traj (default: recognised from the file)")
    ap.add_argument("--contact-tol", type=float, help="derive contacts from geometry where --traj has none")
    ap.add_argument("--mu", type=float, help="re-classify sliding contacts of --traj with this friction coefficient")
    ap.add_argument("--skip-strain", type=float, help="leave out frames of --traj with strain below this")
    ap.add_argument("--layer", default="nonsliding", help="layer studied with --traj [nonsliding]")
    ap.add_argument("--frames", type=int, default=8, help="frames (packings) per setting [8]")
    ap.add_argument("--n", type=int, default=500, help="particles per synthetic packing [500]")
    ap.add_argument("--phi", type=float, default=0.78, help="area fraction of the packings [0.78]")
    ap.add_argument("--timing-n", default="500,20000", help="particle numbers for the cost table [500,20000]")
    ap.add_argument("--out", default="docs/performance_voids.md", help="markdown fragment to write")
    args = ap.parse_args(argv)

    settings = []
    if not args.no_packings:
        packs = packings(args.n, args.phi, args.frames)
        settings += [(f"p_nonsliding = {p}", "nonsliding", split_contacts(packs, p)) for p in NONSLIDING_FRACTIONS]
    for path in args.traj:
        frames = trajectory_frames(path, args.format, args.contact_tol, args.mu, args.frames, args.skip_strain)
        settings.append((f"{path} ({len(frames)} frames), layer {args.layer}", args.layer, frames))

    md = [
        "# Performance and resolution of the voids metric",
        "",
        f"Machine: {machine()}. Date: {datetime.date.today().isoformat()}.",
        f"Command: `{' '.join([os.path.relpath(sys.executable), *sys.argv])}`",
        "",
    ]
    if not args.no_packings:
        worst = max(max_overlap(p, r, b) for p, r, b, _ in packs)
        md += [
            f"Frames: {args.frames} relaxed bidisperse packings per setting (N = {args.n}, radii 1 and 1.4, "
            f"largest overlap {worst:.1e}, "
            f"phi = {args.phi}, random Lees-Edwards offset), contacts |r_ij| <= (a_i + a_j)(1 + {CONTACT_TOL}), "
            "each contact non-sliding with probability p_nonsliding (else sliding); layer nonsliding. "
            "Cells in small radii (the default 4 gives 13x13 here, as in the paper). Means ± standard "
            "error over frames.",
            "",
        ]
    summary_rows = []
    for title, layer, frames in settings:
        net = np.mean([np.mean(degrees(f, layer) > 0) for f in frames])
        exact = np.mean([network_void_fraction(f, layer) for f in frames])
        rows = resolution_rows(frames, layer)
        text = table(
            ["rule", "cell", "grid", "void fraction", "void domains", "ms/frame"],
            [(r["rule"], f"{r['cell']:g}", r["shape"], mean_err(r["void_fraction"]), mean_err(r["void_domains"]),
              f"{r['cost_ms']:.2f}") for r in rows],
        )
        head = f"## {title}: network fraction {net:.2f}, 1 - network disc area / box area {exact:.3f}"
        print(head + "\n" + text + "\n")
        md += [head, "", text, ""]
        for rule in ("center", "overlap"):
            summary_rows.append((title, rule, steady_cells(rows, rule, "void_fraction"),
                                 steady_cells(rows, rule, "void_domains")))
        fine = fine_rows(frames[0], layer)
        extrapolated = 2 * fine[-1][2] - fine[-2][2]
        text = table(["cell", "grid", "void fraction", "void domains", "ms"],
                     [(f"{c:g}", s, f"{vf:.4f}", nd, f"{ms:.1f}") for c, s, vf, nd, ms in fine])
        covered = network_void_fraction(frames[0], layer)
        note = (f"Overlap rule on finer cells, first frame: 1 - disc area / box area {covered:.4f} "
                "(exact when the discs do not overlap), "
                f"linear extrapolation of the last two cells to 0: {extrapolated:.4f}.")
        print(text + "\n" + note + "\n")
        md += [text, "", note, ""]

    conv = table(["setting", "rule", "void fraction steady between cells", "domain count steady between cells"],
                 summary_rows)
    print(conv + "\n")
    md += ["## Where counts stop changing", "",
           "Consecutive cell sizes whose means differ by less than 2 combined standard errors or 5 %, "
           "on non-degenerate grids (void fraction between 0.005 and 0.95).", "", conv, ""]

    sizes = [int(s) for s in args.timing_n.split(",") if s.strip()]
    timing = timing_rows(sizes, args.phi)
    text = table(["dim", "N", "rule", "cell", "connectivity", "grid", "voids ms/frame", "find_contacts ms", "ratio"],
                 [(dim, n, rule, f"{cell:g}", conn, shape, f"{cost:.2f}", f"{base:.2f}", f"{ratio:.2f}")
                  for dim, n, rule, cell, conn, shape, cost, base, ratio in timing])
    print(text)
    md += ["## Cost per frame", "",
           f"`Voids.compute` on one frame (2D: phi = {args.phi}; 3D: relaxed spheres at phi = {PHI_3D}; "
           "Lees-Edwards offset; contacts non-sliding with probability 0.3; these frames are only partly "
           "relaxed, which does not matter for cost), best of 3; baseline: "
           f"`find_contacts(tol={CONTACT_TOL})` on the same frame in the same run.", "", text, ""]
    write_text(args.out, "\n".join(md))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
