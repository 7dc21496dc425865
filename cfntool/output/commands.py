"""``cfntool vtk``, ``cfntool export`` and ``cfntool snapshot``: inspection outputs.

This module must import fast: pyvista, vtk, meshio, matplotlib and h5py are imported inside
the commands (through the writer modules).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from ..cli import DEFAULT_LAYERS, open_from_cli, parse_metric_options, progress_bar, reader_options, split_list
from ..frame import LAYERS, FrameError

FORMATS = ("pvd", "vtkhdf")
SNAPSHOT_LAYERS = "nonsliding,sliding"


def _builder(source: Any, layers: list[str], metrics: list[str], options: tuple[str, ...], mu: float | None) -> Any:
    """A SceneBuilder for an opened source; mu for mobilisation from --mu, else the metadata."""
    from .scene import SceneBuilder, metadata_mu

    return SceneBuilder(
        layers,
        mu=mu if mu is not None else metadata_mu(source.trajectory.metadata),
        metrics=metrics,
        metric_options=parse_metric_options(options),
        frame_options=source.frame_options,
    )


def _one_frame(source: Any, k: int) -> tuple[Any, int]:
    """Frame ``k`` of the selected frames (negative counts from the end) and its trajectory index."""
    try:
        index = source.indices[k]
    except IndexError:
        count = len(source.indices)
        raise ValueError(f"{source.path}: --frame {k} is out of range ({count} frames selected)") from None
    return source.trajectory[index], index


def _layers_option(default: str) -> Any:
    return click.option("--layer", "layers", metavar="L1,L2", default=default, show_default=True,
                        help=f"Contact layers: {', '.join(LAYERS)}.")


def _frame_option(verb: str) -> Any:
    return click.option("--frame", "frame_k", type=int, default=0, show_default=True,
                        help=f"Frame to {verb}: index into the selected frames (-1 = last).")


_metric_option = click.option("--option", "metric_options", multiple=True, metavar="METRIC.NAME=VALUE",
                              help="Metric option, e.g. geodesic.variant=sampled or voids.cell=2 (repeatable).")


@click.command("vtk")
@click.argument("traj")
@reader_options
@click.option("--out", "out_dir", default="cfntool_vtk", show_default=True, type=click.Path(file_okay=False),
              help="Output directory.")
@click.option("--name", help="File name stem [default: TRAJ's stem].")
@_layers_option(DEFAULT_LAYERS)
@click.option("--metric", "metrics", metavar="geodesic,voids",
              help="Also draw geodesic participation counts and/or void cells.")
@_metric_option
@click.option("--to", "to", type=click.Choice(FORMATS), default="pvd", show_default=True,
              help="pvd: NAME.pvd + one .vtp/.vtu per block and frame; vtkhdf: one temporal NAME.vtkhdf.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def vtk(traj: str, out_dir: str, name: str | None, layers: str, metrics: str | None, metric_options: tuple[str, ...],
        to: str, quiet: bool, **kwargs: Any) -> None:
    """Write a ParaView time series (time = strain): particles, contacts, box outline, voids.

    Contacts that cross a periodic or sheared face are drawn as two half-segments.
    See docs/inspection.md for the arrays and how to colour them.
    """
    mu = kwargs["mu"]
    source = open_from_cli(traj, kwargs)
    builder = _builder(source, split_list(layers), split_list(metrics), metric_options, mu)
    stem = name or Path(traj).stem
    path = Path(out_dir) / f"{stem}.{to}"
    skip = source.frame_options.skip_strain
    with progress_bar(len(source.indices), quiet, desc="vtk") as bar:

        def scenes() -> Any:
            for index, frame in zip(source.indices, source.trajectory.frames(source.indices)):
                bar.update(1)
                if skip is not None:
                    if math.isnan(frame.strain):
                        raise FrameError(f"{frame.source}: --skip-strain needs strains, and this frame has none")
                    if frame.strain < skip:
                        continue
                scene = builder.build(frame, index)
                yield scene.blocks(), scene.stamp

        if to == "pvd":
            from .pvd import write_pvd

            quantity = write_pvd(path, scenes())
        else:
            from .vtkhdf import write_vtkhdf

            quantity = write_vtkhdf(path, scenes(), {"source": str(traj), "layers": ",".join(builder.layers)})
    if not quiet:
        click.echo(f"wrote {path} (time = {quantity})")


@click.command("export")
@click.argument("traj")
@reader_options
@_frame_option("export")
@click.option("--out", required=True, type=click.Path(dir_okay=False),
              help="Output mesh file: .vtu, .xdmf, .msh (Gmsh 4.1), .vtk ... (any meshio format).")
@click.option("--file-format", metavar="NAME", help="meshio format name [default: from --out's extension].")
@_layers_option(DEFAULT_LAYERS)
@click.option("--metric", "metrics", metavar="geodesic,voids", help="Also export participation counts / void cells.")
@_metric_option
def export(traj: str, frame_k: int, out: str, file_format: str | None, layers: str, metrics: str | None,
           metric_options: tuple[str, ...], **kwargs: Any) -> None:
    """Write one frame as a mesh through meshio: particles as vertex cells, contacts as line cells."""
    from .export import export_scene

    mu = kwargs["mu"]
    source = open_from_cli(traj, kwargs)
    builder = _builder(source, split_list(layers), split_list(metrics), metric_options, mu)
    frame, index = _one_frame(source, frame_k)
    export_scene(builder.build(frame, index), out, file_format)
    click.echo(f"wrote {out} (frame {index})")


@click.command("snapshot")
@click.argument("traj")
@reader_options
@_frame_option("draw")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Picture file (.png, .pdf, .svg).")
@click.option("--color", "colour", type=click.Choice(["network", "participation"]), default="network",
              show_default=True, help="Disc colours: in-network flag, or geodesic participation count.")
@_layers_option(SNAPSHOT_LAYERS)
@click.option("--voids", "show_voids", is_flag=True, help="Shade the void domains of the drawn network.")
@_metric_option
@click.option("--dpi", type=int, default=150, show_default=True, help="Resolution.")
@click.option("--size", type=float, default=6.0, show_default=True, help="Figure width and height in inches.")
def snapshot(traj: str, frame_k: int, out: str, colour: str, layers: str, show_voids: bool,
             metric_options: tuple[str, ...], dpi: int, size: float, **kwargs: Any) -> None:
    """Draw one 2D frame: discs, contacts by layer, void domains, periodic images.

    The network is the union of the --layer layers: its contacts are drawn (coloured by
    state), its particles are "in network", and participation and voids are computed on it.
    """
    from .snapshot import render, save_snapshot, union_layer

    mu = kwargs["mu"]
    source = open_from_cli(traj, kwargs)
    network = union_layer(split_list(layers) or split_list(SNAPSHOT_LAYERS))
    metrics = (["geodesic"] if colour == "participation" else []) + (["voids"] if show_voids else [])
    builder = _builder(source, [network], metrics, metric_options, mu)
    frame, index = _one_frame(source, frame_k)
    fig = render(builder.build(frame, index), color=colour, layers=[network],
                 void_layer=network if show_voids else None, size=size, dpi=dpi)
    save_snapshot(fig, out)
    click.echo(f"wrote {out} (frame {index})")


def register(cli: click.Group) -> None:
    """Attach the inspection commands to the cfntool command group."""
    for command in (vtk, export, snapshot):
        cli.add_command(command)
