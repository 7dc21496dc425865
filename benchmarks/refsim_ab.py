"""A/B of two reference_sim packages, each with its own defaults, from common states: steps and CPU per strain.

Usage: python benchmarks/refsim_ab.py OLD_DIR [NEW_DIR] [--strain 0.04] [--repeats 3] [--rounds 2]

Each DIR holds a ``reference_sim`` package (``git archive COMMIT reference_sim | tar -x -C DIR``; NEW_DIR
defaults to this checkout). The common states are made by OLD at strain 1 of the LF-DEM-generated N = 500,
phi 0.76 configuration at sigma = 1, 10 and 30 (its defaults, stress control), so both packages must read OLD's
checkpoints. Each package then runs ``--strain`` from each state with *its own* defaults, ``--repeats`` times
in its own subprocess, and the best CPU time is kept (on a shared machine other jobs only add time); the two
alternate for ``--rounds`` rounds. Step counts are deterministic; the CPU columns give the range over rounds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "tests" / "fixtures" / "validation" / "D2N500VF0.76Bidi1.4_0.5Square_1_.dat"
SIGMAS = (1.0, 10.0, 30.0)


def make_states(directory: str) -> dict:
    """Checkpoints at strain 1 per stress, made with this process's reference_sim (the OLD package)."""
    from reference_sim import Params, Simulation, read_lfdem_config

    cfg = read_lfdem_config(CONFIG)
    out = {}
    for sigma in SIGMAS:
        sim = Simulation(cfg, Params.preset("lfdem", control="stress", target=sigma))
        sim.advance_to(1.0)
        out[f"{sigma:g}"] = str(Path(directory) / f"state_{sigma:g}.npz")
        sim.save_checkpoint(out[f"{sigma:g}"])
    return out


def time_package(states: dict, strain: float, repeats: int) -> dict:
    """Best CPU over ``repeats`` runs of ``strain`` from each state, with this package's defaults."""
    from reference_sim import Params, Simulation

    out = {}
    for key, path in states.items():
        best, steps = float("inf"), 0
        for _ in range(repeats):
            sim = Simulation.load_checkpoint(path)
            sim.params = Params(control="stress", target=float(key))  # this package's defaults
            s0, t = sim.step, time.process_time()
            sim.advance_to(sim.strain + strain)
            best, steps = min(best, time.process_time() - t), sim.step - s0
        out[key] = {"steps_per_strain": steps / strain, "cpu_per_strain": best / strain}
    return out


def in_subprocess(package: str, kind: str, **kw) -> dict:
    code = (f"import sys, json; sys.path.insert(0, {package!r}); sys.path.insert(1, {str(ROOT)!r}); "
            f"from benchmarks.refsim_ab import {kind}; print(json.dumps({kind}(**json.loads(sys.argv[1]))))")
    res = subprocess.run([sys.executable, "-c", code, json.dumps(kw)], capture_output=True, text=True, check=True,
                         cwd=ROOT)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", help="directory holding the OLD reference_sim package")
    ap.add_argument("new", nargs="?", default=str(ROOT), help="directory holding the NEW one (default: this checkout)")
    ap.add_argument("--strain", type=float, default=0.04, help="strain run from each state")
    ap.add_argument("--repeats", type=int, default=3, help="runs per package and round (best CPU kept)")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="refsim_ab_") as tmp:
        states = in_subprocess(args.old, "make_states", directory=tmp)
        runs: dict[str, list[dict]] = {"old": [], "new": []}
        for _ in range(args.rounds):
            for name in ("old", "new"):
                runs[name].append(in_subprocess(getattr(args, name), "time_package", states=states,
                                                strain=args.strain, repeats=args.repeats))
    print(f"`python benchmarks/refsim_ab.py {args.old} {args.new} --strain {args.strain:g} --repeats {args.repeats} "
          f"--rounds {args.rounds}`, {time.strftime('%Y-%m-%d')}\n")
    print("| sigma | steps per strain old / new | CPU s per strain old / new (range over rounds) | speed-up |")
    print("|---|---|---|---|")
    for key in (f"{s:g}" for s in SIGMAS):
        old = [r[key]["cpu_per_strain"] for r in runs["old"]]
        new = [r[key]["cpu_per_strain"] for r in runs["new"]]
        steps = [runs[name][0][key]["steps_per_strain"] for name in ("old", "new")]
        print(f"| {key} | {steps[0]:.0f} / {steps[1]:.0f} | {min(old):.2f}-{max(old):.2f} / "
              f"{min(new):.2f}-{max(new):.2f} | {min(old) / min(new):.2f}x |")


if __name__ == "__main__":
    main()
