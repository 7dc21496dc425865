"""LF-DEM and ``cfntool simulate`` side by side: the same configuration and parameters, one thread each.

Usage: python benchmarks/lfdem_side_by_side.py [--lfdem PATH] [--sigma 1 10 30] [--strain L] [--from-strain S]
       [--dim 2|3] [--config FILE | --n N --phi PHI --seed SEED] [--nice N] [--set KEY=VALUE ...]
       [--variant KEY=VALUE[,KEY=VALUE] ...] [--rounds R] [--beside] [--json FILE] [--out FILE]
       python benchmarks/lfdem_side_by_side.py --summarise-lfdem DIR [DIR ...] [--from-strain S]
       python benchmarks/lfdem_side_by_side.py --pool JSON [JSON ...] [--out FILE]

For each target stress sigma both programs shear the configuration (default: the LF-DEM-generated N = 500, phi 0.76
oracle configuration) from strain 0 to L under stress control, with LF-DEM's default parameters (reference_sim's
preset ``lfdem``: lambda_D 0.05, kn 1e4, kt 0.5 kn, mu 1, t_c 1e-3, disp_max 1e-3, explicit Euler) and outputs every
0.01 strain: ``LF_DEM -s SIGMAr CONFIG PARAMS`` with OMP_THREAD_LIMIT=1 (CHOLMOD otherwise starts 4 threads) and
``cfntool simulate --preset lfdem --config CONFIG --stress SIGMA --strain L`` with NUMBA_NUM_THREADS=1, each its own
subprocess. CPU per strain is user + sys CPU of the whole process (os.wait4) over L. Steps per strain, viscosity,
shear rate, z = 2 contacts / N and the sliding fraction (sliding / frictional contacts) are taken over the frames
with strain >= S, with standard errors from 5 batch means. LF-DEM's frames are read with cfntool's lfdem reader:
its printed states undercount sliding contacts (docs/formats.md), cfntool's are the state before the output.

The LF-DEM measurement is stored in ``--json`` (default benchmarks/lfdem_side_by_side.json, with date, machine and
command), with cfntool's median runs beside it. Without ``--lfdem`` only cfntool runs, and the table quotes that
stored measurement.

One trajectory is not the programs' ratio: over a short run a trajectory's CPU per strain follows the rheology it
happens to pass through (the step follows the particles' speeds). Two cfntool trajectories of the oracle
configuration that part at round-off level took 14 992 and 16 880 steps over strain 0-1.5 (viscosity 356 and 479
over 1-1.5). ``--pool`` combines the records of several trajectories (``--seed 2``, ``3``, ... each with its own
``--json``) into both programs' mean CPU per strain and the ratio of the means.

``--dim 3``: the same in 3D, from a configuration written by cfntool (LF-DEM's own generator aborts in 3D):
``random_configuration_3d(--n, --phi, --seed)`` (default N = 500, phi 0.55, seed 1) in LF-DEM's format
(``write_lfdem_config_3d``), read by both programs; its SHA-256 is stored with the measurement
(benchmarks/lfdem_side_by_side_3d.json, fragment docs/performance_refsim_lfdem_3d.md) and checked when it is
quoted. ``--beside`` runs cfntool's rounds on the second core while LF-DEM runs, until it ends, and reports their
median: the two programs then share the hour's load, which moves one process's CPU by 15 % here (LF-DEM's more than
cfntool's), and the ratio is not that of a quiet hour against a busy one. In 2D, ``--n``/``--phi`` likewise replace
the default configuration by a random one. Each ``--variant``
is a cfntool run with more overrides, in a column of its own (e.g. ``--variant integrator=euler --variant
integrator=implicit_springs``).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import hashlib
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "tests" / "fixtures" / "validation" / "D2N500VF0.76Bidi1.4_0.5Square_1_.dat"
STORE = Path(__file__).with_suffix(".json")
STORE_3D = STORE.with_name(STORE.stem + "_3d.json")
RANDOM = {2: (500, 0.76), 3: (500, 0.55)}  # dim -> (N, phi) of a random configuration, unless --n / --phi
STATISTICS = ("viscosity", "shear_rate", "z", "sliding", "sliding_before_output")  # summarise(), where present
BEFORE_OUTPUT_LOG = "before_output.log"  # an instrumented LF-DEM's stderr (before_output_sliding)
ONE_THREAD = {"OMP_THREAD_LIMIT": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}


def lfdem_parameters(strain: float) -> str:
    """LF-DEM's parameter file for reference_sim's preset ``lfdem`` (stress control; outputs every 0.01 strain)."""
    from reference_sim import Params

    p = Params.preset("lfdem")
    return "\n".join([
        "integration_method = 0;", f"disp_max = {p.disp_max:g};", "lubrication_model = tangential;",
        f"lub_max_gap = {p.lub_max_gap:g};", f"lub_reduce_parameter = {p.lub_reduce_parameter:g};",
        f"sd_coeff = {p.sd_coeff:g};", "friction_model = 1;", f"mu_static = {p.mu:g};", "mu_dynamic = -1;",
        f"kn = {p.kn:g}r;", f"kt = {p.kt_ratio:g}kn;", f"contact_relaxation_time = {p.contact_relaxation_time:g}r;",
        "contact_relaxation_time_tan = -1r;", f"repulsive_length = {p.repulsive_length:g};",
        "repulsive_max_length = -1;", "interaction_range = -1;", f"time_end = {strain:g}h;",
        "time_interval_output_data = 1e-2h;", "time_interval_output_config = 1e-2h;", "out_data_particle = true;",
        "out_data_interaction = true;", "origin_zero_flow = true;", ""])


def run_child(cmd: list[str], cwd: Path, nice: int, write_bytecode: bool = False) -> float:
    """Run ``cmd`` (one thread) and return its user + sys CPU seconds; raises if it fails. ``write_bytecode``: let
    Python cache the modules' bytecode even where PYTHONDONTWRITEBYTECODE is set."""
    full = (["nice", "-n", str(nice)] if nice else []) + cmd
    env = {**os.environ, **ONE_THREAD}
    if write_bytecode:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    with open(cwd / "stdout.log", "w") as out:
        proc = subprocess.Popen(full, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        tail = (cwd / "stdout.log").read_text()[-2000:]
        raise RuntimeError(f"{shlex.join(full)} failed ({proc.returncode}):\n{tail}")
    return usage.ru_utime + usage.ru_stime


def batch_stats(values: np.ndarray, batches: int = 5) -> tuple[float, float]:
    """Mean and standard error from ``batches`` contiguous batch means (correlated samples)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size < batches:
        return (float(v.mean()) if v.size else math.nan), math.nan
    means = [b.mean() for b in np.array_split(v, batches)]
    return float(np.mean(means)), float(np.std(means, ddof=1) / math.sqrt(batches))


def frame_table(frames, counts) -> dict[str, np.ndarray]:
    """Per frame: strain, shear rate, viscosity, z, sliding fraction; ``counts(frame)`` = (frictional, sliding)."""
    rows = []
    for f in frames:
        frictional, sliding = counts(f)
        rows.append((f.strain, f.observables["shear_rate"], f.observables["viscosity"],
                     2.0 * len(f.contacts) / f.n, sliding / frictional if frictional else math.nan))
    a = np.array(rows, float).reshape(-1, 5)
    return {k: a[:, i] for i, k in enumerate(("strain", "shear_rate", "viscosity", "z", "sliding"))}


def summarise(table: dict[str, np.ndarray], start: float) -> dict[str, object]:
    """Frames, strain window and batch statistics of the frames at strain >= ``start``; ValueError, saying where the
    output ends, when there are none (a run still short of ``start``, or one that wrote no complete frame)."""
    keep = table["strain"] >= start - 1e-9
    if not keep.any():
        ends = f"its last frame is at strain {table['strain'].max():g}" if table["strain"].size else "no complete frame"
        raise ValueError(f"no frame at strain >= {start:g} to average: {ends}")
    out: dict[str, object] = {"frames": int(keep.sum()), "window": [float(table["strain"][keep].min()),
                                                                     float(table["strain"][keep].max())]}
    for k in STATISTICS:
        if k in table:
            out[k] = batch_stats(table[k][keep])
    return out


def combine(parts: list[dict[str, object]]) -> dict[str, object]:
    """summarise() of several independent trajectories as one: means weighted by their frame counts, standard
    errors combined in quadrature with the same weights."""
    w = np.array([p["frames"] for p in parts], float)
    w /= w.sum()
    out: dict[str, object] = {"frames": int(sum(p["frames"] for p in parts)), "trajectories": len(parts),
                              "strain_units": float(sum(p["window"][1] - p["window"][0] for p in parts))}
    for k in STATISTICS:
        if not all(k in p for p in parts):
            continue
        means, ses = np.array([p[k] for p in parts], float).T
        out[k] = (float(w @ means), float(math.sqrt(w ** 2 @ ses ** 2)))
    return out


def before_output_sliding(work: Path, strains: np.ndarray) -> np.ndarray | None:
    """The sliding fraction of the state before each output frame at ``strains``, from the BEFORE_OUTPUT lines
    ('BEFORE_OUTPUT strain contacts sliding') an instrumented LF-DEM wrote to ``work``/before_output.log
    (docs/validation.md, Faithfulness); None where there is no such log."""
    log = work / BEFORE_OUTPUT_LOG
    if not log.exists():
        return None
    fractions: dict[float, float] = {}
    for number, line in enumerate(log.read_text().splitlines(), 1):
        if not line.startswith("BEFORE_OUTPUT"):
            continue
        fields = line.split()
        if len(fields) != 4:
            raise SystemExit(f"{log}:{number}: expected 'BEFORE_OUTPUT strain contacts sliding', got {line!r}")
        contacts, sliding = int(fields[2]), int(fields[3])
        fractions[round(float(fields[1]), 6)] = sliding / contacts if contacts else math.nan
    missing = [s for s in strains if round(float(s), 6) not in fractions]
    if missing:
        raise SystemExit(f"{log}: no BEFORE_OUTPUT line at strain {missing[0]:g} ({len(missing)} frames without one)")
    return np.array([fractions[round(float(s), 6)] for s in strains])


def particle_output(work: Path) -> Path:
    """The one par_*.dat (LF-DEM's particle output) in ``work``; SystemExit naming what is there otherwise."""
    found = sorted(work.glob("par_*.dat"))
    if len(found) != 1:
        raise SystemExit(f"{work}: expected one LF-DEM particle output par_*.dat, found "
                         + (", ".join(p.name for p in found) if found else "none"))
    return found[0]


def lfdem_output_table(work: Path) -> dict[str, np.ndarray]:
    """frame_table of the LF-DEM output in ``work`` (par_ with int_ and data_), up to its last complete frame: a run
    stopped early (killed) leaves a cut last frame, which is reported on stderr and left out. With an instrumented
    LF-DEM's before_output.log, also the sliding fraction before each output (``sliding_before_output``)."""
    import cfntool

    def complete(traj):
        read = 0
        try:
            for f in traj:
                yield f
                read += 1
        except cfntool.InputError as exc:
            print(f"{work}: frames after the first {read} left out: {exc}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reader's caution about LF-DEM's printed sliding states
        traj = cfntool.open(str(particle_output(work)))
        table = frame_table(complete(traj), lambda f: (int(np.sum(f.contacts.state >= 2)),
                                                       int(np.sum(f.contacts.state == 3))))
    before = before_output_sliding(work, table["strain"])
    if before is not None:
        table["sliding_before_output"] = before
    return table


def run_lfdem(lfdem: str, sigma: float, strain: float, start: float, config: Path, nice: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="lfdem_") as tmp:
        work = Path(tmp)
        shutil.copy(config, work / "init.dat")
        (work / "lfdem.txt").write_text(lfdem_parameters(strain))
        cmd = [str(Path(lfdem).resolve()), "-s", f"{sigma:g}r", "init.dat", "lfdem.txt"]
        cpu = run_child(cmd, work, nice)
        steps_line = next(work.glob("t_*.dat")).read_text().splitlines()[1].split()
        total_steps, steps_from_1 = int(steps_line[3]), int(steps_line[4])
        table = lfdem_output_table(work)
    end = float(table["strain"].max())
    # LF-DEM counts the steps from the first output past strain 1 (t_ file): use them when the window starts there
    if start >= 1.0 and end > 1.0 and steps_from_1 > 0:
        first = float(table["strain"][table["strain"] > 1.0].min())
        steps_per_strain = steps_from_1 / (end - first)
    else:
        steps_per_strain = total_steps / end
    return {"sigma": sigma, "strain": end, "cpu_s": cpu, "cpu_per_strain": cpu / end,
            "steps_per_strain": steps_per_strain, "command": shlex.join(["OMP_THREAD_LIMIT=1"] + cmd),
            **summarise(table, start)}


def run_cfntool(sigma: float, strain: float, start: float, config: Path, nice: int, sets: list[str],
                shown: str | None = None) -> dict:
    """cfntool's run; ``shown`` names the configuration in the recorded command (default: its path)."""
    import cfntool

    with tempfile.TemporaryDirectory(prefix="cfntool_") as tmp:
        work = Path(tmp)
        base = [sys.executable, "-c", "from cfntool.cli import main; main()", "simulate", "--preset", "lfdem",
                "--config", str(config), "--stress", f"{sigma:g}", "--output-strain", "0.01", "--quiet", "--no-resume"]
        base += [a for s in sets for a in ("--set", s)]
        # the warm-up fills numba's cache and Python's bytecode cache, as an installed package has them (where
        # PYTHONDONTWRITEBYTECODE is set, an edited checkout would otherwise recompile its sources in every run)
        warm = run_child(base + ["--strain", "0.001", "--out", "warm.h5md"], work, nice, write_bytecode=True)
        cpu = run_child(base + ["--strain", f"{strain:g}", "--out", "run.h5md"], work, nice)
        traj = cfntool.open(str(work / "run.h5md"))
        table = frame_table(traj, lambda f: (int(f.observables["contact_count"][1] + f.observables["contact_count"][2]),
                                             int(f.observables["contact_count"][2])))
        steps = np.array([f.observables["steps"] for f in traj], float)
    keep = table["strain"] >= start - 1e-9
    window = table["strain"][keep]
    # steps over what LF-DEM counts (run_lfdem): the window when it starts at strain 1 or later, else the whole run
    steps_per_strain = (steps[keep][1:].sum() / (window.max() - window.min()) if start >= 1.0
                        else steps.sum() / table["strain"].max())
    cmd = ["cfntool"] + [shown if a == str(config) and shown else a for a in base[3:]]
    cmd += ["--strain", f"{strain:g}", "--out", "run.h5md"]
    return {"sigma": sigma, "strain": float(table["strain"].max()), "cpu_s": cpu, "startup_cpu_s": warm,
            "cpu_per_strain": cpu / float(table["strain"].max()),
            "steps_per_strain": float(steps_per_strain),
            "command": shlex.join(["NUMBA_NUM_THREADS=1"] + cmd), **summarise(table, start)}


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    for line in Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").exists() else []:
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    return f"{cpu}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start"


def thousands(x: float) -> str:
    """A count with a space between thousands: 25 094."""
    return f"{x:,.0f}".replace(",", " ")


def pm(stat, digits: int) -> str:
    mean, se = stat
    return f"{mean:.{digits}g}±{se:.2g}" if math.isfinite(se) else f"{mean:.{digits}g}"


def table_lines(lf: dict[float, dict], cf: dict[tuple[float, str], dict]) -> list[str]:
    """One column per cfntool run, keyed (sigma, variant); LF-DEM's run at that sigma beside it."""
    cols = sorted(cf, key=lambda c: c[0])
    lines = ["| | " + " | ".join(f"sigma {s:g}" + (f", {v}" if v else "") for s, v in cols) + " |",
             "|---|" + "---|" * len(cols)]

    def row(name, fn):
        lines.append(f"| {name} | " + " | ".join(fn(c) for c in cols) + " |")

    def lfv(c, fn):
        return fn(lf[c[0]]) if c[0] in lf else "-"

    row("frames averaged (strain window) LF-DEM / cfntool", lambda c: lfv(
        c, lambda r: f"{r['frames']} ({r['window'][0]:.2f}-{r['window'][1]:.2f})") + " / " +
        f"{cf[c]['frames']} ({cf[c]['window'][0]:.2f}-{cf[c]['window'][1]:.2f})")
    row("LF-DEM steps per strain", lambda c: lfv(c, lambda r: thousands(r["steps_per_strain"])))
    row("cfntool steps per strain", lambda c: thousands(cf[c]["steps_per_strain"]))
    row("LF-DEM CPU s per strain (whole process)", lambda c: lfv(c, lambda r: f"{r['cpu_per_strain']:.1f}"))
    row("cfntool CPU s per strain (whole process)", lambda c: f"{cf[c]['cpu_per_strain']:.2f}" + (
        " (median of " + ", ".join(f"{x:.2f}" for x in cf[c]["all_cpu_per_strain"]) + ")"
        if len(cf[c]["all_cpu_per_strain"]) > 1 else ""))
    row("ratio", lambda c: lfv(c, lambda r: f"{r['cpu_per_strain'] / cf[c]['cpu_per_strain']:.1f}x"))
    row("cfntool warm-up run (0.001 strain; it compiles when numba's cache is cold), CPU s",
        lambda c: f"{cf[c]['startup_cpu_s']:.1f}")
    for key, name, digits in (("viscosity", "viscosity", 3), ("shear_rate", "shear rate", 3), ("z", "z", 3),
                              ("sliding", "sliding fraction", 2)):
        row(f"{name} LF-DEM / cfntool", lambda c, k=key, d=digits: lfv(c, lambda r: pm(r[k], d)) + " / " +
            pm(cf[c][k], d))
    row("difference / combined standard error: viscosity, z", lambda c: lfv(
        c, lambda r: ", ".join(f"{separation(r[k], cf[c][k]):.1f}" for k in ("viscosity", "z"))))
    return lines


def median_run(runs: list[dict]) -> dict:
    """The run of median CPU per strain (the lower middle one of an even count), with every run's CPU per strain
    (``all_cpu_per_strain``); the runs are the same trajectory, so only their CPU differs."""
    ranked = sorted(runs, key=lambda r: r["cpu_per_strain"])
    return {**ranked[(len(ranked) - 1) // 2], "all_cpu_per_strain": [r["cpu_per_strain"] for r in runs]}


def pool_lines(records: list[tuple[str, dict]]) -> list[str]:
    """Several trajectories, each a record written by a run with --lfdem (LF-DEM's run and cfntool's median run
    beside it, default variant): per trajectory and stress the CPU and steps per strain of both and their ratio,
    then per stress the mean CPU per strain of each program over the trajectories (standard error from their
    spread) and the ratio of the means. One trajectory's CPU per strain over a short run moves with the rheology it
    happens to go through (steps per strain follow the particles' speeds), so the ratio of one trajectory is not
    the programs' ratio."""
    sigmas = sorted({float(k) for _, r in records for k in r["runs"]})
    lines = ["| trajectory (configuration) | sigma | LF-DEM steps / CPU s per strain | cfntool steps / CPU s per "
             "strain | viscosity LF-DEM / cfntool | ratio |", "|---|---|---|---|---|---|"]
    pooled: dict[float, list[tuple[float, float]]] = {s: [] for s in sigmas}
    for name, rec in records:
        for s in sigmas:
            lf, cf = rec["runs"].get(f"{s:g}"), rec.get("cfntool", {}).get(f"{s:g}")
            if lf is None or cf is None:
                continue
            pooled[s].append((lf["cpu_per_strain"], cf["cpu_per_strain"]))
            lines.append(f"| {name} ({rec['config']}, {rec['date']}) | {s:g} | {thousands(lf['steps_per_strain'])} / "
                         f"{lf['cpu_per_strain']:.1f} | {thousands(cf['steps_per_strain'])} / "
                         f"{cf['cpu_per_strain']:.2f} | {pm(lf['viscosity'], 3)} / {pm(cf['viscosity'], 3)} | "
                         f"{lf['cpu_per_strain'] / cf['cpu_per_strain']:.1f}x |")
    lines += ["", "| sigma | trajectories | LF-DEM mean CPU s per strain | cfntool mean CPU s per strain | ratio of "
              "the means | range of the trajectories' ratios |", "|---|---|---|---|---|---|"]
    for s in sigmas:
        if not pooled[s]:
            continue
        a = np.array(pooled[s])
        n = len(a)
        mean = a.mean(axis=0)
        se = a.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(2, math.nan)
        ratio = mean[0] / mean[1]
        rel = math.sqrt((se[0] / mean[0]) ** 2 + (se[1] / mean[1]) ** 2) if n > 1 else math.nan
        each = a[:, 0] / a[:, 1]
        lines.append(f"| {s:g} | {n} | {pm((mean[0], se[0]), 3)} | {pm((mean[1], se[1]), 3)} | "
                     f"{ratio:.1f}x" + (f" ± {ratio * rel:.1f}" if n > 1 else "") +
                     f" | {each.min():.1f}-{each.max():.1f}x |")
    return lines


def separation(a, b) -> float:
    """|mean_a - mean_b| in units of the combined standard error sqrt(se_a^2 + se_b^2)."""
    return abs(a[0] - b[0]) / math.hypot(a[1], b[1])


def make_config(dim: int, n: int, phi: float, seed: int, directory: Path) -> Path:
    """cfntool's seeded random configuration of ``n`` discs (2D) or spheres (3D) at ``phi``, in LF-DEM's format."""
    from reference_sim import random_configuration, random_configuration_3d, write_lfdem_config, write_lfdem_config_3d

    path = directory / f"D{dim}N{n}VF{phi:g}Bidi1.4_0.5_cfntool_seed{seed}.dat"
    if dim == 3:
        write_lfdem_config_3d(random_configuration_3d(n=n, phi=phi, seed=seed), path)
    else:
        write_lfdem_config(random_configuration(n=n, phi=phi, seed=seed), path)
    return path


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lfdem", help="the LF_DEM executable; without it the stored LF-DEM measurement is quoted")
    ap.add_argument("--summarise-lfdem", type=Path, nargs="+", metavar="DIR",
                    help="only print the rheology over strain >= --from-strain of the LF-DEM output in each DIR (runs "
                         "made by hand with this script's parameters, possibly stopped early or restarted with "
                         "LF_DEM -c), and of them all as independent trajectories, then exit")
    ap.add_argument("--pool", type=Path, nargs="+", metavar="JSON",
                    help="only combine records written by runs with --lfdem (one trajectory each, e.g. --seed 2, 3, "
                         "4): both programs' mean CPU per strain over the trajectories and the ratio of the means; "
                         "the fragment goes to --out (default: print only)")
    ap.add_argument("--sigma", type=float, nargs="+", default=[1.0, 10.0, 30.0], help="target stresses")
    ap.add_argument("--strain", type=float, default=2.0, help="strain run from the configuration")
    ap.add_argument("--from-strain", type=float, default=1.0, help="frames averaged: strain >= this")
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2, help="2 (discs) or 3 (spheres)")
    ap.add_argument("--config", type=Path, help="LF-DEM configuration file (default in 2D: the LF-DEM-generated "
                    "N = 500, phi 0.76 oracle configuration; in 3D: a random one, see --n)")
    ap.add_argument("--n", type=int, help="particles of a random configuration (default 500)")
    ap.add_argument("--phi", type=float, help="its area (2D, default 0.76) or volume (3D, default 0.55) fraction")
    ap.add_argument("--seed", type=int, default=1, help="seed of the random configuration")
    ap.add_argument("--nice", type=int, default=0, help="run both programs under nice -n N")
    ap.add_argument("--title", help="the fragment's heading (default 'LF-DEM side by side', in 3D ', 3D' added)")
    ap.add_argument("--rounds", type=int, default=1, help="run the cfntool variants this many times, alternating, "
                    "and report the run of median CPU (on a shared machine one run's CPU moves by 20 %%)")
    ap.add_argument("--beside", action="store_true", help="with --lfdem: run cfntool's rounds on the other core "
                    "while LF-DEM runs, until it ends (at least --rounds), so that both see the same load (one run's "
                    "CPU here moves 15 %% from hour to hour, LF-DEM's more than cfntool's)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="reference_sim.Params override for cfntool (repeatable), e.g. integrator=euler")
    ap.add_argument("--variant", action="append", default=[], metavar="KEY=VALUE[,KEY=VALUE]",
                    help="a cfntool run with these --set overrides too, one column each (repeatable)")
    ap.add_argument("--json", type=Path, help="where the LF-DEM measurement is stored and read (default "
                    "benchmarks/lfdem_side_by_side.json, in 3D lfdem_side_by_side_3d.json)")
    ap.add_argument("--out", type=Path, help="markdown fragment (docs/performance.md gathers it; default "
                    "docs/performance_refsim_lfdem.md, in 3D performance_refsim_lfdem_3d.md); '-' for none")
    args = ap.parse_args()
    if args.pool:
        records = [(path.stem, json.loads(path.read_text())) for path in args.pool]
        missing = [str(path) for path, (_, rec) in zip(args.pool, records) if "cfntool" not in rec]
        if missing:
            ap.error(f"--pool: {', '.join(missing)}: LF-DEM's runs only, no \"cfntool\" entry (written before the "
                     "records kept cfntool's runs); rerun that trajectory with --lfdem")
        text = "\n".join(["## " + (args.title or "LF-DEM side by side over several trajectories"), "",
                          "Pooled with `python benchmarks/lfdem_side_by_side.py " + shlex.join(sys.argv[1:])
                          + "`; each record's command is in its file.", "", *pool_lines(records)]) + "\n"
        print(text)
        if args.out and str(args.out) != "-":
            args.out.write_text(text)
        return
    if args.config and (args.n is not None or args.phi is not None):
        ap.error("--config and a random configuration (--n, --phi) exclude each other")
    generated = args.config is None and (args.dim == 3 or args.n is not None or args.phi is not None)
    suffix = "_3d" if args.dim == 3 else ""
    args.json = args.json or (STORE_3D if args.dim == 3 else STORE)
    args.out = args.out or ROOT / "docs" / f"performance_refsim_lfdem{suffix}.md"
    with tempfile.TemporaryDirectory(prefix="side_by_side_") as tmp:
        if generated:
            n, phi = args.n or RANDOM[args.dim][0], args.phi or RANDOM[args.dim][1]
            args.config = make_config(args.dim, n, phi, args.seed, Path(tmp))
            flags = f" --n {n} --phi {phi:g} --seed {args.seed}"
            what = (f"configuration (cfntool's seeded random {'spheres' if args.dim == 3 else 'discs'}: N = {n}, "
                    f"phi {phi:g}, seed {args.seed}, written in LF-DEM's format)")
        else:
            flags = f" --config {args.config}" if args.config else ""
            args.config = args.config or CONFIG
            what = ("LF-DEM-generated configuration (N = 500, phi 0.76)" if args.config == CONFIG
                    else f"configuration ({args.config.name})")
        flags = (" --dim 3" if args.dim == 3 else "") + flags
        compare(args, what, flags, args.config.name if generated else None)


def compare(args: argparse.Namespace, what: str, flags: str, shown: str | None) -> None:
    """Run (or quote) LF-DEM and run cfntool on ``args.config``; print and write the table."""
    from reference_sim.dimension import lfdem_config_dimension

    if lfdem_config_dimension(args.config) != args.dim:
        raise SystemExit(f"{args.config} is not a {args.dim}D configuration (pass --dim)")
    if args.summarise_lfdem:
        parts = []
        for d in args.summarise_lfdem:
            try:
                parts.append(summarise(lfdem_output_table(d), args.from_strain))
            except ValueError as exc:
                raise SystemExit(f"{d}: {exc}") from None
            print(d, json.dumps(parts[-1]))
        if len(parts) > 1:
            print("combined", json.dumps(combine(parts)))
        return
    header = machine()
    print(header, flush=True)
    digest = sha256(args.config)
    stored = json.loads(args.json.read_text()) if args.json.exists() else None
    lf: dict[float, dict] = {}
    runs: dict[tuple[float, str], list[dict]] = {}

    def cfntool_round(s: float) -> None:
        for v in args.variant or [""]:
            sets = args.sets + [kv for kv in v.split(",") if kv]
            runs.setdefault((s, v), []).append(run_cfntool(s, args.strain, args.from_strain, args.config, args.nice,
                                                           sets, shown))
            print(f"cfntool sigma {s:g}{' ' + v if v else ''}: {runs[s, v][-1]['cpu_per_strain']:.2f} CPU s/strain",
                  flush=True)

    if args.lfdem:
        for s in args.sigma:
            if args.beside:
                with concurrent.futures.ThreadPoolExecutor(1) as pool:
                    lfdem_run = pool.submit(run_lfdem, args.lfdem, s, args.strain, args.from_strain, args.config,
                                            args.nice)
                    done = 0
                    while done < max(1, args.rounds) or not lfdem_run.done():
                        cfntool_round(s)
                        done += 1
                    lf[s] = lfdem_run.result()
            else:
                lf[s] = run_lfdem(args.lfdem, s, args.strain, args.from_strain, args.config, args.nice)
            print(f"LF-DEM sigma {s:g}: {lf[s]['cpu_per_strain']:.1f} CPU s/strain", flush=True)
        stored = {"date": time.strftime("%Y-%m-%d"), "machine": header, "strain": args.strain,
                  "from_strain": args.from_strain, "config": args.config.name,
                  **({"config_sha256": digest} if flags else {}),  # the default 2D record stays as it was
                  "command": f"python benchmarks/lfdem_side_by_side.py --lfdem {args.lfdem} --sigma "
                             f"{' '.join(f'{s:g}' for s in args.sigma)} --strain {args.strain:g} --from-strain "
                             f"{args.from_strain:g}" + flags + (f" --nice {args.nice}" if args.nice else "")
                             + (" --beside" if args.beside else "")
                             + (f" --json {args.json}" if args.json not in (STORE, STORE_3D) else ""),
                  "runs": {f"{s:g}": r for s, r in lf.items()}}
        args.json.write_text(json.dumps(stored, indent=1) + "\n")  # kept even if a cfntool run fails later
    elif stored:
        recorded = stored.get("config_sha256") or sha256(CONFIG)  # the record without a digest is of CONFIG
        if recorded != digest:
            raise SystemExit(f"{args.json} holds LF-DEM's run of another configuration ({stored['config']}, SHA-256 "
                             f"{recorded[:12]}; this one {args.config.name}, {digest[:12]}): rerun it with --lfdem, "
                             "or name a new --json FILE to run cfntool alone")
        lf = {float(s): r for s, r in stored["runs"].items()}
    if not (args.lfdem and args.beside):
        for _ in range(max(1, args.rounds)):
            for s in args.sigma:
                cfntool_round(s)
    cf = {c: median_run(r) for c, r in runs.items()}
    if args.lfdem:  # and cfntool's runs beside LF-DEM's (--pool combines several such records)
        stored["cfntool"] = {f"{s:g}" + (f" {v}" if v else ""): run for (s, v), run in cf.items()}
        args.json.write_text(json.dumps(stored, indent=1) + "\n")
    counted = ("steps and rheology over the averaging window" if args.from_strain >= 1.0 else "rheology over "
               "the averaging window, steps per strain over the whole run (LF-DEM counts steps from strain 1 on only)")
    lines = ["## " + (args.title or "LF-DEM side by side" + (", 3D" if args.dim == 3 else "")), "",
             f"Whole processes, one thread each, the same {what} and "
             "parameters (LF-DEM's defaults, stress control, outputs every 0.01 strain); CPU = user + sys of the "
             f"process over the whole run, {counted}, standard errors from 5 "
             "batch means. LF-DEM's sliding fraction is as it prints it (biased low, see docs/formats.md); "
             "cfntool's is the state before each output.", "",
             f"cfntool measured {time.strftime('%Y-%m-%d')} on {header}: `python benchmarks/lfdem_side_by_side.py "
             + shlex.join(sys.argv[1:]) + "`."]
    if stored:
        lines.append(f"LF-DEM measured {stored['date']} on {stored['machine']}: `{stored['command']}` "
                     f"(strain 0-{stored['strain']:g}, means over strain >= {stored['from_strain']:g}).")
    lines += ["", *table_lines(lf, cf), "", "Commands: " + "; ".join(
        f"`{r['command']}`" for r in [*lf.values(), *cf.values()])]
    text = "\n".join(lines) + "\n"
    print(text)
    if str(args.out) != "-":
        args.out.write_text(text)


if __name__ == "__main__":
    main()
