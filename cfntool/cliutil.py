"""Helpers every command shares: the reader options, progress bars, list and KEY=VALUE parsing, the collector.

The CLI, the host's command modules (output, demo, sweep) and plugins' commands import them
from here, never from :mod:`cfntool.cli` (which imports those modules to build the group).
Heavy libraries stay out: tqdm is imported inside the progress bars.
"""

from __future__ import annotations

import gc
import json
import sys
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

import click

from .errors import UsageError
from .frame import SLIDING_RTOL

DEFAULT_LAYERS = "nonsliding,sliding,frictional"


# -- parsing ------------------------------------------------------------------------------------
def split_list(text: str | None) -> list[str]:
    """``"a, b,,c"`` -> ["a", "b", "c"] (empty items dropped)."""
    return [t.strip() for t in (text or "").split(",") if t.strip()]


def parse_value(raw: str) -> Any:
    """A JSON value (number, true, [1, 2], "text"...) or, when it is not JSON, the text itself."""
    try:
        return json.loads(raw)
    except ValueError:
        return raw


def parse_assignments(items: Iterable[str], option: str = "--set") -> dict[str, Any]:
    """``("kn=2e4", "mode=adaptive")`` -> {"kn": 20000.0, "mode": "adaptive"}; values as :func:`parse_value`."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"{option} {item!r} is not KEY=VALUE")
        out[key.strip()] = parse_value(raw)
    return out


def parse_metric_options(items: Iterable[str]) -> dict[str, dict[str, Any]]:
    """``("geodesic.variant=sampled", "voids.cell=2")`` -> {"geodesic": {"variant": "sampled"}, "voids": {"cell": 2}}.

    The ``--option`` values of analyze, vtk, export and snapshot.
    """
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        metric, dot, name = key.partition(".")
        if not sep or not dot or not metric.strip() or not name.strip():
            raise UsageError(f"--option {item!r} is not METRIC.NAME=VALUE")
        out.setdefault(metric.strip(), {})[name.strip()] = parse_value(raw)
    return out


# -- the garbage collector of a command-line process ----------------------------------------------
# A command that loads numba's kernels builds about a million objects that live until the process ends (numba's
# typing and lowering registries, the loaded kernels). Cyclic collections while they are built, and the
# interpreter's last collection at exit, traverse them all for nothing: `cfntool simulate` over 0.001 strain took
# 1.67 CPU s with the default collector, 1.48 with gc.freeze() at the end of main(), 1.34 with the collector also
# paused until the first frame (medians of 8 runs). Only the command line does this: it owns its process, where a
# library call must not freeze a notebook's objects.
_collector_paused = False


@contextmanager
def collector_paused() -> Iterator[None]:
    """No cyclic garbage collection in the block until :func:`resume_collector` (a command building long-lived
    state, such as the simulator's kernels before its first frame); the block's end resumes it if nothing did."""
    global _collector_paused
    if gc.isenabled():
        gc.disable()
        _collector_paused = True
    try:
        yield
    finally:
        resume_collector()


def resume_collector() -> None:
    """If :func:`collector_paused` paused it: move every object alive to the permanent generation (gc.freeze: no
    later collection traverses them) and collect normally again. A no-op otherwise, so library code may call it."""
    global _collector_paused
    if _collector_paused:
        _collector_paused = False
        gc.freeze()
        gc.enable()


# -- progress -------------------------------------------------------------------------------------
def progress_bar(total: int, quiet: bool, unit: str = "frame", desc: str = "") -> Any:
    """A tqdm bar on stderr; off with --quiet and when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(total=total, unit=unit, desc=desc, disable=quiet or not sys.stderr.isatty(), dynamic_ncols=True)


class StrainBar:
    """A progress bar over strain units for simulators: ``progress(strain_done, info)`` shows
    ``info``'s steps_per_s and viscosity when given."""

    def __init__(self, total: float, quiet: bool) -> None:
        self.bar = progress_bar(0, quiet, unit="strain", desc="simulate")
        self.bar.total = total
        self.bar.bar_format = "{l_bar}{bar}| {n:.2f}/{total:.2f} strain [{elapsed}<{remaining}{postfix}]"
        self.done = 0.0

    def progress(self, strain_done: float, info: dict[str, float]) -> None:
        resume_collector()  # a frame is out: the simulator's kernels are loaded (collector_paused)
        self.bar.update(strain_done - self.done)
        self.done = strain_done
        shown = {}
        if "steps_per_s" in info:
            shown["steps_s"] = f"{info['steps_per_s']:.0f}"
        if "viscosity" in info:
            shown["eta_r"] = f"{info['viscosity']:.4g}"
        self.bar.set_postfix(shown, refresh=False)

    def __enter__(self) -> StrainBar:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.bar.close()


# -- the reader options every trajectory-reading command takes -------------------------------------
def reader_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator adding the options every trajectory-reading command takes."""
    options = [
        click.option("--format", "fmt", metavar="NAME", help="Reader to use (default: recognised from content/name)."),
        click.option("--contacts", metavar="FILE|none", callback=_contacts_file,
                     help="Separate contacts file (e.g. LAMMPS dump local); 'none' turns off pairing a dump with "
                          "the contacts file named like it."),
        click.option("--mu", type=float, help="Friction coefficient: sliding when |Ft| >= mu |Fn| (1 - rtol)."),
        click.option("--sliding-rtol", type=float,
                     help=f"Relative tolerance of the sliding test [default {SLIDING_RTOL:g}]."),
        click.option("--contact-columns", metavar="MAP",
                     help="Contact-file column map, e.g. id1=c_cid[1],id2=c_cid[2],fn=c_cpl[2],ft=c_cpl[9]."),
        click.option("--dimension", type=click.Choice(["2", "3"]), help="Force 2D or 3D when the file does not say."),
        click.option("--skip-truncated", is_flag=True, default=None,
                     help="Skip a truncated last frame with a warning instead of failing."),
        click.option("--contact-tol", type=float, metavar="TOL",
                     help="Derive contacts from geometry, |r_ij| <= (a_i + a_j)(1 + TOL), where the source has none."),
        click.option("--radius", metavar="R|S:R,...",
                     help="Radii for files without them: one value (0.5) or per species (1:1.0,2:1.4), in the file's "
                          "length unit."),
        click.option("--group", metavar="NAME",
                     help="H5MD particles group to read [default: 'all', else the only group]."),
        click.option("--topology", type=click.Path(exists=True, dir_okay=False),
                     help="Topology for a trajectory-only file read by MDAnalysis (e.g. a PDB or PQR for a DCD)."),
        click.option("--start", type=int, help="First frame index (Python slice semantics)."),
        click.option("--stop", type=int, help="Stop before this frame index."),
        click.option("--step", "every", type=int, help="Use every k-th frame."),
        click.option("--skip-strain", type=float, metavar="X",
                     help="Skip frames with strain < X (start-up transient)."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def _contacts_file(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """``--contacts none`` passes as is; anything else must be an existing file."""
    if value is None or value.lower() == "none":
        return value
    return click.Path(exists=True, dir_okay=False).convert(value, param, ctx)


def source_options(kwargs: dict[str, Any]) -> Any:
    """Pop the shared reader options from a command's kwargs into a SourceOptions."""
    from .radii import parse_radius
    from .sources import SourceOptions, parse_mapping

    dim = kwargs.pop("dimension")
    return SourceOptions(
        format=kwargs.pop("fmt"),
        contacts=kwargs.pop("contacts"),
        mu=kwargs.pop("mu"),
        sliding_rtol=kwargs.pop("sliding_rtol"),
        contact_columns=parse_mapping(kwargs.pop("contact_columns")),
        dimension=int(dim) if dim else None,
        skip_truncated=kwargs.pop("skip_truncated"),
        contact_tol=kwargs.pop("contact_tol"),
        start=kwargs.pop("start"),
        stop=kwargs.pop("stop"),
        step=kwargs.pop("every"),
        skip_strain=kwargs.pop("skip_strain"),
        radius=parse_radius(kwargs.pop("radius")),
        group=kwargs.pop("group"),
        topology=kwargs.pop("topology"),
    )


def open_from_cli(path: str, kwargs: dict[str, Any], require_frames: bool = True) -> Any:
    """Open ``path`` with the reader options popped from a command's ``kwargs`` (a sources.Source);
    ``require_frames=False`` accepts an empty frame selection (see sources.open_source)."""
    from .plugins import get_host
    from .sources import open_source

    return open_source(path, source_options(kwargs), get_host().registry, require_frames)
