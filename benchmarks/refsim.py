"""Benchmark of reference_sim: CPU per strain, where it goes, and speed against error.

Usage: python benchmarks/refsim.py [--quick] [--speed-only] [--n500] [--baseline DIR] [--rounds R] [--out FILE]
       python benchmarks/refsim.py --profile [--baseline DIR] [--out FILE]

Every case runs in its own subprocess, so that its peak RSS is its own. Times are CPU seconds of that process
(user + sys; the machine is shared). Speed: after a warm-up strain, CPU per strain of the step loop for about
``seconds`` of CPU, next to scipy's SuperLU factorisation plus solve of the step's two right-hand sides at the same
configuration (what a factorise-every-step scipy code pays per step for the solve alone). ``--baseline DIR`` also
times the reference_sim package found in DIR (``git archive OLD reference_sim | tar -x -C DIR``), alternating with
the current one case by case, ``--rounds`` times each (medians reported). ``--speed-only`` skips the
speed-against-error runs and writes the fragment only to an explicit ``--out``; ``--n500`` keeps the N = 500 rows.

``--profile``: where the CPU of ``cfntool simulate``'s loop goes (steps, neighbour rebuilds, the outputs' resistance
problem, Frame conversion, H5MD writing), per strain unit over strain 1.0-1.2 of the LF-DEM-generated N = 500
configuration at sigma = 10, and the cost of each kernel of a step at that state; with ``--baseline`` for that
package too, from its own prefix.

Speed against error: N = 500 at phi 0.76 (the LF-DEM-generated oracle configuration), sigma = 10, and sigma = 1
and 30 for the defaults, the options and LF-DEM's scheme. A common prefix to strain 1 with the defaults, then, from
16 states 0.05 strain apart (strain 1-1.75; 8 gave means that moved by 0.2 % from one start set to the next), a window
of 0.02 strain with outputs every 0.002 for each setting. That is short enough for the
trajectories to stay together (the finest settings converge onto each other), so the deviations from the reference
(explicit Euler at disp_max 1e-3/32, PCG tol 1e-10) are the discretisation error of each setting; where a window
holds a bifurcation (a contact that slides in one run and holds in the other: the deviation jumps mid-window, for
every coarse setting alike) it adds a deviation of either sign, so the table gives the mean over the starts with its
standard error.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "tests" / "fixtures" / "validation" / "D2N500VF0.76Bidi1.4_0.5Square_1_.dat"
SPACING = 0.05  # strain between the starts of the error windows
REFERENCE = {"integrator": "euler", "disp_max": 1e-3 / 32, "solver_tol": 1e-10}
ERROR_VARIANTS = [  # (label, overrides); the first is the reference
    ("reference: euler, disp_max 3.1e-5, tol 1e-10", REFERENCE),
    ("euler, disp_max 6.3e-5, tol 1e-10 (convergence check)", {"integrator": "euler", "disp_max": 1e-3 / 16,
                                                                 "solver_tol": 1e-10}),
    ("**defaults** (implicit_springs, theta 0.75, disp_max 1e-3, tol 3e-3, one solve at the predicted rate; 2D: no "
     "sliding speed in the dt rule, re-sticking)", {}),
    ("implicit_springs, F_I and F_P solved apart, each to tol (`rate_solve=split`, the solve before 2026-12-18)",
     {"rate_solve": "split"}),
    ("implicit_springs without re-sticking (`restick=false`)", {"restick": False}),
    ("the previous defaults: the sliding contacts' speed in the dt rule, no re-sticking (`dt_sliding=current`)",
     {"dt_sliding": "current"}),
    ("implicit_springs, disp_max 5e-4", {"disp_max": 5e-4}),
    ("implicit_springs, disp_max 1.25e-3", {"disp_max": 1.25e-3}),
    ("implicit_springs, disp_max 1.5e-3", {"disp_max": 1.5e-3}),
    ("implicit_springs, disp_max 2e-3", {"disp_max": 2e-3}),
    ("implicit_springs, theta 1 (backward Euler springs), tol 1e-6 (the default before theta 0.75)",
     {"spring_theta": 1.0, "solver_tol": 1e-6}),
    ("implicit_springs, theta 0.5 (trapezoidal springs)", {"spring_theta": 0.5}),
    ("implicit_springs, tol 1e-6", {"solver_tol": 1e-6}),
    ("implicit_springs, tol 1e-3 (the default before 2026-12-18)", {"solver_tol": 1e-3}),
    ("implicit_springs, tol 1e-2", {"solver_tol": 1e-2}),
    ("euler, disp_max 1e-3, tol 1e-6 (the step's own sliding speed in the dt rule)", {"integrator": "euler"}),
    ("euler with LF-DEM's dt rule (`dt_sliding=previous`: LF-DEM's scheme), disp_max 1e-3, tol 1e-6",
     {"integrator": "euler", "dt_sliding": "previous"}),
    ("euler, disp_max 5e-4", {"integrator": "euler", "disp_max": 5e-4}),
    ("euler, disp_max 2.5e-4", {"integrator": "euler", "disp_max": 2.5e-4}),
]
OTHER_SIGMA_ROWS = (0, 2, 3, 4, 5, 7, 8, 10, 13, 15, 16)  # sigma = 1 and 30: reference, defaults, options, larger
# steps, the previous tolerance, Euler with either dt rule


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


def case_speed(n: int, phi: float, sigma: float, warm: float, seconds: float, seed: int, superlu: bool = True,
               overrides: dict | None = None) -> dict:
    """CPU per strain and steps/s after a warm-up strain (contacts formed), over about ``seconds`` of stepping."""
    from reference_sim import Params, Simulation, random_configuration
    from reference_sim import integrator as itg

    t0 = time.perf_counter()
    cfg = random_configuration(n, phi, seed=seed)
    sim = Simulation(cfg, Params.preset("lfdem", control="stress", target=sigma, **(overrides or {})))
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
    scheme = getattr(sim.params, "integrator", "euler")  # a baseline package may predate the choice
    return {"n": n, "phi": phi, "sigma": sigma, "integrator": scheme, "steps": steps, "seconds": el,
            "steps_per_s": steps / el, "cpu_per_strain": el / (sim.strain - g0),
            "steps_per_strain": steps / (sim.strain - g0),
            "pcg_its_per_solve": (st["pcg_iterations"] - st0["pcg_iterations"]) / max(solves, 1),
            "factorizations_per_step": (st["factorizations"] - st0["factorizations"]) / max(steps, 1),
            "superlu_ms": _superlu_ms(sim) if superlu else float("nan"), "l_blocks": st["l_blocks"],
            "pairs": st["pairs"],
            "z": 2.0 * ev["contacts"]["total"] / n, "viscosity": ev["viscosity"], "warmup_s": t_warm,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def case_starts(directory: str, sigma: float, first: float, spacing: float, count: int) -> dict:
    """The common prefix of the error runs: checkpoints at ``first``, ``first + spacing``, ... (defaults)."""
    from reference_sim import Params, Simulation, read_lfdem_config

    sim = Simulation(read_lfdem_config(CONFIG), Params.preset("lfdem", control="stress", target=sigma))
    paths = []
    for k in range(count):
        sim.advance_to(first + k * spacing)
        paths.append(str(Path(directory) / f"start_{k}.npz"))
        sim.save_checkpoint(paths[-1])
    return {"starts": paths}


def case_error(starts: list[str], window: float, every: float, overrides: dict) -> dict:
    """Per start: viscosity and z at every ``every`` over ``window`` strain, with steps and CPU seconds (2D or 3D
    checkpoints)."""
    from reference_sim.dimension import load_checkpoint

    warm = load_checkpoint(starts[0])  # numba's kernels loaded (or compiled) before any timing
    warm.params = warm.params.replace(**overrides)
    for _ in warm.run(strain=every, output_strain=every):
        pass
    runs = []
    for path in starts:
        sim = load_checkpoint(path)
        sim.params = sim.params.replace(**overrides)
        visc, z = [], []
        t = time.process_time()
        s0 = sim.step
        for snap in sim.run(strain=window, output_strain=every):
            visc.append(snap.viscosity)
            z.append(2.0 * snap.contact_counts["total"] / snap.radii.size)
        runs.append({"viscosity": visc[1:], "z": z[1:], "seconds": time.process_time() - t, "steps": sim.step - s0})
    return {"overrides": overrides, "window": window, "runs": runs}


def case_profile(window: float) -> dict:
    """CPU per strain of the parts of run_to_h5md's loop, from a state at strain 1 (prefix made here)."""
    import numpy as np

    from cfntool_plugins.h5md import H5MDWriter
    from cfntool_plugins.refsim import snapshot_to_frame
    from reference_sim import Params, Simulation, read_lfdem_config
    from reference_sim import integrator as itg
    from reference_sim.forces import loads, relative_surface_velocity, update_pairs
    from reference_sim.neighbours import find_pairs
    from reference_sim.resistance import assemble
    from reference_sim.solver import factorize, matvec, precondition
    from reference_sim.stress import xy_stress

    sim = Simulation(read_lfdem_config(CONFIG), Params.preset("lfdem", control="stress", target=10.0))
    sim.advance_to(1.0)
    for _ in sim.run(strain=0.001, output_strain=0.01):  # every kernel loaded before timing
        pass
    cpu = time.process_time
    parts = dict.fromkeys(("steps", "rebuilds", "evaluate", "frame", "write"), 0.0)
    st0, s0, g0, rebuilds = dict(sim.stats), sim.step, sim.strain, 0
    frames = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(1, int(round(window / 0.01)) + 1):
            t = cpu()
            while (status := sim._advance(g0 + 0.01 * k)) != itg.ST_OUTPUT:
                if status == itg.ST_REBUILD:
                    t2 = cpu()
                    sim._rebuild()
                    parts["rebuilds"] += cpu() - t2
                    parts["steps"] -= cpu() - t2
                    rebuilds += 1
                elif status != itg.ST_CHUNK:
                    sim._raise(status)
            parts["steps"] += cpu() - t
            t = cpu()
            snap = sim.snapshot()
            parts["evaluate"] += cpu() - t
            t = cpu()
            frames.append(snapshot_to_frame(snap, k))
            parts["frame"] += cpu() - t
        # writing in steady state: the window's frames 10 times over (dataset creation amortised as in a long run)
        t = cpu()
        with H5MDWriter(Path(tmp) / "p.h5md") as writer:
            for _ in range(10):
                for frame in frames:
                    writer.write(frame)
        parts["write"] = (cpu() - t) / 10
    strain = sim.strain - g0
    st = sim.stats
    steps = sim.step - s0
    out = {"per_strain": {k: v / strain for k, v in parts.items()}, "steps_per_strain": steps / strain,
           "rebuilds_per_strain": rebuilds / strain, "integrator": getattr(sim.params, "integrator", "euler"),
           "pcg_its_per_solve": (st["pcg_iterations"] - st0["pcg_iterations"]) / (st["solves"] - st0["solves"]),
           "factorizations_per_step": (st["factorizations"] - st0["factorizations"]) / steps}
    # kernels at this state, ms per call (median of 5 batches)
    c, p = sim.chol, sim.params
    prm, _ = sim._prm()
    _, z, pp, ap, _, _, fl = sim._workspace()

    def ms(fn, reps=100):
        fn()
        times = []
        for _ in range(5):
            t = cpu()
            for _ in range(reps):
                fn()
            times.append((cpu() - t) / reps * 1e3)
        return float(np.median(times))

    out["kernels_ms"] = {
        "assemble R": ms(lambda: assemble(sim.radii, p.sd_coeff, sim.pi, sim.pj, sim.nvec, sim.pc, sim.mode, c.iperm,
                                          c.slot, c.trans, c.diag, c.off)),
        "loads": ms(lambda: loads(sim.radii, sim.pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg, sim.pc,
                                  sim.mode, sim.frep, sim.fspring, fl)),
        "factorisation": ms(lambda: factorize(sim.n, c.t0, c.diag, c.off, c.rowptr, c.col, c.parent, c.colptr,
                                              c.lrow, c.lval, c.dinv, prm[itg.P_DROP], c.pcolptr, c.prow, c.pval,
                                              prm[itg.P_INCOMPLETE] > 0.0), 20),
        "PCG iteration, 2 lanes (preconditioner + matvec)": ms(lambda: (
            precondition(sim.n, c.pcolptr, c.prow, c.pval, c.dinv, z, True),
            matvec(sim.n, c.diag, c.off, c.rowptr, c.col, pp, ap, True))),
        "xy stress (shear rate)": ms(lambda: xy_stress(sim.pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg,
                                                       sim.pc, sim.mode, sim.frep, sim.fspring, sim.qp, sim.qi)),
        "sliding speeds": ms(lambda: relative_surface_velocity(sim.pos, sim.radii, sim.ly, sim.sv[itg.V_GAMMA],
                                                               sim.pi, sim.pj, sim.nvec, sim.kimg, sim.state,
                                                               sim.vel, sim.omega, sim.wrel)),
        "pair update (dt = 0)": ms(lambda: update_pairs(
            sim.pos, sim.radii, sim.lx, sim.ly, sim.shear_offset, sim.pi, sim.pj, sim.sc, sim.nvec, sim.rr, sim.hh,
            sim.kimg, sim.state, sim.xi, sim.wrel, 0.0, p.lub_max_gap, p.lub_reduce_parameter, p.repulsive_length,
            sim.kn, sim.kt, p.mu, p.mu_d, p.contact_relaxation_time, sim.pc, sim.mode, sim.frep, sim.fspring,
            False)),
        "cell-list search (rebuild)": ms(lambda: find_pairs(sim.pos, sim.radii, sim.lx, sim.ly, sim.shear_offset,
                                                            p.lub_max_gap, p.skin), 10),
        "Python call of the step loop (no step)": ms(lambda: sim._advance(sim.strain - 1.0), 1000),
    }
    return out


