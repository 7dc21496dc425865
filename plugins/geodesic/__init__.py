"""Built-in plugin ``geodesic``: the geodesic index metric and the ``cfntool geodesic`` command.

Python API: :func:`geodesic_exact`, :func:`geodesic_sampled`, :func:`kept_paths` (plain
edge lists) and the metric class :class:`Geodesic`. numba and igraph load on first use, not on import.
"""

from __future__ import annotations

from cfntool import hookimpl

from .core import GeodesicResult, geodesic_exact, geodesic_sampled, kept_paths
from .metric import Geodesic

__all__ = ["Geodesic", "GeodesicResult", "geodesic_exact", "geodesic_sampled", "kept_paths"]


@hookimpl
def cfntool_register_metrics(registry) -> None:
    registry.add_metric(Geodesic)


@hookimpl
def cfntool_register_commands(cli) -> None:
    from .command import geodesic_command

    cli.add_command(geodesic_command)
