"""Built-in plugin ``voids``: void domains of contact networks on a periodic, shear-aware grid.

``void_grid`` gives the grid, occupancy and domain labels of one frame (for drawing);
the ``voids`` metric summarises them per frame. See docs/voids.md.
"""

from __future__ import annotations

from cfntool import hookimpl

from .grid import VoidGrid, void_grid
from .metric import Voids

__all__ = ["VoidGrid", "Voids", "void_grid"]


@hookimpl
def cfntool_register_metrics(registry) -> None:
    registry.add_metric(Voids)