def profile_lines(rows: list[tuple[str, dict]]) -> list[str]:
    names = [n for n, _ in rows]
    lines = ["| CPU s per strain | " + " | ".join(names) + " |", "|---|" + "---|" * len(rows)]
    labels = {"steps": "time steps", "rebuilds": "neighbour-list rebuilds", "evaluate": "outputs: resistance problem",
              "frame": "outputs: Snapshot to Frame", "write": "outputs: H5MD writing (steady state)"}
    for key, label in labels.items():
        lines.append(f"| {label} | " + " | ".join(f"{r['per_strain'][key]:.2f}" for _, r in rows) + " |")
    lines.append("| **total** | " + " | ".join(f"**{sum(r['per_strain'].values()):.2f}**" for _, r in rows) + " |")
    for key, label, fmt in (("steps_per_strain", "steps per strain", "{:.0f}"),
                            ("rebuilds_per_strain", "rebuilds per strain", "{:.0f}"),
                            ("pcg_its_per_solve", "PCG iterations per solve", "{:.2f}"),
                            ("factorizations_per_step", "factorisations per step", "{:.3f}")):
        lines.append(f"| {label} | " + " | ".join(fmt.format(r[key]) for _, r in rows) + " |")
    lines.append("| ms per step | " + " | ".join(
        f"{1e3 * r['per_strain']['steps'] / r['steps_per_strain']:.3f}" for _, r in rows) + " |")
    lines += ["", f"| kernel at that state ({names[0]}), ms per call | |", "|---|---|"]
    lines += [f"| {key} | {value:.4f} |" for key, value in rows[0][1]["kernels_ms"].items()]
    return lines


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
    for n, sigma, warm, overrides in cases:
        spec = {"n": n, "phi": 0.76, "sigma": sigma, "warm": warm, "seconds": secs, "seed": 1}
        runs, base = [], []
        for _ in range(rounds):
            runs.append(run_case("speed", overrides=overrides, **spec))
            if baseline and not overrides:
                base.append(run_case("speed", package_dir=baseline, superlu=False, **spec))
        res = dict(runs[-1])
        for k in ("steps_per_s", "cpu_per_strain", "superlu_ms"):
            res[k] = _median([r[k] for r in runs])
        res["all_cpu_per_strain"] = [round(r["cpu_per_strain"], 2) for r in runs]
        if base:
            res["baseline_cpu_per_strain"] = _median([r["cpu_per_strain"] for r in base])
            res["all_baseline_cpu_per_strain"] = [round(r["cpu_per_strain"], 2) for r in base]
        rows.append(res)
        extra = (f", baseline {res['baseline_cpu_per_strain']:.2f} CPU s/strain {res['all_baseline_cpu_per_strain']}"
                 if base else "")
        print(f"N={n} sigma={sigma} {res['integrator']}: {res['cpu_per_strain']:.2f} CPU s/strain "
              f"{res['all_cpu_per_strain']}, {res['steps_per_s']:.0f} steps/s, SuperLU {res['superlu_ms']:.2f} ms, "
              f"peak {res['peak_rss_mb']:.0f} MB{extra}", flush=True)
    return rows


