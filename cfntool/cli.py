"""The ``cfntool`` command line.

Every command that reads a trajectory shares one set of reader options
(:func:`cfntool.cliutil.reader_options`).
Plugins add commands through the ``cfntool_register_commands`` hook. Heavy libraries are
imported inside commands, so ``cfntool --help`` answers fast.

Errors become one-line messages and exit codes in one place, :class:`CfnGroup` (the codes are
in :mod:`cfntool.errors` and docs/errors.md); ``--traceback`` or ``CFNTOOL_TRACEBACK=1`` also
prints the traceback.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import traceback
import warnings
from pathlib import Path
from typing import Any

import click

from . import __version__
from .cliutil import DEFAULT_LAYERS, open_from_cli, parse_metric_options, progress_bar, reader_options
from .errors import EXIT_INPUT, EXIT_INTERNAL, CfntoolError
from .frame import LAYERS

TRACEBACK_ENV = "CFNTOOL_TRACEBACK"


class CfnGroup(click.Group):
    """A click group with the one place that turns errors into a message and an exit code.

    A CfntoolError gives its message and ``exit_code``; an OSError (a file that cannot be read
    or written) "PATH: reason" and 1; anything else is a bug: "internal error" with where it
    happened, and 3. The traceback is printed too with ``--traceback`` or CFNTOOL_TRACEBACK=1.
    """

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta["cfntool.argv"] = list(args)  # the command line, for summary.json's provenance
        # --traceback is taken anywhere on the line, also after the command's own options
        ctx.meta["cfntool.traceback"] = "--traceback" in args
        return super().parse_args(ctx, [a for a in args if a != "--traceback"])

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise  # click's own control flow (``--help``, Ctrl-C) and its usage errors
        except Exception as exc:
            message, code = error_report(exc)
            if ctx.meta.get("cfntool.traceback") or os.environ.get(TRACEBACK_ENV, "") not in ("", "0"):
                traceback.print_exception(exc, file=sys.stderr)
            failure = click.ClickException(message)
            failure.exit_code = code
            raise failure from None


def error_report(exc: BaseException) -> tuple[str, int]:
    """The one-line message and the exit code for an exception that reached the command line."""
    if isinstance(exc, CfntoolError):
        return str(exc), exc.exit_code
    if isinstance(exc, OSError):
        reason = exc.strerror or str(exc)
        return (f"{exc.filename}: {reason}" if exc.filename else reason), EXIT_INPUT
    if isinstance(exc, MemoryError):
        return "out of memory: analyse fewer frames at once (--jobs, --step) or fewer metrics", EXIT_INTERNAL
    last = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    where = f" at {'/'.join(Path(last.filename).parts[-2:])}:{last.lineno}" if last else ""
    return (f"internal error: {type(exc).__name__}: {exc}{where}. This is a bug: please report it with the "
            "output of --traceback"), EXIT_INTERNAL


def command_line() -> list[str]:
    """``cfntool`` and the arguments of the running command, as given."""
    ctx = click.get_current_context(silent=True)
    argv = ctx.find_root().meta.get("cfntool.argv") if ctx is not None else None
    return ["cfntool", *(sys.argv[1:] if argv is None else argv)]


@click.group(cls=CfnGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="cfntool")
@click.option("--traceback", "show_traceback", is_flag=True,
              help=f"On an error, print the full traceback too (anywhere on the line; also {TRACEBACK_ENV}=1).")
def cli(show_traceback: bool) -> None:
    """cfntool: topology of contact force networks (CFN) in dense suspensions and granular media.

    Particles are nodes, frictional contacts are edges, split into a non-sliding (|Ft| < mu Fn)
    and a sliding (|Ft| = mu Fn) layer. Metrics: edges (coordination), geodesic index, void
    domains. Inputs: the bundled LF-DEM simulator, LAMMPS dumps, H5MD, GSD (see `cfntool plugins`).

    \b
    Typical use:
      cfntool info run.h5md
      cfntool analyze run.h5md --metric edges,geodesic --layer nonsliding,sliding --out results/
      cfntool analyze dump.lammpstrj --contacts dump.local --mu 1 --skip-strain 2
    """


# -- commands ---------------------------------------------------------------------------------
@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def plugins(as_json: bool) -> None:
    """List plugins, and the readers, writers, metrics and simulators each provides."""
    from .plugins import get_host

    info = get_host().info()
    if as_json:
        click.echo(json.dumps(info, indent=2))
        return
    click.echo("plugins:")
    for p in info["plugins"]:
        extra = f"  ({p['error']})" if p["error"] else ""
        click.echo(f"  {p['name']:<12} {p['status']:<9} {p['distribution']} {p['version']}{extra}")
    for kind in ("readers", "writers", "metrics", "simulators"):
        click.echo(f"{kind}:")
        for item in info[kind]:
            where = f"[{item['plugin']} / {item['distribution']}]"
            pattern = ", ".join(item.get("patterns", [])) if kind != "metrics" else ", ".join(item["options"])
            detail = f"  ({pattern})" if pattern else ""
            click.echo(f"  {item['name']:<12} {where:<28} {item['description']}{detail}")


@cli.command()
@click.argument("traj")
@reader_options
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def info(traj: str, as_json: bool, **kwargs: Any) -> None:
    """Describe a trajectory: format, frames, particles, box and what it holds."""
    from .describe import describe_source, format_description

    source = open_from_cli(traj, kwargs, require_frames=False)
    desc = describe_source(source)
    click.echo(json.dumps(desc, indent=2, default=str) if as_json else format_description(desc))


@cli.command()
@click.argument("traj")
@reader_options
@click.option("--metric", "metrics", metavar="M1,M2", help="Metrics to run [default: every registered metric].")
@click.option("--layer", "layers", metavar="L1,L2",
              help=f"Contact layers: {', '.join(LAYERS)} [default: {DEFAULT_LAYERS}; all when the contacts have "
                   "no friction states].")
@click.option("--option", "metric_options", multiple=True, metavar="METRIC.NAME=VALUE",
              help="Metric option, e.g. geodesic.variant=sampled or voids.cell=2 (repeatable).")
@click.option("--out", "out_dir", default="cfntool_out", show_default=True, type=click.Path(file_okay=False),
              help="Output directory for summary.json and frames.csv.")
@click.option("--resume", is_flag=True, help="Continue an interrupted analysis from its checkpoint in OUT.")
@click.option("--jobs", type=int, default=1, show_default=True, help="Worker processes.")
@click.option("--scheduler", metavar="ADDRESS|local", help="Run on dask.distributed instead of a process pool.")
@click.option("--quiet", is_flag=True, help="No progress bar or summary table.")
def analyze(traj: str, metrics: str | None, layers: str | None, metric_options: tuple[str, ...], out_dir: str,
            resume: bool, jobs: int, scheduler: str | None, quiet: bool, **kwargs: Any) -> None:
    """Run metrics over a trajectory; write OUT/summary.json and OUT/frames.csv.

    Means come with standard errors from block averaging (frames are correlated). Finished
    frames are checkpointed in OUT: after an interruption, the same command with --resume
    continues where it stopped.
    """
    from .api import OpenedTrajectory
    from .api import analyze as run_analysis
    from .results import format_summary
    from .sources import check_output_dir

    check_output_dir(out_dir)
    source = open_from_cli(traj, kwargs)
    with progress_bar(len(source.indices), quiet, desc="analyze") as bar:
        result = run_analysis(OpenedTrajectory(source), metrics, layers, parse_metric_options(metric_options),
                              jobs=jobs, scheduler=scheduler, out=out_dir, resume=resume, progress=bar.update,
                              command_line=command_line())
    if not quiet:
        click.echo(format_summary(result.summary))
        click.echo(f"wrote {out_dir}/summary.json and {out_dir}/frames.csv")


@cli.command()
@click.argument("traj")
@click.argument("out")
@reader_options
@click.option("--to", "writer_name", metavar="FORMAT", help="Output format [default: from OUT's name].")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def convert(traj: str, out: str, writer_name: str | None, quiet: bool, **kwargs: Any) -> None:
    """Convert a trajectory to another format: H5MD, GSD, ...

    Takes the reader options of `analyze`, so a LAMMPS dump with its dump local contacts and
    --mu becomes one H5MD file with contact states.
    """
    from .analysis import ContactCensus, prepare_frame
    from .plugins import get_host
    from .sources import check_output_file

    check_output_file(out, "OUT")
    registry = get_host().registry
    writer = registry.writer_for(out, writer_name)
    source = open_from_cli(traj, kwargs)
    options = source.frame_options
    census = ContactCensus()
    with progress_bar(len(source.indices), quiet, desc="convert") as bar:

        def frames() -> Any:
            nonlocal census
            for _, frame in source.frames():
                bar.update(1)
                if not options.skips(frame):
                    prepared = prepare_frame(frame, options)
                    census += ContactCensus.of(prepared.contacts, frame.contacts is None, options.coulomb_mu)
                    yield prepared

        metadata = {**source.trajectory.metadata, "converted_from": traj}
        try:
            writer.write(frames(), out, metadata=metadata)
        except (CfntoolError, OSError):
            raise
        except Exception as exc:
            raise registry.origin("writer", writer.name).failure(exc) from exc
    census.warn(traj, [], options.coulomb_mu)
    if not quiet:
        click.echo(f"wrote {out} ({writer.name})")


def _load_command_modules() -> None:
    """Attach the host's own command modules and every plugin's commands."""
    from .commands import register_host_commands
    from .plugins import get_host

    register_host_commands(cli)
    get_host().add_commands(cli)


def warning_text(message: Any, category: type[Warning]) -> str:
    """A warning as the command line shows it: ``note: ...`` for a Note, else ``warning: ...``."""
    from .errors import Note

    return f"{'note' if issubclass(category, Note) else 'warning'}: {message}"


def _show_warning(message: Any, category: type[Warning], filename: str, lineno: int, file: Any = None,
                  line: Any = None) -> None:
    click.echo(warning_text(message, category), err=True)


def main() -> None:
    """Console-script entry point. What the command leaves alive is frozen at its end, so the interpreter's last
    collection does not traverse it (cfntool.cliutil, the garbage collector of a command-line process)."""
    warnings.showwarning = _show_warning
    try:
        _load_command_modules()
        cli()
    finally:
        gc.freeze()
