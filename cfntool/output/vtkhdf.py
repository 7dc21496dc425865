"""Temporal VTKHDF 2.x writer (our own, on h5py): one file, one dataset with time steps.

Layout: ``/VTKHDF`` is a PartitionedDataSetCollection (Version 2.2) with one block per
drawn object (particles, contacts, box, voids_<layer>), each an UnstructuredGrid (vertex,
line, quad or hexahedron cells) with its own ``Steps`` group; all blocks share the step
count and time values, and ``/VTKHDF/Assembly`` links them by name. Data of every step is
appended to flat datasets; ``Steps`` holds the offsets that slice one step out.

Why UnstructuredGrid for vertices and lines too: VTK 9.7's vtkHDFReader misplaces the cell
offsets of a temporal PolyData step that follows a step without cells (a frame with no
contacts, a layer with no void cell); it does so with files from VTK's own vtkHDFWriter too.
Its UnstructuredGrid path reads the same sequences correctly.

Static data is stored once: an array (or the points, or the topology) equal to the one of
the previous step is not written again, its offset is repeated. A topology change appends
a new "part" (NumberOfPoints, NumberOfCells, Types, Offsets, Connectivity); the reader
locates a step's cell offsets from CellOffsets and PartOffsets (each part's Offsets has one
extra entry), which is why a part is appended exactly when the topology or the point count
changes, and repeated otherwise.

Appends are buffered and written as large contiguous slabs (flushed every ~64 MiB), so
memory stays bounded while writes stay big. The file is written under a temporary name and
renamed when closed without error. ``/cfntool`` (outside the VTKHDF scope) keeps the strain,
time, step and frame index of every step and which of them is the time axis.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path
from ..frame import FrameError
from .geometry import Block
from .scene import Stamp, choose_time

VERSION = (2, 2)
FLUSH_BYTES = 64 << 20
CHUNK_BYTES = 1 << 20


class _Column:
    """An appendable dataset: appends are kept in memory and written in one slab per flush."""

    def __init__(self, writer: VTKHDFWriter, group: Any, name: str) -> None:
        self.writer, self.group, self.name = writer, group, name
        self.rows = 0
        self.pending: list[np.ndarray] = []
        self.dataset: Any = None
        self.dtype: np.dtype | None = None
        self.tail: tuple[int, ...] | None = None

    def append(self, values: np.ndarray) -> int:
        """Queue ``values`` (rows, ...); returns the row offset they will have."""
        values = np.asarray(values)
        if self.dtype is None:
            self.dtype, self.tail = values.dtype, values.shape[1:]
        elif values.shape[1:] != self.tail:
            raise FrameError(f"{self.writer.path}: {self.group.name}/{self.name} has shape {values.shape[1:]} per "
                             f"row in this frame; earlier frames had {self.tail}")
        offset = self.rows
        self.pending.append(values)
        self.rows += values.shape[0]
        self.writer.pending_bytes += values.nbytes
        return offset

    def flush(self) -> None:
        if not self.pending and self.dataset is not None:
            return
        data = np.concatenate(self.pending) if self.pending else np.zeros((0, *(self.tail or ())), self.dtype or "i8")
        self.pending.clear()
        if self.dataset is None:
            row_bytes = max(1, int(np.prod(data.shape[1:], dtype=np.int64)) * data.dtype.itemsize)
            chunk_rows = int(min(max(data.shape[0], 1), max(1, CHUNK_BYTES // row_bytes)))
            self.dataset = self.group.create_dataset(
                self.name, data=data, maxshape=(None, *data.shape[1:]), chunks=(chunk_rows, *data.shape[1:])
            )
            return
        start = self.dataset.shape[0]
        self.dataset.resize(start + data.shape[0], axis=0)
        self.dataset[start:] = data


class _Array:
    """A column whose value is stored once while it does not change between steps."""

    def __init__(self, column: _Column) -> None:
        self.column = column
        self.last: np.ndarray | None = None
        self.offset = 0

    def put(self, values: np.ndarray) -> int:
        if self.last is not None and self.last.shape == values.shape and np.array_equal(self.last, values):
            return self.offset
        if self.column.dtype is not None:
            values = values.astype(self.column.dtype, copy=False)
        self.offset = self.column.append(values)
        self.last = values
        return self.offset


class _BlockWriter:
    """One UnstructuredGrid block of the collection and its step offsets."""

    def __init__(self, writer: VTKHDFWriter, group: Any, first: Block) -> None:
        self.writer, self.group = writer, group
        self.cell_type = first.cell_type
        self.point_names = list(first.point_data)
        self.cell_names = list(first.cell_data)
        col = self._column
        self.points = _Array(col("Points"))
        self.point_arrays = {k: _Array(col(k, "PointData")) for k in self.point_names}
        self.cell_arrays = {k: _Array(col(k, "CellData")) for k in self.cell_names}
        self.topology = {k: col(k) for k in ("NumberOfPoints", "NumberOfCells", "NumberOfConnectivityIds", "Types",
                                             "Offsets", "Connectivity")}
        self.cells_written = self.ids_written = self.parts = 0
        self.part = self.part_cells = self.part_ids = 0
        self.last_topology: tuple[int, np.ndarray] | None = None
        self.steps: dict[str, list[int]] = {k: [] for k in ("PartOffsets", "PointOffsets", "CellOffsets",
                                                            "ConnectivityIdOffsets")}
        self.point_offsets: dict[str, list[int]] = {k: [] for k in self.point_names}
        self.cell_offsets: dict[str, list[int]] = {k: [] for k in self.cell_names}

    def _column(self, name: str, subgroup: str = "") -> _Column:
        group = self.group.require_group(subgroup) if subgroup else self.group
        column = _Column(self.writer, group, name)
        self.writer.columns.append(column)
        return column

    def write(self, block: Block, where: str) -> None:
        if block.cell_type != self.cell_type:
            raise FrameError(f"{where}: block {self.group.name} changes cell type")
        for kind, names, data in (("point", self.point_names, block.point_data),
                                  ("cell", self.cell_names, block.cell_data)):
            if list(data) != names:
                raise FrameError(f"{where}: {self.group.name} has {kind} arrays {sorted(data)}; earlier frames had "
                                 f"{sorted(names)} (every frame of a series needs the same arrays)")
        self.steps["PointOffsets"].append(self.points.put(block.points))
        self._write_topology(block)
        for name, array in self.point_arrays.items():
            self.point_offsets[name].append(array.put(np.asarray(block.point_data[name])))
        for name, array in self.cell_arrays.items():
            self.cell_offsets[name].append(array.put(np.asarray(block.cell_data[name])))

    def _write_topology(self, block: Block) -> None:
        """Append a part when the cells or the point count change; else repeat the last part."""
        last = self.last_topology
        if last is None or last[0] != block.n_points or not np.array_equal(last[1], block.cells):
            self.part, self.part_cells, self.part_ids = self.parts, self.cells_written, self.ids_written
            m, k = block.cells.shape
            top = self.topology
            top["NumberOfPoints"].append(np.array([block.n_points], np.int64))
            top["NumberOfCells"].append(np.array([m], np.int64))
            top["NumberOfConnectivityIds"].append(np.array([m * k], np.int64))
            top["Types"].append(np.full(m, block.cell_type, np.uint8))
            top["Offsets"].append(np.arange(m + 1, dtype=np.int64) * k)
            top["Connectivity"].append(block.cells.astype(np.int64, copy=False).ravel())
            self.parts += 1
            self.cells_written += m
            self.ids_written += m * k
            self.last_topology = (block.n_points, block.cells.copy())
        self.steps["PartOffsets"].append(self.part)
        self.steps["CellOffsets"].append(self.part_cells)
        self.steps["ConnectivityIdOffsets"].append(self.part_ids)

    def finish(self, values: np.ndarray) -> None:
        steps = self.group.create_group("Steps")
        steps.attrs["NSteps"] = len(values)
        steps.create_dataset("Values", data=values)
        for name, rows in self.steps.items():
            data = np.asarray(rows, dtype=np.int64)
            steps.create_dataset(name, data=data[:, None] if name in ("CellOffsets", "ConnectivityIdOffsets") else data)
        steps.create_dataset("NumberOfParts", data=np.ones(len(values), np.int64))
        for group_name, offsets in (("PointDataOffsets", self.point_offsets), ("CellDataOffsets", self.cell_offsets)):
            group = steps.create_group(group_name)
            for name, rows in offsets.items():
                group.create_dataset(name, data=np.asarray(rows, dtype=np.int64))
        for sub in ("PointData", "CellData"):
            self.group.require_group(sub)


class VTKHDFWriter:
    """Streams scenes (a dict of blocks per frame) into a temporal VTKHDF file.

    Use as a context manager; ``write(blocks, stamp)`` per frame. Every frame must give the
    same blocks with the same arrays. The time axis is chosen when the file is closed
    (:func:`cfntool.output.scene.choose_time`).
    """

    def __init__(self, path: str | os.PathLike, attributes: Mapping[str, Any] | None = None) -> None:
        import h5py

        self.path = Path(path)
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(self.path))
        self.h5 = h5py.File(tmp, "w", track_order=True)
        self.root = self.h5.create_group("VTKHDF", track_order=True)
        self.root.attrs["Version"] = np.array(VERSION, np.int64)
        self.root.attrs.create("Type", np.bytes_("PartitionedDataSetCollection"))
        self.assembly = self.root.create_group("Assembly", track_order=True)
        self.info = self.h5.create_group("cfntool")
        for key, value in (attributes or {}).items():
            self.info.attrs[key] = value
        self.blocks: dict[str, _BlockWriter] = {}
        self.columns: list[_Column] = []
        self.stamps: list[Stamp] = []
        self.pending_bytes = 0
        self.time_quantity = ""

    def write(self, blocks: Mapping[str, Block], stamp: Stamp) -> None:
        where = f"{self.path}: frame {stamp.index}"
        if not self.blocks:
            for index, (name, block) in enumerate(blocks.items()):
                group = self.root.create_group(name, track_order=True)
                group.attrs["Version"] = np.array(VERSION, np.int64)
                group.attrs.create("Type", np.bytes_("UnstructuredGrid"))
                group.attrs["Index"] = index
                self.assembly[name] = _soft_link(f"/VTKHDF/{name}")
                self.blocks[name] = _BlockWriter(self, group, block)
        elif list(blocks) != list(self.blocks):
            raise FrameError(f"{where} has blocks {list(blocks)}; earlier frames had {list(self.blocks)}")
        for name, block in blocks.items():
            self.blocks[name].write(block, where)
        self.stamps.append(stamp)
        if self.pending_bytes >= FLUSH_BYTES:
            self.flush()

    def flush(self) -> None:
        for column in self.columns:
            column.flush()
        self.pending_bytes = 0

    def close(self) -> str:
        """Finish the file and rename it into place; returns the time quantity used."""
        if not self.stamps:
            raise FrameError(f"{self.path}: no frames to write")
        self.flush()
        self.time_quantity, values = choose_time(self.stamps)
        for block in self.blocks.values():
            block.finish(values)
        self.info.attrs["time_quantity"] = self.time_quantity
        for name in ("index", "step", "time", "strain"):
            self.info.create_dataset(name, data=np.array([getattr(s, name) for s in self.stamps]))
        self.h5.close()
        self._stack.close()
        return self.time_quantity

    def __enter__(self) -> VTKHDFWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
            return
        self.h5.close()
        self._stack.__exit__(exc_type, exc, tb)  # deletes the temporary file


def _soft_link(target: str) -> Any:
    import h5py

    return h5py.SoftLink(target)


def write_vtkhdf(path: str | os.PathLike, scenes: Iterable[tuple[Mapping[str, Block], Stamp]],
                 attributes: Mapping[str, Any] | None = None) -> str:
    """Write ``(blocks, stamp)`` pairs as one temporal VTKHDF file; returns the time quantity."""
    writer = VTKHDFWriter(path, attributes)
    with writer:
        for blocks, stamp in scenes:
            writer.write(blocks, stamp)
    return writer.time_quantity
