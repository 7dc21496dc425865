"""Where a time step of reference_sim goes, measured inside the compiled step loop (2D).

Usage: python benchmarks/step_phases.py [--sigma 1 10 30] [--window 0.1] [--out FILE]

The kernels of a step are too short to time from Python one by one without changing what they cost (caches,
dispatch), so this copies the package into a temporary directory and patches the copy's step loop: the CPU's cycle
counter (LLVM's readcyclecounter) is read between the phases of each step and the cycles are summed into spare
slots at the end of the state vector ``sv``. The package itself is never changed. From the LF-DEM-generated
N = 500, phi 0.76 configuration at each stress: a prefix to strain 1 (the defaults, stress control), one output
interval to load every kernel, then ``--window`` strain with outputs every 0.01, whose step loop is measured. The
table gives each phase's share of the step loop's cycles, the CPU per step (process time of the window's step-loop
calls: the outputs and neighbour rebuilds between them are left out) and the solver's counts. A patch anchor that no
longer matches the source stops the script with the anchor: update it with the step loop.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "tests" / "fixtures" / "validation" / "D2N500VF0.76Bidi1.4_0.5Square_1_.dat"
FIRST = 40  # the first spare sv slot: beyond integrator.N_SV, which the patch raises to FIRST + len(PHASES) + 2
PHASES = ("pair coefficients with the implicit springs", "assembly of R", "loads", "solve (predicted rate)",
          "shear rate (xy stress)", "re-solve of the unit-rate lane", "velocities and sliding speeds",
          "dt rule and move", "pair update (geometry, contacts, lubrication, repulsion)", "end of step")
SOLVER = ("factorisations", "PCG")  # within the solves (that of the re-solve included)

CYCLES = '''

@intrinsic
def _cycles(typingctx):
    """The CPU's cycle counter (benchmarks/step_phases.py's patch)."""
    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                            "llvm.readcyclecounter")
        return builder.call(fn, [])
    return types.int64(), codegen
'''


def patch(text: str, old: str, new: str) -> str:
    if text.count(old) != 1:
        raise SystemExit(f"step_phases.py: the anchor {old!r} is not once in integrator.py; update the patch")
    return text.replace(old, new)


def instrument(package: Path) -> None:
    """Patch ``package``/integrator.py: cycle counts of each phase into sv[FIRST + k]."""
    path = package / "integrator.py"
    text = path.read_text()
    text = patch(text, "from numba import njit\n", "from llvmlite import ir\nfrom numba import njit\n"
                 "from numba.core import cgutils, types\nfrom numba.extending import intrinsic\n")
    text = patch(text, "\nN_SV = ", f"\nN_SV = {FIRST + len(PHASES) + len(SOLVER)}  # instrumented; was ")
    text = patch(text, "\n\n@njit(cache=True)\ndef solve_coefficients(", CYCLES + "\n\n@njit(cache=True)\n"
                 "def solve_coefficients(")
    f, p = FIRST + len(PHASES), FIRST + len(PHASES) + 1
    text = patch(text, "        if iv[I_REFACTOR] != 0:\n            incomplete",
                 "        c_ = _cycles()\n        if iv[I_REFACTOR] != 0:\n            incomplete")
    text = patch(text, "            iv[I_ITS_SINCE_F] = 0\n        its = pcg(",
                 f"            iv[I_ITS_SINCE_F] = 0\n        sv[{f}] += _cycles() - c_\n        c_ = _cycles()\n"
                 "        its = pcg(")
    text = patch(text, "        iv[I_NSOLVE] += 1\n        if its >= 0:",
                 f"        sv[{p}] += _cycles() - c_\n        iv[I_NSOLVE] += 1\n        if its >= 0:")
    marks = ["        pcs = solve_coefficients(", "        assemble(radii, prm[P_SD]", "        loads(radii, pos, ly,",
             "        st = solve_lanes(fl,", "        if st == ST_OK:\n            st = shear_rate(",
             "        if st == ST_OK:\n            st, again = refine_rate_lane(",
             "        g = sv[V_GAMMA]\n        umax, w_static", "        st, dt, dmax, landed = move(",
             "        if st == ST_OK:\n            worst = update_pairs(",
             "            remember_sliding_speed(state, wrel, prm, sv)"]
    loop_at = text.index("def run_steps(")
    head, loop = text[:loop_at], text[loop_at:]
    for k, mark in enumerate(marks):
        indent = mark[:len(mark) - len(mark.lstrip())]
        stamp = f"{indent}c{k}_ = _cycles()\n" + (f"{indent}sv[{FIRST + k - 1}] += c{k}_ - c{k - 1}_\n" if k else "")
        loop = patch(loop, mark, stamp + mark)
    end = "            st = end_step(worst, state, xi, dmax, landed, prm, sv)\n"
    loop = patch(loop, end, end + f"            sv[{FIRST + len(PHASES) - 1}] += _cycles() - c{len(marks) - 1}_\n")
    path.write_text(head + loop)


def measure(sigma: float, window: float) -> dict:
    """In this process (the instrumented package first on the path): the window's cycle shares and counts."""
    import reference_sim
    from reference_sim import Params, Simulation, read_lfdem_config
    from reference_sim import integrator as itg

    if itg.N_SV < FIRST + len(PHASES) + len(SOLVER):
        raise SystemExit(f"step_phases.py: {reference_sim.__file__} is not the instrumented copy")
    sim = Simulation(read_lfdem_config(CONFIG), Params.preset("lfdem", control="stress", target=sigma))
    sim.advance_to(1.01)
    sim.sv[FIRST:] = 0.0
    stats0, step0, cpu = dict(sim.stats), sim.step, [0.0]
    step_loop = sim._advance

    def timed(*args: float) -> int:  # only the step loop's calls count, not the rebuilds between them
        t = time.process_time()
        status = step_loop(*args)
        cpu[0] += time.process_time() - t
        return status

    sim._advance = timed
    for k in range(1, int(round(window / 0.01)) + 1):
        sim.advance_to(1.01 + 0.01 * k)
        sim.evaluate()  # the output between two calls, as in a run
    cycles = sim.sv[FIRST:]
    loop = float(cycles[:len(PHASES)].sum())
    stats = sim.stats
    steps = sim.step - step0
    return {"sigma": sigma, "steps": steps, "ms_per_step": 1e3 * cpu[0] / steps,
            "shares": {name: float(c) / loop for name, c in zip(PHASES + SOLVER, cycles)},
            "solves_per_step": (stats["solves"] - stats0["solves"]) / steps,
            "iterations_per_solve": (stats["pcg_iterations"] - stats0["pcg_iterations"])
            / (stats["solves"] - stats0["solves"]),
            "factorisations_per_step": (stats["factorizations"] - stats0["factorizations"]) / steps}


