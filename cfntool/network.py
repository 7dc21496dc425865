"""Frame + layer -> igraph.Graph: particles are vertices (isolated ones included), contacts edges."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .frame import Frame, check_layer

if TYPE_CHECKING:
    import igraph


def layer_edges(frame: Frame, layer: str) -> np.ndarray:
    """Edge list (m, 2), i < j, of the contacts of ``frame`` in ``layer``.

    Raises ValueError when the frame has no contacts: the caller decides whether to derive
    them from geometry (see :func:`cfntool.contacts.contacts_from_geometry`).
    """
    check_layer(layer)
    if frame.contacts is None:
        raise ValueError(f"{frame.source or 'frame'}: no contacts; give a contacts source or a contact tolerance")
    return frame.contacts.layer_pairs(layer)


def degrees(frame: Frame, layer: str) -> np.ndarray:
    """Number of contacts of each particle in ``layer`` (N,)."""
    edges = layer_edges(frame, layer)
    return np.bincount(edges.ravel(), minlength=frame.n)


def to_graph(frame: Frame, layer: str) -> igraph.Graph:
    """Undirected simple igraph.Graph with one vertex per particle (index order) and the layer's edges.

    Vertex attribute ``id`` holds the particle ids.
    """
    import igraph

    graph = igraph.Graph(n=frame.n, edges=layer_edges(frame, layer).tolist(), directed=False)
    graph.vs["id"] = frame.ids.tolist()
    return graph
