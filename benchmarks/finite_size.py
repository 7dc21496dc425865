"""System size against finite-size error: N = 250, 500, 1000 reference simulations at one state point.

For each N: a stress-controlled run (same phi, sigma, preset), the means over the steady part of
viscosity, contacts per particle, geodesic index and void fraction, with standard errors, and the
CPU cost. The deviation is quoted against the largest N. The void grid has a whole number of
cells per side, so at a nominal cell of 4 a the actual side differs between the N (L/13 = 4.02 a
at N = 500, L/18 = 4.11 a at N = 1000); the void fraction is steep in the side, so a second table
compares the N at equal sides, interpolating ln(void fraction) linearly between the two grids
nearest each side. Prints the tables and writes docs/performance_finite_size.md.

    python benchmarks/finite_size.py [--phi 0.76] [--stress 10] [--strain 3] [--skip 1] [--sizes 250,500,1000]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench_out" / "finite_size"


def machine() -> str:
    try:
        model = next(line.split(":", 1)[1].strip() for line in subprocess.run(
            ["lscpu"], capture_output=True, text=True).stdout.splitlines() if line.startswith("Model name"))
    except StopIteration:
        model = platform.processor()
    return f"{model}, {platform.python_version()}"


def run_size(n: int, args: argparse.Namespace) -> dict:
    from cfntool.analysis import FrameOptions, analyze, plan
    from cfntool.plugins import get_host
    from cfntool_plugins.h5md import H5MDTrajectory
    from cfntool_plugins.refsim import SimSpec, run_to_h5md

    spec = SimSpec(phi=args.phi, stress=args.stress, n=n, strain=args.strain, output_strain=0.01, seed=args.seed)
    path = OUT / f"n{n}_phi{args.phi}_s{args.stress}_g{args.strain}_seed{args.seed}.h5md"
    cost = path.with_suffix(".cpu.json")  # the simulation's CPU time, kept for reruns of the analysis
    started = time.process_time()
    fresh = not path.exists()
    run_to_h5md(spec, path)
    if fresh:
        cost.write_text(json.dumps({"cpu_s": time.process_time() - started}))
    cpu = json.loads(cost.read_text())["cpu_s"] if cost.exists() else float("nan")
    traj = H5MDTrajectory(path)
    runs = plan(get_host().registry, ["edges", "geodesic", "voids"], ["nonsliding"])
    result = analyze(traj, runs, options=FrameOptions(skip_strain=args.skip)).summary()
    steps = sum(f.observables.get("steps", 0) for f in traj)
    m = result["metrics"]
    sides = void_fraction_by_side(traj, args.skip)
    return {
        "n": n,
        "viscosity": result["observables"]["viscosity"],
        "coordination": m["edges"]["nonsliding"]["mean_coordination"],
        "geodesic": m["geodesic"]["nonsliding"]["index"],
        "void_fraction": m["voids"]["nonsliding"]["void_fraction"],
        "cpu_s": cpu,
        "steps": steps,
        "void_by_side": sides,
    }


def void_fraction_by_side(traj, skip: float) -> list[tuple[float, float, float]]:
    """(cell side [a], mean, stderr) of the non-sliding void fraction on every grid of 7-30 cells per side.

    The frames are read once; each grid is the ``voids`` metric with ``cells``, reduced like ``analyze``
    (block-averaged standard errors)."""
    from cfntool.stats import summarize
    from cfntool_plugins.voids import Voids

    frames = [f for f in traj if f.strain >= skip]
    side = float(frames[0].box.lengths[0])
    out = []
    for cells in range(max(7, int(side / 5.5)), min(30, int(side / 2.8)) + 1):
        metric = Voids(cells=cells)
        q = summarize([metric.compute(f, "nonsliding")["void_fraction"] for f in frames])
        out.append((side / cells, q["mean"], q["stderr"]))
    return sorted(out)


def at_side(points: list[tuple[float, float, float]], h: float) -> tuple[float, float] | None:
    """Void fraction and stderr at cell side h: ln-linear between the two nearest grids (None outside)."""
    for (h0, v0, s0), (h1, v1, s1) in zip(points, points[1:]):
        if h0 <= h <= h1 and v0 > 0 and v1 > 0:
            w = (h - h0) / (h1 - h0)
            return math.exp((1 - w) * math.log(v0) + w * math.log(v1)), max(s0, s1)
    return None


def side_table(rows: list[dict]) -> str:
    """Void fraction against cell side, every N at the same sides; deviation from the largest N."""
    sides = [3.25, 3.5, 3.75, 4.0, 4.25, 4.5, 5.0]
    ref = rows[-1]
    lines = ["| N | " + " | ".join(f"h = {h:g} a" for h in sides) + " |", "|" + "---|" * (len(sides) + 1)]
    for row in rows:
        cells = []
        for h in sides:
            got, base = at_side(row["void_by_side"], h), at_side(ref["void_by_side"], h)
            if got is None:
                cells.append("-")
                continue
            tail = "" if row is ref or base is None else f" ({100.0 * (got[0] / base[0] - 1):+.0f} %)"
            cells.append(f"{got[0]:.4f} +- {got[1]:.4f}{tail}")
        lines.append(f"| {row['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phi", type=float, default=0.76)
    parser.add_argument("--stress", type=float, default=10.0)
    parser.add_argument("--strain", type=float, default=3.0)
    parser.add_argument("--skip", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--sizes", default="250,500,1000")
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    rows = [run_size(int(n), args) for n in args.sizes.split(",")]
    ref = rows[-1]

    def cell(row: dict, key: str) -> str:
        s = row[key]
        dev = 100.0 * (s["mean"] - ref[key]["mean"]) / ref[key]["mean"] if ref[key]["mean"] else float("nan")
        tail = "reference" if row is ref else f"{dev:+.1f} %"
        return f"{s['mean']:.4g} +- {s['stderr']:.2g} ({tail})"

    header = ("| N | viscosity [eta0] | contacts/particle (non-sliding) | geodesic index (non-sliding) "
              "| void fraction (non-sliding) | steps | CPU [s] |")
    lines = [header, "|" + "---|" * 7]
    for row in rows:
        lines.append(f"| {row['n']} | {cell(row, 'viscosity')} | {cell(row, 'coordination')} | "
                     f"{cell(row, 'geodesic')} | {cell(row, 'void_fraction')} | {row['steps']} | {row['cpu_s']:.0f} |")
    table = "\n".join(lines)
    sides = side_table(rows)
    print(table + "\n\n" + sides)
    doc = ROOT / "docs" / "performance_finite_size.md"
    doc.write_text(
        f"## System size against finite-size error\n\nphi_A = {args.phi}, sigma = {args.stress} eta0 gdot0, "
        f"paper preset, {args.strain} strain units, means over strain >= {args.skip} (frames every 0.01); "
        f"deviation from the largest N in brackets. Standard errors by block averaging. The void fraction "
        f"is on the grid nearest 4 a (a whole number of cells per side).\n\n{table}\n\n"
        "Void fraction (non-sliding, centre rule) at equal cell sides h, interpolated in ln between the two "
        "nearest grids of a whole number of cells per side (the stderr is the larger of the two); "
        f"deviation from the largest N in brackets:\n\n{sides}\n\n"
        f"Machine: {machine()}; {datetime.date.today()}. CPU = process time of the simulation, "
        f"measured when it ran (kept in bench_out/finite_size/*.cpu.json; NaN if unknown).\n"
        f"Command: `python benchmarks/finite_size.py --phi {args.phi} "
        f"--stress {args.stress} --strain {args.strain} --skip {args.skip} --sizes {args.sizes}`\n"
    )
    print(f"wrote {doc}")


if __name__ == "__main__":
    main()
