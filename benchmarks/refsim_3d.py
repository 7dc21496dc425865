"""Speed against error of reference_sim in 3D: benchmarks/refsim.py's table for spheres.

Usage: python benchmarks/refsim_3d.py [--quick] [--out FILE]

N = 200 spheres at phi 0.55 (cfntool's random configuration, seed 1), sigma = 10, LF-DEM's parameters (preset
``lfdem``). A common prefix to strain 0.5 with explicit Euler, then, from 6 states 0.05 strain
apart, a window of 0.01 strain with outputs every 0.001 for each setting, each setting in its own subprocess
(refsim.py's error case). The windows are short enough for the trajectories to stay together, so the deviations
from the reference (explicit Euler at disp_max 1e-3/16, PCG tol 1e-10; the row at 1e-3/8 checks it) are the
discretisation error of each setting.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import refsim

N, PHI, SEED, SIGMA = 200, 0.55, 1, 10.0
REFERENCE = {"integrator": "euler", "disp_max": 1e-3 / 16, "solver_tol": 1e-10}
EULER = [  # (label, overrides); the first is the reference
    ("reference: euler, disp_max 6.3e-5, tol 1e-10", REFERENCE),
    ("euler, disp_max 1.3e-4, tol 1e-10 (convergence check)", {**REFERENCE, "disp_max": 1e-3 / 8}),
    ("euler, disp_max 1e-3, tol 1e-6 (the step's own sliding speed in the dt rule)", {"integrator": "euler"}),
    ("euler with LF-DEM's dt rule (`dt_sliding=previous`: LF-DEM's scheme), disp_max 1e-3, tol 1e-6",
     {"integrator": "euler", "dt_sliding": "previous"}),
    ("euler, disp_max 5e-4", {"integrator": "euler", "disp_max": 5e-4}),
    ("euler, tol 1e-4", {"integrator": "euler", "solver_tol": 1e-4}),
    ("euler, tol 1e-3", {"integrator": "euler", "solver_tol": 1e-3}),
    ("euler, the thinned exact factor (the preconditioner before the incomplete one)",
     {"integrator": "euler", "preconditioner": "thinned"}),
]
IMPLICIT = [  # the defaults (also of --dim 3): implicit springs, stiff across the slip, re-sticking, PCG tol 1e-3
    ("**defaults** (implicit_springs, disp_max 1e-3, tol 1e-3, one solve at the predicted rate)",
     {"integrator": "implicit_springs"}),
    ("implicit_springs, F_I and F_P solved apart (`rate_solve=split`)",
     {"integrator": "implicit_springs", "rate_solve": "split"}),
    ("implicit_springs without re-sticking", {"integrator": "implicit_springs", "restick": False}),
    ("implicit_springs, disp_max 5e-4", {"integrator": "implicit_springs", "disp_max": 5e-4}),
    ("implicit_springs, disp_max 1.5e-3", {"integrator": "implicit_springs", "disp_max": 1.5e-3}),
    ("implicit_springs, disp_max 2e-3", {"integrator": "implicit_springs", "disp_max": 2e-3}),
    ("implicit_springs, tol 1e-6", {"integrator": "implicit_springs", "solver_tol": 1e-6}),
    ("implicit_springs, tol 1e-2", {"integrator": "implicit_springs", "solver_tol": 1e-2}),
    ("implicit_springs, theta 1 (backward Euler springs)", {"integrator": "implicit_springs", "spring_theta": 1.0}),
    ("implicit_springs, the thinned exact factor", {"integrator": "implicit_springs", "preconditioner": "thinned"}),
]


def make_starts(directory: Path, first: float, spacing: float, count: int) -> list[str]:
    """The common Euler prefix: checkpoints at ``first``, ``first + spacing``, ...; prints its CPU seconds."""
    from reference_sim import Params, Simulation3D, random_configuration_3d

    t = time.process_time()
    sim = Simulation3D(random_configuration_3d(n=N, phi=PHI, seed=SEED),
                       Params.preset("lfdem", control="stress", target=SIGMA, integrator="euler"))
    paths = []
    for k in range(count):
        sim.advance_to(first + k * spacing)
        paths.append(str(directory / f"start_{k}.npz"))
        sim.save_checkpoint(paths[-1])
    print(f"prefix to strain {sim.strain:g}: {time.process_time() - t:.0f} CPU s, {sim.step} steps", flush=True)
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 starts instead of 6 (a few minutes)")
    ap.add_argument("--out", default=str(refsim.ROOT / "docs" / "performance_refsim_3d.md"),
                    help="markdown fragment (docs/performance.md gathers it); '-' for none")
    args = ap.parse_args()
    header = refsim.machine()
    print(header, flush=True)
    first, spacing, count, window, every = 0.5, 0.05, (2 if args.quick else 6), 0.01, 0.001
    variants = EULER + IMPLICIT
    with tempfile.TemporaryDirectory(prefix="refsim_3d_") as tmp:
        starts = make_starts(Path(tmp), first, spacing, count)
        table = refsim.error_table(window, every, count, SIGMA, variants, starts=starts)
    lines = ["## reference_sim in 3D: speed against error", "",
             f"Measured with `python benchmarks/refsim_3d.py{' --quick' if args.quick else ''}` on: {header}, "
             f"{time.strftime('%Y-%m-%d')}.", "",
             f"N = {N} spheres, phi {PHI:g} (cfntool's random configuration, seed {SEED}), sigma = {SIGMA:g}, `lfdem` "
             f"preset (lambda_D 0.05, kn 1e4, mu 1), one core. A common prefix to strain {first:g} with explicit "
             f"Euler; from {count} states {spacing:g} strain apart, windows of {window:g} strain with outputs every "
             f"{every:g}, each setting in its own process. Deviations from the reference (the first row) of the "
             "window means of viscosity and z (mean over the starts ± its standard error, each start in brackets), "
             "and the mean frame-by-frame |deviation| of the viscosity; steps and CPU seconds per strain of the "
             "windows (outputs included; CPU seconds of a shared machine, so compare rows of one run).",
             "", *table]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out != "-":
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
