"""System size against finite-size error: N = 250, 500, 1000 reference simulations at one state point.

For each N: a stress-controlled run (same phi, sigma, preset), the means over the steady part of
viscosity, contacts per particle, geodesic index and void fraction, with standard errors, and the
CPU cost. The deviation is quoted against the largest N. Prints a table and writes
docs/performance_finite_size.md.

    python benchmarks/finite_size.py [--phi 0.76] [--stress 10] [--strain 3] [--skip 1] [--sizes 250,500,1000]
"""

from __future__ import annotations

import argparse
import datetime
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
    started = time.process_time()
    fresh = not path.exists()
    run_to_h5md(spec, path)
    cpu = time.process_time() - started if fresh else float("nan")
    traj = H5MDTrajectory(path)
    runs = plan(get_host().registry, ["edges", "geodesic", "voids"], ["nonsliding"])
    result = analyze(traj, runs, options=FrameOptions(skip_strain=args.skip)).summary()
    steps = sum(f.observables.get("steps", 0) for f in traj)
    m = result["metrics"]
    return {
        "n": n,
        "viscosity": result["observables"]["viscosity"],
        "coordination": m["edges"]["nonsliding"]["mean_coordination"],
        "geodesic": m["geodesic"]["nonsliding"]["index"],
        "void_fraction": m["voids"]["nonsliding"]["void_fraction"],
        "cpu_s": cpu,
        "steps": steps,
    }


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
    print(table)
    doc = ROOT / "docs" / "performance_finite_size.md"
    doc.write_text(
        f"## System size against finite-size error\n\nphi_A = {args.phi}, sigma = {args.stress} eta0 gdot0, "
        f"paper preset, {args.strain} strain units, means over strain >= {args.skip} (frames every 0.01); "
        f"deviation from the largest N in brackets. Standard errors by block averaging.\n\n{table}\n\n"
        f"Machine: {machine()}; {datetime.date.today()}. CPU = process time of the simulation "
        f"(NaN when reused from bench_out/).\nCommand: `python benchmarks/finite_size.py --phi {args.phi} "
        f"--stress {args.stress} --strain {args.strain} --skip {args.skip} --sizes {args.sizes}`\n"
    )
    print(f"wrote {doc}")


if __name__ == "__main__":
    main()
