"""H5MD 1.1 reader and streaming writer (plugin ``h5md``): cfntool's interchange format.

Layout written (every time-dependent element is a group with ``step``, ``time``, ``value``)::

    /h5md                      version = [1, 1]; author/name; creator/name, version
    /particles/all/position    value [frame][N][D]  (wrapped into the box)
    /particles/all/{velocity,force}                  when the frames have them
    /particles/all/{id,species,radius}                value [frame][N]
    /particles/all/box         attrs dimension, boundary ("periodic"/"none" per axis)
         edges                 value [frame][D], or [frame][D][D] (rows = edge vectors) when tilted
         offset                value [frame][D]  (the box origin)
    /observables/<name>        strain, shear_rate, stress [D][D], viscosity, contact_count [3] ...
    /connectivity/contacts     value [frame][Nmax][2] particle indices, fill -1; attr particles_group
    /connectivity/contacts_force_normal      value [frame][Nmax]     (fill NaN)
    /connectivity/contacts_force_tangential  value [frame][Nmax][D]  (fill NaN)
    /connectivity/contacts_state             value [frame][Nmax]     (fill 0 = no contact)
    /parameters                scalar datasets (mu, phi, ...); nested values as JSON strings

The writer streams frame by frame into ``NAME.partial`` and renames it when closed without
error, so a crash never leaves a file that looks complete. ``resume=True`` reopens a partial
file and truncates it to a given number of frames (for restarted simulations).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cfntool import Box, Contacts, Frame, FrameError, ReaderSpec, Trajectory, WriterSpec, hookimpl
from cfntool.atomic import partial_path

PARTICLES = "/particles/all"
CONTACT_FIELDS = {  # dataset suffix -> (Contacts attribute, fill value)
    "": ("pairs", -1),
    "_force_normal": ("normal_force", np.nan),
    "_force_tangential": ("tangential_force", np.nan),
    "_state": ("state", 0),
}
HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def _compression() -> dict[str, Any]:
    return {"compression": "gzip", "compression_opts": 4, "shuffle": True}


class H5MDWriter:
    """Streams frames into an H5MD file; use as a context manager or call ``close()``."""

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: Mapping[str, Any] | None = None,
        *,
        resume: bool = False,
        resume_frames: int | None = None,
        creator: str = "cfntool",
    ) -> None:
        import h5py

        from cfntool import __version__

        self.path = Path(path)
        self.tmp = partial_path(self.path)
        self.tmp.parent.mkdir(parents=True, exist_ok=True)
        if resume and self.tmp.exists():
            self.h5 = h5py.File(self.tmp, "a")
            self.n_frames = int(self.h5[f"{PARTICLES}/position/step"].shape[0])
            if resume_frames is not None:
                if resume_frames > self.n_frames:
                    raise FrameError(
                        f"{self.tmp}: cannot resume at frame {resume_frames}; the partial file has {self.n_frames}"
                    )
                self._truncate(resume_frames)
            return
        self.h5 = h5py.File(self.tmp, "w")
        self.n_frames = 0
        root = self.h5.create_group("h5md")
        root.attrs["version"] = np.array([1, 1], dtype=np.int32)
        root.create_group("author").attrs["name"] = os.environ.get("USER", "cfntool user")
        creator_group = root.create_group("creator")
        creator_group.attrs["name"] = creator
        creator_group.attrs["version"] = __version__
        params = self.h5.create_group("parameters")
        for key, value in (metadata or {}).items():
            params[key] = _parameter_value(value)

    # -- element helpers ------------------------------------------------------------------
    def _element(self, name: str, shape: tuple[int, ...], dtype: Any, fill: Any) -> Any:
        """The time-dependent group ``name``, created on first use.

        An element that first appears after frame 0 (an observable, contacts) gets the
        earlier frames' step and time and ``fill`` values for them.
        """
        if name in self.h5:
            return self.h5[name]
        group = self.h5.create_group(name)
        n = self.n_frames
        group.create_dataset("step", shape=(n,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
        group.create_dataset("time", shape=(n,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
        if n:
            group["step"][...] = self.h5[f"{PARTICLES}/position/step"][:n]
            group["time"][...] = self.h5[f"{PARTICLES}/position/time"][:n]
        # contact lists grow in width: chunk them by frame and 1024 contacts
        widths = [1024 if name.startswith("/connectivity") and k == 0 else max(1, s) for k, s in enumerate(shape)]
        row_bytes = int(np.prod(widths)) * np.dtype(dtype).itemsize
        group.create_dataset(
            "value",
            shape=(n, *shape),
            maxshape=(None,) + (None,) * len(shape),
            dtype=dtype,
            chunks=(max(1, min(256, 2**18 // row_bytes)), *widths),
            fillvalue=fill,
            **_compression(),
        )
        return group

    def _put(self, name: str, value: np.ndarray, frame: Frame, fill: Any) -> None:
        """Append ``value`` as this frame's row of element ``name`` (widening it if needed)."""
        value = np.asarray(value)
        group = self._element(name, value.shape, value.dtype, fill)
        data = group["value"]
        row = self.n_frames
        if data.ndim != value.ndim + 1:
            raise FrameError(
                f"{self.path}: {name} of frame {row} has shape {value.shape}; earlier frames had {data.shape[1:]}"
            )
        data.resize((row + 1, *[max(a, b) for a, b in zip(data.shape[1:], value.shape)]))
        data[(row,) + tuple(slice(0, s) for s in value.shape)] = value
        for key, v in (("step", frame.step), ("time", frame.time)):
            group[key].resize((row + 1,))
            group[key][row] = v

    def write(self, frame: Frame) -> None:
        """Append one frame."""
        if self.n_frames and frame.n != self._n:
            raise FrameError(
                f"{self.path}: frame {self.n_frames} has {frame.n} particles; earlier frames have {self._n}"
            )
        self._n = frame.n
        self._write_box(frame)
        self._put(f"{PARTICLES}/position", frame.positions, frame, np.nan)
        self._put(f"{PARTICLES}/id", frame.ids, frame, -1)
        self._put(f"{PARTICLES}/species", frame.types, frame, -1)
        self._put(f"{PARTICLES}/radius", frame.radii, frame, np.nan)
        optional = {"velocity": frame.velocities, "force": frame.forces}
        optional |= {f"cfntool_{k}": v for k, v in frame.properties.items()}
        present = sorted(k for k, v in optional.items() if v is not None)
        if self.n_frames and present != self._optional:
            raise FrameError(
                f"{self.path}: frame {self.n_frames} has per-particle arrays {present}; "
                f"earlier frames had {self._optional}"
            )
        self._optional = present
        for name in present:
            value = np.asarray(optional[name])
            self._put(f"{PARTICLES}/{name}", value, frame, _fill_for(value.dtype))
        self._put("/observables/strain", np.float64(frame.strain), frame, np.nan)
        for name, value in frame.observables.items():
            if name == "strain":
                continue
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise FrameError(f"{self.path}: observable {name!r} of frame {self.n_frames} is not numeric")
            self._put(f"/observables/{name}", arr, frame, _fill_for(arr.dtype))
        if frame.contacts is not None:
            self._write_contacts(frame)
        self._fill_missing_rows()
        self.n_frames += 1

    def _write_box(self, frame: Frame) -> None:
        box = frame.box
        d = box.dimension
        box_group = self.h5.require_group(f"{PARTICLES}/box")
        if "dimension" not in box_group.attrs:
            box_group.attrs["dimension"] = d
            box_group.attrs["boundary"] = np.array(
                ["periodic" if p else "none" for p in box.periodic], dtype=h5_string_dtype()
            )
        tilted = bool(np.any(box.tilt != 0))
        edges_name = f"{PARTICLES}/box/edges"
        if tilted and edges_name in self.h5 and self.h5[f"{edges_name}/value"].ndim == 2:
            self._edges_to_matrix(edges_name)
        as_matrix = tilted or (edges_name in self.h5 and self.h5[f"{edges_name}/value"].ndim == 3)
        self._put(edges_name, box.matrix.T.copy() if as_matrix else box.lengths, frame, np.nan)
        self._put(f"{PARTICLES}/box/offset", box.origin, frame, np.nan)

    def _edges_to_matrix(self, name: str) -> None:
        """Convert stored edge vectors to DxD matrices (first tilted frame after untilted ones)."""
        old = self.h5[name]
        vectors, steps, times = old["value"][...], old["step"][...], old["time"][...]
        del self.h5[name]
        d = vectors.shape[1]
        group = self._element(name, (d, d), np.float64, np.nan)
        group["value"].resize((len(vectors), d, d))
        group["value"][...] = np.stack([np.diag(v) for v in vectors]) if len(vectors) else 0
        for key, data in (("step", steps), ("time", times)):
            group[key].resize((len(data),))
            group[key][...] = data

    def _write_contacts(self, frame: Frame) -> None:
        c = frame.contacts
        group = self.h5.require_group("/connectivity")
        for suffix, (attr, fill) in CONTACT_FIELDS.items():
            value = getattr(c, attr)
            if value is None:
                continue
            if len(c) == 0:  # keep a row for this frame; width 0 grows later
                value = np.asarray(value).reshape((0,) + np.asarray(value).shape[1:])
            self._put(f"/connectivity/contacts{suffix}", value, frame, fill)
        group["contacts"].attrs["particles_group"] = self.h5[PARTICLES].ref

    def _fill_missing_rows(self) -> None:
        """Elements that did not get this frame (e.g. no contacts) still get a step/time row."""
        row = self.n_frames
        step = self.h5[f"{PARTICLES}/position/step"][row]
        time = self.h5[f"{PARTICLES}/position/time"][row]
        for name in self._elements():
            group = self.h5[name]
            if group["step"].shape[0] == row:
                group["value"].resize((row + 1, *group["value"].shape[1:]))
                for key, v in (("step", step), ("time", time)):
                    group[key].resize((row + 1,))
                    group[key][row] = v

    def _elements(self) -> list[str]:
        names: list[str] = []

        def visit(name: str, obj: Any) -> None:
            if hasattr(obj, "keys") and "value" in obj and "step" in obj:
                names.append("/" + name)

        self.h5.visititems(visit)
        return names

    def _truncate(self, n: int) -> None:
        for name in self._elements():
            group = self.h5[name]
            for key in ("step", "time", "value"):
                data = group[key]
                data.resize((n, *data.shape[1:]))
        self.n_frames = n
        if n:
            self._n = int(self.h5[f"{PARTICLES}/position/value"].shape[1])
            names = self.h5[PARTICLES].keys()
            self._optional = sorted(k for k in names if k in ("velocity", "force") or k.startswith("cfntool_"))

    def close(self, success: bool = True) -> Path:
        """Close; on success rename the partial file to the final name."""
        if self.h5.id.valid:
            self.h5.close()
        if success:
            os.replace(self.tmp, self.path)
        return self.path

    def __enter__(self) -> H5MDWriter:
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        # On error the partial file stays (a resumable run can reopen it); it never looks whole.
        self.close(success=exc_type is None)