def speed_table(speed: list[dict], baseline: str | None) -> list[str]:
    head = ("| N | sigma | integrator | CPU s/strain | steps/strain | steps/s | ms/step | SuperLU ms/step | ratio | "
            "PCG its/solve | factorisations/step | z | peak RSS MB |")
    sep = "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    if baseline:
        head += " baseline CPU s/strain | speed-up |"
        sep += "---|---|"
    lines = [head, sep]
    for r in speed:
        ms = 1e3 / r["steps_per_s"]
        line = (f"| {r['n']} | {r['sigma']:g} | {r['integrator']} | {r['cpu_per_strain']:.2f} | "
                f"{r['steps_per_strain']:.0f} | {r['steps_per_s']:.0f} | {ms:.2f} | {r['superlu_ms']:.2f} | "
                f"{r['superlu_ms'] / ms:.1f}x | {r['pcg_its_per_solve']:.2f} | {r['factorizations_per_step']:.3f} | "
                f"{r['z']:.2f} | {r['peak_rss_mb']:.0f} |")
        if baseline:
            b = r.get("baseline_cpu_per_strain")
            line += f" {b:.2f} | {b / r['cpu_per_strain']:.2f}x |" if b else " | |"
        lines.append(line)
    return lines


def error_table(window: float, every: float, count: int, sigma: float, variants: list,
                starts: list[str] | None = None) -> list[str]:
    """Speed against error at ``sigma``, deterministic windows from common states (see the module docstring);
    ``starts``: checkpoints to start from instead of the 2D prefix (benchmarks/refsim_3d.py)."""
    import numpy as np

    with tempfile.TemporaryDirectory(prefix="refsim_err_") as tmp:
        if starts is None:
            starts = run_case("starts", directory=tmp, sigma=sigma, first=1.0, spacing=SPACING,
                              count=count)["starts"]
        results = [(label, run_case("error", starts=starts, window=window, every=every, overrides=over))
                   for label, over in variants]
    ref = results[0][1]["runs"]
    lines = [f"| sigma = {sigma:g}: settings | steps/strain | CPU s/strain | mean viscosity deviation ± SE "
             "(per start) | frame by frame | mean z deviation |", "|---|---|---|---|---|---|"]
    for label, res in results:
        runs = res["runs"]
        dv = [np.mean(r["viscosity"]) / np.mean(q["viscosity"]) - 1.0 for r, q in zip(runs, ref, strict=True)]
        se = np.std(dv, ddof=1) / np.sqrt(len(dv)) if len(dv) > 1 else float("nan")
        frame = np.mean([np.abs(np.array(r["viscosity"]) / np.array(q["viscosity"]) - 1.0)
                         for r, q in zip(runs, ref, strict=True)])
        dz = [np.mean(r["z"]) / np.mean(q["z"]) - 1.0 for r, q in zip(runs, ref, strict=True)]
        strain = window * len(runs)
        lines.append(f"| {label} | {sum(r['steps'] for r in runs) / strain:.0f} | "
                     f"{sum(r['seconds'] for r in runs) / strain:.1f} | {np.mean(dv):+.2%} ± {se:.2%} "
                     f"({', '.join(f'{d:+.2%}' for d in dv)}) | {frame:.2%} | {np.mean(dz):+.2%} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (a few minutes in all)")
    ap.add_argument("--speed-only", action="store_true", help="no speed-against-error runs")
    ap.add_argument("--n500", action="store_true", help="only the N = 500 speed rows")
    ap.add_argument("--baseline", help="directory holding another reference_sim package to time alongside")
    ap.add_argument("--rounds", type=int, default=1, help="repetitions of each speed case (medians reported)")
    ap.add_argument("--out", help="markdown fragment (default docs/performance_refsim.md for a full run; '-' for none)")
    ap.add_argument("--profile", action="store_true", help="only the CPU breakdown of the simulate loop")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        spec = json.loads(args.case)
        kind = spec.pop("kind")
        cases = {"speed": case_speed, "starts": case_starts, "error": case_error, "profile": case_profile}
        print(json.dumps(cases[kind](**spec)))
        return
    q = args.quick
    secs = 4.0 if q else 15.0
    header = machine()
    print(header)
    if args.profile:
        rows = [("current", run_case("profile", window=0.2))]
        if args.baseline:
            rows.append((f"baseline {args.baseline}", run_case("profile", package_dir=args.baseline, window=0.2)))
        text = "\n".join(["Measured with `python benchmarks/refsim.py --profile"
                          + (f" --baseline {args.baseline}" if args.baseline else "")
                          + f"` on: {header}, {time.strftime('%Y-%m-%d')}.", "", *profile_lines(rows)]) + "\n"
        print(text)
        if args.out and args.out != "-":
            Path(args.out).write_text(text)
        return
    euler = {"integrator": "euler"}
    cases = ((500, 1.0, 0.05, {}), (500, 1.0, 0.05, euler), (500, 10.0, 0.2, {}), (500, 10.0, 0.2, euler))
    cases += () if args.n500 else ((2000, 10.0, 0.05, {}),)
    speed = speed_rows(cases, secs, args.baseline, max(1, args.rounds))
    flags = "".join(f" --{k}" for k in ("quick", "speed_only", "n500") if getattr(args, k)).replace("_", "-")
    if args.baseline:
        flags += f" --baseline {args.baseline}"
    if args.rounds > 1:
        flags += f" --rounds {args.rounds}"
    lines = ["## reference_sim (numba LF-DEM, 2D)", "",
             f"Measured with `python benchmarks/refsim.py{flags}` on: {header}, {time.strftime('%Y-%m-%d')}.", "",
             "Stress control, phi = 0.76 (random configuration, seed 1), `lfdem` preset (lambda_D = 0.05, kn = 1e4, "
             "disp_max = 1e-3; PCG tol 3e-3 under implicit springs, 1e-6 under Euler), one core. CPU seconds per "
             "strain of the step loop after a warm-up "
             "strain (no outputs; the whole `cfntool simulate` process, outputs included, is timed against LF-DEM "
             "in [the side-by-side table](#lf-dem-side-by-side)); SuperLU = scipy factorisation + solve of the "
             "step's two right-hand sides at the same configuration (best of 5), the solve alone of a "
             "factorise-every-step scipy code. Times are CPU seconds of the benchmark process (the machine is "
             "shared)."
             + (f" Baseline: the reference_sim package in `{args.baseline}`, run alternately with the current one "
                f"case by case, medians of {max(1, args.rounds)} run(s) each." if args.baseline else ""), ""]
    lines += speed_table(speed, args.baseline)
    if not args.speed_only:
        window, every, count = (0.01, 0.002, 2) if q else (0.02, 0.002, 16)
        lines += ["", "Speed against error: N = 500, phi 0.76 (the LF-DEM-generated oracle configuration), "
                  f"sigma = 10. A common prefix to strain 1 with the defaults; from {count} states {SPACING:g} strain "
                  f"apart, windows of {window:g} strain with outputs every {every:g}. The windows are short enough "
                  "for trajectories to stay together, so the deviations from the reference are the discretisation "
                  "error of each setting (the convergence-check row shows the reference's own error), except where "
                  "a window holds a bifurcation (a contact that slides in one run and holds in the other; the "
                  "deviation then jumps mid-window for every coarse setting alike, either way): hence the mean "
                  "over the starts with its standard error. Deviations of the window means of viscosity and z "
                  "(each start's viscosity deviation in brackets), and the mean frame-by-frame |deviation| of the "
                  "viscosity. At sigma = 1 and 30 the defaults, the larger steps and LF-DEM's scheme.", ""]
        lines += error_table(window, every, count, 10.0, ERROR_VARIANTS)
        for sigma in (1.0, 30.0):
            lines += ["", *error_table(window, every, count, sigma, [ERROR_VARIANTS[i] for i in OTHER_SIGMA_ROWS])]
    text = "\n".join(lines) + "\n"
    print(text)
    out = args.out or (None if args.speed_only else str(ROOT / "docs" / "performance_refsim.md"))
    out = None if out == "-" else out
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text)


if __name__ == "__main__":
    main()
