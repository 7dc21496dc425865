"""An example cfntool plugin: the ``xyr`` reader and the ``largest_cluster`` metric."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfntool import Box, Frame, FrameError, Metric, ReaderSpec, Trajectory, hookimpl
from cfntool.network import layer_edges


class XyrTrajectory(Trajectory):
    """Reads the whole (small) file index once; frames are parsed on access."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.metadata = {"format": "xyr"}
        self._starts: list[int] = []
        with open(path) as fh:
            lines = fh.read().splitlines()
        k = 0
        while k < len(lines):
            if not lines[k].startswith("frame "):
                raise FrameError(f"{path}, line {k + 1}: expected 'frame STEP STRAIN LX LY OFFSET'")
            self._starts.append(k)
            try:
                k += 2 + int(lines[k + 1])
            except (IndexError, ValueError):
                raise FrameError(f"{path}, line {k + 2}: expected the particle count") from None

    def __len__(self) -> int:
        return len(self._starts)

    def _read(self, index: int) -> Frame:
        with open(self.path) as fh:
            lines = fh.read().splitlines()
        k = self._starts[index]
        head = lines[k].split()
        step, strain, lx, ly, offset = int(head[1]), *map(float, head[2:6])
        n = int(lines[k + 1])
        try:
            data = np.array([line.split() for line in lines[k + 2 : k + 2 + n]], dtype=float).reshape(n, 3)
        except ValueError as exc:
            raise FrameError(f"{self.path}, frame {index} (line {k + 3}): expected {n} lines 'x y r': {exc}") from None
        return Frame(data[:, :2], data[:, 2], Box.lees_edwards([lx, ly], offset), step=step, strain=strain,
                     source=f"{self.path}, frame {index}")


def sniff(path: str) -> bool:
    with open(path, "rb") as fh:
        return fh.read(6) == b"frame "


@dataclass
class LargestCluster(Metric):
    """Fraction of particles in the largest connected cluster of a layer."""

    name = "largest_cluster"
    description = "fraction of particles in the largest cluster; number of clusters (>= 2 particles)"
    units = {"largest_fraction": "fraction of particles", "clusters": "count"}

    def compute(self, frame: Frame, layer: str) -> dict[str, float]:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        edges = layer_edges(frame, layer)
        graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(frame.n, frame.n))
        _, labels = connected_components(graph, directed=False)
        sizes = np.bincount(labels)
        return {"largest_fraction": sizes.max() / frame.n if frame.n else 0.0,
                "clusters": float(np.count_nonzero(sizes >= 2))}


@hookimpl
def cfntool_register_readers(registry) -> None:
    registry.add_reader(ReaderSpec(name="xyr", open=lambda path, **_: XyrTrajectory(path), patterns=("*.xyr",),
                                   sniff=sniff, description="example: frames of 'x y radius' lines"))


@hookimpl
def cfntool_register_metrics(registry) -> None:
    registry.add_metric(LargestCluster)
