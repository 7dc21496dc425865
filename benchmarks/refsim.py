"""Benchmark of reference_sim: speed (steps/s, strain/hour, peak memory) and speed against error.

Usage: python benchmarks/refsim.py [--quick] [--speed-only] [--n500] [--baseline DIR] [--rounds R] [--out FILE]

Every case runs in its own subprocess so its peak RSS is its own. Timings on a shared machine are noisy:
each speed number is reported together with a baseline measured in the same subprocess at the same
configuration, scipy's SuperLU factorisation plus solve of the step's two right-hand sides (what a
straightforward scipy implementation would pay per step for the solve alone). ``--baseline DIR`` also times
the reference_sim package found in DIR (e.g. ``git archive OLD reference_sim | tar -x -C DIR``), alternating
with the current one case by case, ``--rounds`` times each (medians reported). ``--speed-only`` skips the
speed-against-error runs and writes the fragment only to an explicit ``--out``; ``--n500`` keeps the N = 500
rows.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _superlu_ms(sim) -> float:
    import numpy as np
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    from reference_sim.forces import loads
    from reference_sim.resistance import assemble, natural_order

    n = sim.n
    diag = np.zeros((n, 3, 3))
    off = np.zeros((sim.pi.size, 3, 3))
    assemble(sim.radii, sim.params.sd_coeff, sim.pi, sim.pj, sim.nvec, sim.pc, sim.mode, *natural_order(n, sim.pi.size),
             diag, off)
    fl = np.zeros((4, 3 * n))
    loads(sim.radii, sim.pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg, sim.pc, sim.mode, sim.frep,
          sim.fspring, fl)
    r, c = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    k = np.arange(n)
    rows = np.concatenate([(3 * k[:, None, None] + r).ravel(), (3 * sim.pi[:, None, None] + r).ravel(),
                           (3 * sim.pj[:, None, None] + c).ravel()])
    cols = np.concatenate([(3 * k[:, None, None] + c).ravel(), (3 * sim.pj[:, None, None] + c).ravel(),
                           (3 * sim.pi[:, None, None] + r).ravel()])
    vals = np.concatenate([diag.ravel(), off.ravel(), off.ravel()])
    a = sp.csc_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n))
    b = np.stack([fl[0] + fl[1], fl[2] + fl[3]], axis=1)
    best = float("inf")
    for _ in range(5):
        t = time.process_time()
        spl.splu(a).solve(b)
        best = min(best, time.process_time() - t)
    return best * 1e3


def case_speed(n: int, phi: float, sigma: float, warm: float, seconds: float, seed: int, superlu: bool = True) -> dict:
    """Steps/s after a warm-up strain (contacts formed), over about ``seconds`` of stepping."""
    from reference_sim import Params, Simulation, random_configuration
    from reference_sim import integrator as itg

    t0 = time.perf_counter()
    cfg = random_configuration(n, phi, seed=seed)
    sim = Simulation(cfg, Params.preset("lfdem", control="stress", target=sigma))
    sim.advance_to(warm)
    t_warm = time.perf_counter() - t0
    s0, g0, st0 = sim.step, sim.strain, dict(sim.stats)
    t = time.process_time()  # CPU time of this process: robust on a shared machine
    while time.process_time() - t < seconds:
        status = sim._advance(1e9, max_steps=200)
        if status == itg.ST_REBUILD:
            sim._rebuild()
        elif status not in (itg.ST_CHUNK, itg.ST_OUTPUT):
            sim._raise(status)
    el = time.process_time() - t
    st = sim.stats
    steps = sim.step - s0
    solves = st["solves"] - st0["solves"]
    ev = sim.evaluate()
    return {"n": n, "phi": phi, "sigma": sigma, "steps": steps, "seconds": el, "steps_per_s": steps / el,
            "strain_per_hour": (sim.strain - g0) / el * 3600.0, "steps_per_strain": steps / (sim.strain - g0),
            "pcg_its_per_solve": (st["pcg_iterations"] - st0["pcg_iterations"]) / max(solves, 1),
            "factorizations_per_step": (st["factorizations"] - st0["factorizations"]) / max(steps, 1),
            "superlu_ms": _superlu_ms(sim) if superlu else float("nan"), "l_blocks": st["l_blocks"],
            "pairs": st["pairs"],
            "z": 2.0 * ev["contacts"]["total"] / n, "viscosity": ev["viscosity"], "warmup_s": t_warm,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def case_error(start: float, window: float, overrides: dict, seed: int) -> dict:
    """Mean viscosity and contact number over [start, start + window] (outputs every 0.01)."""
    from reference_sim import Params, Simulation, random_configuration

    cfg = random_configuration(500, 0.76, seed=seed)
    sim = Simulation(cfg, Params.preset("lfdem", control="stress", target=10.0))
    sim.advance_to(start)  # common prefix at default settings
    sim.params = sim.params.replace(**overrides)
    visc, z = [], []
    t = time.process_time()
    s0 = sim.step
    for snap in sim.run(strain=window, output_strain=0.01):
        visc.append(snap.viscosity)
        z.append(2.0 * snap.contact_counts["total"] / snap.radii.size)
    el = time.process_time() - t
    return {"overrides": overrides, "mean_viscosity": sum(visc[1:]) / len(visc[1:]),
            "mean_z": sum(z[1:]) / len(z[1:]), "seconds": el, "steps": sim.step - s0}


def run_case(kind: str, package_dir: str | None = None, **kw) -> dict:
    """One case in a fresh subprocess; ``package_dir`` puts another reference_sim first on the path."""
    env = dict(os.environ)
    if package_dir:
        env["PYTHONPATH"] = os.pathsep.join([str(Path(package_dir).resolve())] + [env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, __file__, "--case", json.dumps({"kind": kind, **kw})],
                         capture_output=True, text=True, cwd=ROOT, check=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{cpu}, {os.cpu_count()} cores, load average {load:.2f} at start, Python {platform.python_version()}"


def _median(values: list[float]) -> float:
    v = sorted(values)
    return 0.5 * (v[(len(v) - 1) // 2] + v[len(v) // 2])


def speed_rows(cases: tuple, secs: float, baseline: str | None, rounds: int) -> list[dict]:
    """Speed cases, each ``rounds`` times, alternating with the baseline package when given; medians."""
    rows = []
    for n, sigma, warm in cases:
        spec = {"n": n, "phi": 0.76, "sigma": sigma, "warm": warm, "seconds": secs, "seed": 1}
        runs, base = [], []
        for _ in range(rounds):
            runs.append(run_case("speed", **spec))
            if baseline:
                base.append(run_case("speed", package_dir=baseline, superlu=False, **spec))
        res = dict(runs[-1])
        for k in ("steps_per_s", "strain_per_hour", "superlu_ms"):
            res[k] = _median([r[k] for r in runs])
        res["all_steps_per_s"] = [round(r["steps_per_s"]) for r in runs]
        if baseline:
            res["baseline_steps_per_s"] = _median([r["steps_per_s"] for r in base])
            res["all_baseline_steps_per_s"] = [round(r["steps_per_s"]) for r in base]
            res["baseline_pcg_its_per_solve"] = base[-1]["pcg_its_per_solve"]
        rows.append(res)
        extra = (f", baseline {res['baseline_steps_per_s']:.0f} steps/s {res['all_baseline_steps_per_s']}"
                 if baseline else "")
        print(f"N={n} sigma={sigma}: {res['steps_per_s']:.0f} steps/s {res['all_steps_per_s']}, "
              f"{res['strain_per_hour']:.1f} strain/h, SuperLU {res['superlu_ms']:.2f} ms, peak "
              f"{res['peak_rss_mb']:.0f} MB{extra}", flush=True)
    return rows


def speed_table(speed: list[dict], baseline: str | None) -> list[str]:
    head = ("| N | sigma | steps/s | ms/step | SuperLU ms/step | ratio | strain/hour | steps/strain | PCG its/solve "
            "| factorisations/step | z | peak RSS MB |")
    sep = "|---|---|---|---|---|---|---|---|---|---|---|---|"
    if baseline:
        head += " baseline steps/s | speed-up |"
        sep += "---|---|"
    lines = [head, sep]
    for r in speed:
        ms = 1e3 / r["steps_per_s"]
        line = (f"| {r['n']} | {r['sigma']:g} | {r['steps_per_s']:.0f} | {ms:.2f} | {r['superlu_ms']:.2f} | "
                f"{r['superlu_ms'] / ms:.1f}x | {r['strain_per_hour']:.1f} | {r['steps_per_strain']:.0f} | "
                f"{r['pcg_its_per_solve']:.2f} | {r['factorizations_per_step']:.3f} | {r['z']:.2f} | "
                f"{r['peak_rss_mb']:.0f} |")
        if baseline:
            line += f" {r['baseline_steps_per_s']:.0f} | {r['steps_per_s'] / r['baseline_steps_per_s']:.2f}x |"
        lines.append(line)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short windows (about a minute in all)")
    ap.add_argument("--speed-only", action="store_true", help="no speed-against-error runs")
    ap.add_argument("--n500", action="store_true", help="only the N = 500 speed rows")
    ap.add_argument("--baseline", help="directory holding another reference_sim package to time alongside")
    ap.add_argument("--rounds", type=int, default=1, help="repetitions of each speed case (medians reported)")
    ap.add_argument("--out", help="markdown fragment (default docs/performance_refsim.md for a full run)")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        spec = json.loads(args.case)
        kind = spec.pop("kind")
        print(json.dumps(case_speed(**spec) if kind == "speed" else case_error(**spec)))
        return
    q = args.quick
    secs = 4.0 if q else 15.0
    header = machine()
    print(header)
    cases = ((500, 1.0, 0.05), (500, 10.0, 0.2)) + (() if args.n500 else ((2000, 10.0, 0.05),))
    speed = speed_rows(cases, secs, args.baseline, max(1, args.rounds))
    flags = "".join(f" --{k}" for k in ("quick", "speed_only", "n500") if getattr(args, k)).replace("_", "-")
    if args.baseline:
        flags += f" --baseline {args.baseline}"
    if args.rounds > 1:
        flags += f" --rounds {args.rounds}"
    lines = ["## reference_sim (numba LF-DEM, 2D)", "",
             f"Measured with `python benchmarks/refsim.py{flags}` on: {header}, {time.strftime('%Y-%m-%d')}.", "",
             "Stress control, phi = 0.76, `lfdem` preset (lambda_D = 0.05, kn = 1e4, disp_max = 1e-3, PCG tol "
             "1e-6), one core. Steps/s after a warm-up strain; SuperLU = scipy factorisation + solve of the "
             "step's two right-hand sides at the same configuration (best of 5), i.e. the solve alone of a "
             "factorise-every-step scipy code. Times are CPU seconds of the benchmark process (the machine is "
             "shared); "
             "LF-DEM itself does about 70 steps/s at N = 500 here."
             + (f" Baseline: the reference_sim package in `{args.baseline}`, run alternately with the current one "
                f"case by case, medians of {max(1, args.rounds)} run(s) each." if args.baseline else ""), ""]
    lines += speed_table(speed, args.baseline)
    if not args.speed_only:
        start, window = (0.1, 0.05) if q else (0.1, 0.2)
        ref_over = {"disp_max": 2.5e-4, "solver_tol": 1e-10}
        variants = [ref_over, {}, {"disp_max": 2e-3}, {"disp_max": 4e-3}, {"solver_tol": 1e-4},
                    {"solver_tol": 1e-8}]
        errs = [run_case("error", start=start, window=window, overrides=v, seed=1) for v in variants]
        ref = errs[0]
        lines += ["", f"Speed against error: N = 500, phi 0.76, sigma = 10, window strain {start:g}-"
                  f"{start + window:g} after a common prefix, outputs every 0.01. Reference: disp_max 2.5e-4, tol "
                  "1e-10. Deviations of window means include the chaotic divergence of trajectories, so they bound "
                  "the discretisation error from above.", "",
                  "| settings | steps | CPU s | mean viscosity | deviation | mean z | deviation |",
                  "|---|---|---|---|---|---|---|"]
        for e in errs:
            name = (", ".join(f"{k}={v:g}" for k, v in e["overrides"].items())
                    or "defaults (disp_max 1e-3, tol 1e-6)")
            dv = e["mean_viscosity"] / ref["mean_viscosity"] - 1.0
            dz = e["mean_z"] - ref["mean_z"]
            lines.append(f"| {name} | {e['steps']} | {e['seconds']:.1f} | {e['mean_viscosity']:.3f} | {dv:+.2%} | "
                         f"{e['mean_z']:.3f} | {dz:+.3f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    out = args.out or (None if args.speed_only else str(ROOT / "docs" / "performance_refsim.md"))
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text)


if __name__ == "__main__":
    main()
