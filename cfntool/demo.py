"""`cfntool demo`: the main job end to end on embedded defaults, into one output directory."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.option("--out", "out_dir", default="demo_out", show_default=True, type=click.Path(file_okay=False),
              help="Output directory.")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def demo(out_dir: str, quiet: bool) -> None:
    """Make a short trajectory, analyse it with every built-in metric, write plots and VTK.

    Writes OUT/trajectory.h5md, OUT/summary.json, OUT/frames.csv.
    """
    from .analysis import analyze, plan
    from .plugins import get_host
    from .results import format_summary, write_results
    from .synthetic import sheared_trajectory

    out = Path(out_dir)
    registry = get_host().registry
    trajectory_path = out / "trajectory.h5md"
    click.echo("demo: synthetic sheared disc packing (N = 300, phi = 0.78, 12 frames) -> " + str(trajectory_path))
    synthetic = sheared_trajectory(n=300, phi=0.78, frames=12)
    registry.writer_for(str(trajectory_path)).write(iter(synthetic), trajectory_path, metadata=synthetic.metadata)
    source = registry.resolve_reader(str(trajectory_path)).open(str(trajectory_path))
    runs = plan(registry, sorted(registry.metrics), ["nonsliding", "sliding", "frictional"])
    result = analyze(source, runs)
    summary = write_results(result, out, {"source": {"path": str(trajectory_path), "format": "h5md"}})
    if not quiet:
        click.echo(format_summary(summary))
    click.echo(f"demo: wrote {out}/summary.json and {out}/frames.csv")