def table(rows: list[dict]) -> list[str]:
    head = "| share of the step loop's cycles | " + " | ".join(f"sigma = {r['sigma']:g}" for r in rows) + " |"
    lines = [head, "|---|" + "---|" * len(rows)]
    for name in PHASES + SOLVER:
        label = f"  of the solves: {name}" if name in SOLVER else name
        lines.append(f"| {label} | " + " | ".join(f"{100 * r['shares'][name]:.1f} %" for r in rows) + " |")
    for key, label, fmt in (("ms_per_step", "CPU per step, ms (process time of the step loop)", "{:.3f}"),
                            ("steps", "steps in the window", "{:d}"),
                            ("solves_per_step", "solves per step", "{:.3f}"),
                            ("iterations_per_solve", "PCG iterations per solve", "{:.2f}"),
                            ("factorisations_per_step", "factorisations per step", "{:.3f}")):
        lines.append(f"| {label} | " + " | ".join(fmt.format(r[key]) for r in rows) + " |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sigma", type=float, nargs="+", default=[1.0, 10.0, 30.0], help="target stresses")
    ap.add_argument("--window", type=float, default=0.1, help="strain measured after the prefix to strain 1.01")
    ap.add_argument("--out", help="also write the table (markdown) here")
    ap.add_argument("--case", help=argparse.SUPPRESS)  # internal: one stress, in the instrumented subprocess
    args = ap.parse_args()
    if args.case:
        print(json.dumps(measure(**json.loads(args.case))))
        return
    with tempfile.TemporaryDirectory(prefix="step_phases_") as tmp:
        shutil.copytree(ROOT / "reference_sim", Path(tmp) / "reference_sim",
                        ignore=shutil.ignore_patterns("__pycache__"))
        instrument(Path(tmp) / "reference_sim")
        rows = []
        for sigma in args.sigma:
            out = subprocess.run([sys.executable, __file__, "--case", json.dumps({"sigma": sigma,
                                                                                 "window": args.window})],
                                 env={**os.environ, "PYTHONPATH": tmp, "NUMBA_NUM_THREADS": "1"},
                                 check=True, capture_output=True, text=True).stdout
            rows.append(json.loads(out.strip().splitlines()[-1]))
    sigmas = " ".join(f"{s:g}" for s in args.sigma)
    from lfdem_side_by_side import machine  # this directory is the script's

    text = "\n".join(["## reference_sim: where a time step goes", "",
                      f"Measured with `python benchmarks/step_phases.py --sigma {sigmas} --window {args.window:g}"
                      + (f" --out {args.out}" if args.out else "") + "` on: "
                      f"{machine()}, Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}.", "",
                      *table(rows)]) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
