"""ParaView collection (.pvd) of per-frame .vtp/.vtu files, written with pyvista.

``NAME.pvd`` lists, for every frame, one file per block (``NAME/<block>_<frame>.vtp`` or
``.vtu``) as ``<DataSet timestep=T part=P name=BLOCK>``; ParaView opens it as one multiblock
dataset with time steps T. Each file is written under a temporary name and renamed; the
index is written last (atomically), once the time axis is known, so an interrupted run never
leaves an index pointing at missing files. Each file carries field data strain, time, step
and frame (its index in the trajectory).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from ..atomic import atomic_path, write_text
from ..frame import FrameError
from .geometry import VTK_VERTEX, Block
from .scene import Stamp, choose_time


def to_pyvista(block: Block) -> Any:
    """A pyvista PolyData (vertex/line blocks) or UnstructuredGrid holding ``block``'s arrays."""
    import pyvista as pv

    m, k = block.cells.shape
    if block.is_polydata:
        flat = np.hstack([np.full((m, 1), k, np.int64), block.cells]).ravel()
        mesh = pv.PolyData()  # built empty: PolyData(points) alone would add a vertex per point
        mesh.points = block.points
        setattr(mesh, "verts" if block.cell_type == VTK_VERTEX else "lines", flat)
    else:
        mesh = pv.UnstructuredGrid({block.cell_type: block.cells}, block.points)
    for name, values in block.point_data.items():
        mesh.point_data[name] = np.asarray(values)
    for name, values in block.cell_data.items():
        mesh.cell_data[name] = np.asarray(values)
    return mesh


class PVDWriter:
    """Writes a frame's blocks to NAME/<block>_<frame>.<ext> and the NAME.pvd index at close."""

    def __init__(self, path: str | os.PathLike, compression: str | None = "zlib") -> None:
        self.path = Path(path)
        self.data_dir = self.path.with_suffix("")
        self.compression = compression
        self.entries: list[tuple[int, str, str]] = []  # (frame position, block name, relative file)
        self.stamps: list[Stamp] = []
        self.block_names: list[str] | None = None
        self.time_quantity = ""

    def write(self, blocks: Mapping[str, Block], stamp: Stamp) -> None:
        if self.block_names is None:
            self.block_names = list(blocks)
            self.data_dir.mkdir(parents=True, exist_ok=True)
        elif list(blocks) != self.block_names:
            raise FrameError(f"{self.path}: frame {stamp.index} has blocks {list(blocks)}; "
                             f"earlier frames had {self.block_names}")
        position = len(self.stamps)
        for name, block in blocks.items():
            mesh = to_pyvista(block)
            for key in ("strain", "time", "step", "index"):
                mesh.field_data["frame" if key == "index" else key] = np.array([getattr(stamp, key)])
            ext = ".vtp" if block.is_polydata else ".vtu"
            final = self.data_dir / f"{name}_{stamp.index:06d}{ext}"
            with atomic_path(final) as tmp:
                mesh.save(tmp, binary=True, compression=self.compression)
            self.entries.append((position, name, f"{self.data_dir.name}/{final.name}"))
        self.stamps.append(stamp)

    def close(self) -> str:
        """Write the index; returns the time quantity used."""
        if not self.stamps:
            raise FrameError(f"{self.path}: no frames to write")
        self.time_quantity, values = choose_time(self.stamps)
        part = {name: k for k, name in enumerate(self.block_names or [])}
        lines = [
            '<?xml version="1.0"?>',
            '<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">',
            f"  <!-- cfntool: time = {self.time_quantity} -->",
            "  <Collection>",
        ]
        for position, name, file in self.entries:
            time = float(values[position])
            lines.append(f'    <DataSet timestep="{time!r}" part="{part[name]}" name={quoteattr(name)} '
                         f"file={quoteattr(file)}/>")
        lines += ["  </Collection>", "</VTKFile>", ""]
        write_text(self.path, "\n".join(lines))
        return self.time_quantity

    def __enter__(self) -> PVDWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()


def write_pvd(path: str | os.PathLike, scenes: Iterable[tuple[Mapping[str, Block], Stamp]],
              compression: str | None = "zlib") -> str:
    """Write ``(blocks, stamp)`` pairs as NAME.pvd + NAME/ files; returns the time quantity."""
    writer = PVDWriter(path, compression)
    with writer:
        for blocks, stamp in scenes:
            writer.write(blocks, stamp)
    return writer.time_quantity