def h5_string_dtype() -> Any:
    import h5py

    return h5py.string_dtype()


def _fill_for(dtype: np.dtype) -> Any:
    return np.nan if dtype.kind == "f" else -1


def _parameter_value(value: Any) -> Any:
    if isinstance(value, (bool, int, float, np.integer, np.floating)):
        return value
    if isinstance(value, str):
        return value
    return json.dumps(value)


def write_h5md(
    frames: Iterable[Frame], path: str | os.PathLike, metadata: Mapping[str, Any] | None = None, **_: Any
) -> None:
    """Write frames (streamed) to ``path`` atomically."""
    with H5MDWriter(path, metadata) as writer:
        for frame in frames:
            writer.write(frame)


# -- reading ----------------------------------------------------------------------------------
class H5MDTrajectory(Trajectory):
    """Lazy H5MD trajectory; the HDF5 file is opened on first access (and after unpickling)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = str(path)
        self._h5: Any = None
        h5 = self._file()
        self._n_frames = self._count(h5)
        self.metadata = _read_parameters(h5)
        self.metadata["format"] = "h5md"

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_h5"} | {"_h5": None}

    def _file(self) -> Any:
        if self._h5 is None:
            import h5py

            with open(self.path, "rb") as fh:
                if fh.read(8) != HDF5_MAGIC:
                    raise FrameError(f"{self.path}: not an HDF5 file (no HDF5 signature)")
            try:
                self._h5 = h5py.File(self.path, "r")
            except OSError as exc:
                raise FrameError(f"{self.path}: cannot open as HDF5 (truncated or damaged?): {exc}") from None
        return self._h5

    def _need(self, h5: Any, name: str) -> Any:
        if name not in h5:
            raise FrameError(f"{self.path}: missing H5MD item {name} (cfntool needs it)")
        return h5[name]

    def _count(self, h5: Any) -> int:
        if "h5md" not in h5:
            raise FrameError(f"{self.path}: not an H5MD file (no /h5md group)")
        position = self._need(h5, f"{PARTICLES}/position")
        try:
            return int(self._need(h5, f"{PARTICLES}/position/value").shape[0]) if hasattr(position, "keys") else 1
        except OSError as exc:
            raise FrameError(f"{self.path}: cannot read {PARTICLES}/position (truncated?): {exc}") from None

    def __len__(self) -> int:
        return self._n_frames

    def _row(self, h5: Any, name: str, index: int, step: int | None, required: bool = False) -> np.ndarray | None:
        """Value of element ``name`` at frame ``index``: a fixed dataset, or the row with ``step``."""
        if name not in h5:
            if required:
                raise FrameError(f"{self.path}: missing H5MD item {name} (frame {index})")
            return None
        obj = h5[name]
        try:
            if not hasattr(obj, "keys"):
                return obj[()]
            data = obj["value"]
            row = index
            if step is not None and "step" in obj and obj["step"].shape != ():
                steps = obj["step"]
                if row >= steps.shape[0] or steps[row] != step:
                    hits = np.flatnonzero(steps[...] == step)
                    if hits.size == 0:
                        return None
                    row = int(hits[0])
            if row >= data.shape[0]:
                raise FrameError(f"{self.path}: {name}/value has {data.shape[0]} rows; frame {index} is missing")
            return data[row]
        except OSError as exc:
            raise FrameError(f"{self.path}: cannot read {name} at frame {index} (truncated?): {exc}") from None

    def _read(self, index: int) -> Frame:
        h5 = self._file()
        where = f"{self.path}, frame {index}"
        pos_group = h5[f"{PARTICLES}/position"]
        step = int(pos_group["step"][index]) if "step" in pos_group and pos_group["step"].shape != () else index
        time = float(pos_group["time"][index]) if "time" in pos_group and pos_group["time"].shape != () else np.nan
        positions = self._row(h5, f"{PARTICLES}/position", index, None, required=True)
        box = self._box(h5, index, step, where)
        radii = self._row(h5, f"{PARTICLES}/radius", index, step)
        if radii is None:
            diameter = self._row(h5, f"{PARTICLES}/diameter", index, step)
            if diameter is None:
                raise FrameError(f"{where}: no {PARTICLES}/radius (or diameter); cfntool needs particle radii")
            radii = 0.5 * np.asarray(diameter)
        observables: dict[str, Any] = {}
        strain = np.nan
        if "observables" in h5:
            for name in h5["observables"]:
                value = self._row(h5, f"/observables/{name}", index, step)
                if value is None:
                    continue
                if name == "strain":
                    strain = float(value)
                else:
                    observables[name] = value if np.ndim(value) else value.item()
        properties = {
            name[len("cfntool_"):]: self._row(h5, f"{PARTICLES}/{name}", index, step)
            for name in h5[PARTICLES]
            if name.startswith("cfntool_")
        }
        return Frame(
            positions=positions,
            radii=radii,
            box=box,
            ids=self._row(h5, f"{PARTICLES}/id", index, step),
            types=self._row(h5, f"{PARTICLES}/species", index, step),
            velocities=self._row(h5, f"{PARTICLES}/velocity", index, step),
            forces=self._row(h5, f"{PARTICLES}/force", index, step),
            contacts=self._contacts(h5, index, step, box.dimension, where),
            time=time,
            step=step,
            strain=strain,
            observables=observables,
            properties={k: v for k, v in properties.items() if v is not None},
            source=where,
        )

    def _box(self, h5: Any, index: int, step: int, where: str) -> Box:
        group = self._need(h5, f"{PARTICLES}/box")
        d = int(group.attrs.get("dimension", 0))
        if d not in (2, 3):
            raise FrameError(f"{where}: box attribute 'dimension' is {d!r}; expected 2 or 3")
        boundary = [b.decode() if isinstance(b, bytes) else str(b) for b in group.attrs.get("boundary", [])]
        if len(boundary) != d or any(b not in ("periodic", "none") for b in boundary):
            raise FrameError(f"{where}: box attribute 'boundary' is {boundary}; expected {d} of periodic/none")
        edges = np.asarray(self._row(h5, f"{PARTICLES}/box/edges", index, step, required=True), dtype=float)
        origin = self._row(h5, f"{PARTICLES}/box/offset", index, step)
        periodic = [b == "periodic" for b in boundary]
        if edges.shape == (d,):
            return Box(edges, origin, periodic, source=where)
        if edges.shape != (d, d):
            raise FrameError(f"{where}: box edges have shape {edges.shape}; expected ({d},) or ({d}, {d})")
        h = edges.T  # rows are edge vectors
        if np.any(np.tril(h, -1) != 0):
            raise FrameError(f"{where}: box edge vectors must be upper-triangular (a along x, b in the xy plane)")
        tilt = [h[0, 1]] if d == 2 else [h[0, 1], h[0, 2], h[1, 2]]
        return Box(np.diag(h), origin, periodic, tilt, source=where)

    def _contacts(self, h5: Any, index: int, step: int, d: int, where: str) -> Contacts | None:
        rows = {
            suffix: self._row(h5, f"/connectivity/contacts{suffix}", index, step) for suffix in CONTACT_FIELDS
        }
        pairs = rows[""]
        if pairs is None:
            return None
        pairs = np.asarray(pairs).reshape(-1, 2)
        used = pairs[:, 0] >= 0
        if np.any(pairs[~used] != -1):
            raise FrameError(f"{where}: /connectivity/contacts mixes fill (-1) and indices in a row")
        m = int(used.sum())
        if not used[:m].all():
            raise FrameError(f"{where}: /connectivity/contacts has fill rows before used rows")

        def cut(suffix: str, width: tuple[int, ...]) -> np.ndarray | None:
            value = rows[suffix]
            return None if value is None else np.asarray(value)[:m].reshape((m, *width))

        state = cut("_state", ())
        return Contacts(
            pairs[:m], state, cut("_force_normal", ()), cut("_force_tangential", (d,)), dimension=d, source=where
        )


def _read_parameters(h5: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, dset in h5.get("parameters", {}).items():
        value = dset[()]
        if isinstance(value, bytes):
            value = value.decode()
        if isinstance(value, str):
            try:
                value = json.loads(value)
            except ValueError:
                pass
        elif isinstance(value, np.generic):
            value = value.item()
        out[key] = value
    return out


def sniff_h5md(path: str) -> bool:
    """An HDF5 file with an /h5md group."""
    p = Path(path)
    if not p.is_file():
        return False
    with open(p, "rb") as fh:
        if fh.read(8) != HDF5_MAGIC:
            return False
    import h5py

    with h5py.File(p, "r") as h5:
        return "h5md" in h5


def open_h5md(path: str, **_: Any) -> H5MDTrajectory:
    return H5MDTrajectory(path)


@hookimpl
def cfntool_register_readers(registry) -> None:
    registry.add_reader(
        ReaderSpec(
            name="h5md",
            open=open_h5md,
            patterns=("*.h5md", "*.h5"),
            sniff=sniff_h5md,
            description="H5MD 1.1 (HDF5): particles, box, observables, contacts in /connectivity",
        )
    )


@hookimpl
def cfntool_register_writers(registry) -> None:
    registry.add_writer(
        WriterSpec(name="h5md", write=write_h5md, patterns=("*.h5md", "*.h5"), description="H5MD 1.1 (HDF5)")
    )
