"""`cfntool demo`: the main job end to end on embedded defaults, into one output directory.

A short stress-controlled reference simulation above the shear-thickening onset (a 2D monolayer, or
3D spheres with ``--dim 3``), the analysis with every built-in metric, plots and a ParaView time series.
Rerunning reuses a finished trajectory (and resumes an interrupted one).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

#: (dim, quick) -> run. 2D: N = 500 at phi_A = 0.78 and sigma = 10 eta0 gdot0 (thickened), 1 strain unit. 3D: N = 200
#: at phi = 0.55, sigma = 10, 1 strain unit; the contact network builds up over the first ~0.2 strain (from ~0.1 at
#: N = 100, so the quick run goes to 0.2). The whole demo takes about 25 s (2D) and 16 s (3D) on one core.
SETUPS: dict[tuple[int, bool], dict[str, Any]] = {
    (2, False): {"n": 500, "phi": 0.78, "stress": 10.0, "strain": 1.0, "output_strain": 0.02, "skip_strain": 0.2},
    (2, True): {"n": 100, "phi": 0.76, "stress": 10.0, "strain": 0.1, "output_strain": 0.01, "skip_strain": 0.02},
    (3, False): {"n": 200, "phi": 0.55, "stress": 10.0, "strain": 1.0, "output_strain": 0.01, "skip_strain": 0.2},
    (3, True): {"n": 100, "phi": 0.55, "stress": 10.0, "strain": 0.2, "output_strain": 0.02, "skip_strain": 0.1},
}
#: The default 4 a cells give 3 voxels a side on a 3D box of N = 100 (side ~10 a), all occupied; 2 a gives 5-7.
METRIC_OPTIONS: dict[int, dict[str, dict[str, Any]]] = {2: {}, 3: {"voids": {"cell": 2.0}}}
LAYERS = ("nonsliding", "sliding", "frictional")


@click.command()
@click.option("--out", "out_dir", default="demo_out", show_default=True, type=click.Path(file_okay=False),
              help="Output directory.")
@click.option("--dim", type=click.IntRange(2, 3), default=2, show_default=True,
              help="2: a monolayer of discs; 3: spheres (no snapshot.png: open the VTK in ParaView).")
@click.option("--quick", is_flag=True, help="A tiny run (N = 100, 0.1 strain in 2D, 0.2 in 3D) for smoke tests.")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def demo(out_dir: str, dim: int, quick: bool, quiet: bool) -> None:
    """Simulate, analyse with every built-in metric, and write plots and VTK.

    \b
    OUT/trajectory.h5md      the reference simulation (2D: N = 500, phi_A = 0.78; 3D: N = 200,
                             phi = 0.55; sigma = 10 eta0 gdot0)
    OUT/summary.json         means and standard errors per metric and layer
    OUT/frames.csv           one row per frame
    OUT/timeseries.png       viscosity, coordination, geodesic index and voids against strain
    OUT/snapshot.png         the last frame: network and void domains (2D only)
    OUT/vtk/trajectory.vtkhdf   the time series for ParaView (File > Open, press play)
    """
    from .analysis import FrameOptions, analyze, plan
    from .cliutil import StrainBar, collector_paused, progress_bar
    from .plugins import get_host
    from .registry import DEFAULT_SIMULATOR
    from .results import format_summary, write_results
    from .sources import check_output_dir

    check_output_dir(out_dir)  # before the simulation, not after it
    setup = SETUPS[dim, quick]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    registry = get_host().registry
    simulator = registry.simulator(DEFAULT_SIMULATOR)
    path = out / "trajectory.h5md"
    fraction = "phi_A" if dim == 2 else "phi"
    click.echo(f"demo 1/4: simulate {dim}D, N = {setup['n']}, {fraction} = {setup['phi']}, sigma = {setup['stress']} "
               f"eta0 gdot0, {setup['strain']} strain -> {path}")
    with collector_paused(), StrainBar(setup["strain"], quiet) as bar:  # collector: as in simulate (cliutil)
        simulator.run(path, progress=bar.progress, phi=setup["phi"], stress=setup["stress"], n=setup["n"],
                      strain=setup["strain"], output_strain=setup["output_strain"], preset="paper",
                      dim=None if dim == 2 else dim)  # None: 2D runs keep the spec key they had before --dim
    trajectory = registry.reader(simulator.format).open(str(path))

    builtin = sorted(name for name, (_, dist) in _metric_origins(registry).items() if dist == "cfntool")
    metric_options = METRIC_OPTIONS[dim]
    click.echo(f"demo 2/4: analyse with {', '.join(builtin)} on {', '.join(LAYERS)} "
               f"(frames after strain {setup['skip_strain']})")
    runs = plan(registry, builtin, LAYERS, metric_options)
    options = FrameOptions(skip_strain=setup["skip_strain"])
    with progress_bar(len(trajectory), quiet, desc="analyze") as bar:
        result = analyze(trajectory, runs, options=options, progress=bar.update)
    summary = write_results(result, out, {"source": {"path": str(path), "format": simulator.format,
                                                     "metadata": trajectory.metadata}},
                            {"mu": trajectory.metadata.get("mu")})
    if not quiet:
        click.echo(format_summary(summary))

    click.echo("demo 3/4: plots -> timeseries.png, " + ("snapshot.png" if dim == 2 else
               "no snapshot.png (it draws 2D frames; open the 3D VTK series in ParaView)"))
    plot_timeseries(result, out / "timeseries.png")
    if dim == 2:
        _snapshot(trajectory, out / "snapshot.png")

    click.echo("demo 4/4: ParaView time series -> vtk/trajectory.vtkhdf")
    _vtk(trajectory, out / "vtk" / "trajectory.vtkhdf", metric_options, quiet)
    click.echo(f"demo: done; see {out}/")


def _metric_origins(registry: Any) -> dict[str, tuple[str, str]]:
    return {name: origin for (kind, name), origin in registry.origins.items() if kind == "metric"}


def plot_timeseries(result: Any, path: Path) -> None:
    """Viscosity, mean coordination, geodesic index and void domains against strain."""
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np
    from matplotlib.figure import Figure

    from .atomic import atomic_path

    frames = result.frames
    strain = np.array([f.strain for f in frames])
    fig = Figure(figsize=(7, 8), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    axes[0].plot(strain, [f.observables.get("viscosity", np.nan) for f in frames], color="k")
    axes[0].set_ylabel(r"$\eta_r = \eta/\eta_0$")
    panels = [("edges", "mean_coordination", "contacts per particle"), ("geodesic", "index", "geodesic index"),
              ("voids", "void_domains", "void domains")]
    for ax, (metric, quantity, label) in zip(axes[1:], panels):
        for layer in ("nonsliding", "sliding"):
            key = (metric, layer)
            if frames and key in frames[0].values:
                ax.plot(strain, [f.values[key][quantity] for f in frames], label=layer)
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel(r"strain $\gamma$")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)


def _snapshot(trajectory: Any, path: Path) -> None:
    from .output.scene import SceneBuilder
    from .output.snapshot import render, save_snapshot

    scene = SceneBuilder(["nonsliding", "sliding"], mu=trajectory.metadata.get("mu"), metrics=["voids"]).build(
        trajectory[-1], len(trajectory) - 1)
    save_snapshot(render(scene, void_layer="nonsliding"), path)


def _vtk(trajectory: Any, path: Path, metric_options: dict[str, dict[str, Any]], quiet: bool) -> None:
    from .cliutil import progress_bar
    from .output.scene import SceneBuilder
    from .output.vtkhdf import write_vtkhdf

    builder = SceneBuilder(list(LAYERS), mu=trajectory.metadata.get("mu"), metrics=["geodesic", "voids"],
                           metric_options=metric_options)
    with progress_bar(len(trajectory), quiet, desc="vtk") as bar:

        def scenes() -> Any:
            for k, frame in enumerate(trajectory):
                scene = builder.build(frame, k)
                yield scene.blocks(), scene.stamp
                bar.update(1)

        write_vtkhdf(path, scenes(), {"source": str(path), "layers": ",".join(LAYERS)})
