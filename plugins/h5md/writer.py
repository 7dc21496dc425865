"""Streaming H5MD 1.1 writer: cfntool's interchange format (layout in docs/formats.md).

Every time-dependent element is a group with ``step``, ``time`` and ``value``. Contacts are
pairs of particle ids, as H5MD 1.1 reads tuples of a group with ``id``, and each of their
properties an element whose rows follow them; per-particle text fields are variable-length UTF-8
strings. The writer streams into ``NAME.partial`` in blocks of frames (``flush`` writes the
buffered ones) and renames it when closed without error, so a crash never leaves a file that
looks complete.
``resume=True`` reopens a partial file and truncates it to a given number of frames (for
restarted simulations).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cfntool import Frame, FrameError, OutputError
from cfntool.atomic import partial_path

from .layout import (
    CONTACT_FIELDS,
    CONTACT_PROPERTY,
    CONTACTS,
    ID_FILL,
    INDEXING_ATTR,
    PARTICLES,
    contact_property_names,
    indexing,
)

#: what a property must keep from frame to frame: the shape of one particle's or contact's value, and its dtype
Signature = tuple[tuple[int, ...], np.dtype]
#: per kind of property: its name in messages (one, several), the frames it is compared with, its rows' letter
PROPERTY_KINDS = {"particle": ("per-particle property", "per-particle properties", "earlier frames", "N"),
                  "contact": ("contact property", "contact properties", "earlier frames with contacts", "M")}


def _compression() -> dict[str, Any]:
    """gzip level 1 with byte shuffling: on the simulator's frames (N = 500, outputs every 0.002 strain) it writes
    files 2 % larger than level 4 at a quarter less CPU per frame (1.6 against 2.1 ms flushing a frame)."""
    return {"compression": "gzip", "compression_opts": 1, "shuffle": True}


def _block_rows(rows: list[tuple[int, np.ndarray]], n0: int, count: int, width: list[int], data: Any) -> np.ndarray:
    """The (count, *width) rows of a buffered block of ``data`` from frame n0 on: the buffered ``rows`` (frame,
    value) in place, ``data``'s fill value where a frame lacks the element or a value is narrower. The common
    case, every frame with a full-width value, is one stack instead of a Python loop over the rows."""
    if len(rows) == count and all(value.shape == tuple(width) for _, value in rows):
        return np.stack([value for _, value in rows]).astype(data.dtype, copy=False)
    block = np.full((count, *width), data.fillvalue, dtype=data.dtype)
    for row, value in rows:
        block[(row - n0,) + tuple(slice(0, s) for s in value.shape)] = value
    return block


# Frames are buffered and each element is resized and written once per block: h5py costs tens of
# microseconds a call, and a frame touches about 30 elements with 6 calls each (about 0.1 s a frame).
BLOCK_FRAMES = 256
BLOCK_BYTES = 32 * 2**20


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
        self._block: dict[str, tuple[list[tuple[int, np.ndarray]], Any, Any]] = {}  # name -> (rows, dtype, fill)
        self._block_steps: list[tuple[int, float]] = []  # (step, time) of the buffered frames
        self._block_bytes = 0
        self._ndim: dict[str, int] = {}  # element -> dimensions of its value (frame axis included), once known
        self._box_ready = False  # the box group and its attributes exist
        self._particle_properties: dict[str, Signature] | None = None  # set by the first frame
        self._contact_properties: dict[str, Signature] | None = None  # set by the first frame with contacts
        if resume and self.tmp.exists():
            self.h5 = h5py.File(self.tmp, "a")
            self.n_frames = self._flushed = int(self.h5[f"{PARTICLES}/position/step"].shape[0])
            if CONTACTS in self.h5 and indexing(self.h5[CONTACTS]) != "id":
                self.h5.close()
                raise FrameError(f"{self.tmp}: its contacts are row indices (written by an older cfntool); "
                                 "cannot append particle ids to them: delete it to start again")
            if resume_frames is not None and resume_frames > self.n_frames:
                raise FrameError(
                    f"{self.tmp}: cannot resume at frame {resume_frames}; the partial file has {self.n_frames}"
                )
            self._truncate(self.n_frames if resume_frames is None else resume_frames)  # also reads what it holds
            self._particle_properties, self._contact_properties = self._stored_properties()
            return
        self.h5 = h5py.File(self.tmp, "w")
        self.n_frames = self._flushed = 0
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
        n = self._flushed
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
        """Buffer ``value`` as this frame's row of element ``name`` (written, widened if needed, by ``flush``)."""
        value = np.array(value)  # a copy: the caller may reuse its arrays
        row = self.n_frames
        ndim = self._stored_ndim(name)
        if ndim and ndim != value.ndim + 1:
            raise FrameError(f"{self.path}: {name} of frame {row} has shape {value.shape}; earlier frames had "
                             f"{ndim - 1} dimensions")
        text = value.dtype.kind == "U"  # numpy's fixed-width unicode; HDF5 takes it as str objects
        rows, _, _ = self._block.setdefault(name, ([], h5_string_dtype() if text else value.dtype, fill))
        rows.append((row, value.astype(object) if text else value))
        self._block_bytes += value.nbytes

    def _stored_ndim(self, name: str) -> int:
        """Dimensions of element ``name``'s value (frame axis included), buffered or in the file; 0 if none.
        Remembered once known: an HDF5 lookup costs tens of microseconds and a frame makes about 30."""
        ndim = self._ndim.get(name)
        if ndim is None:
            if name in self._block:
                ndim = self._block[name][0][0][1].ndim + 1
            elif name in self.h5:
                ndim = self.h5[f"{name}/value"].ndim
            else:
                return 0
            self._ndim[name] = ndim
        return ndim

    def flush(self) -> None:
        """Write the buffered frames: each element resized once, its new rows (``fill`` where a frame lacks it)
        and their step and time written once; then HDF5's own flush."""
        n0, count = self._flushed, len(self._block_steps)
        if count:
            steps = np.array([s for s, _ in self._block_steps], np.int64)
            times = np.array([t for _, t in self._block_steps], np.float64)
            for name in dict.fromkeys([*self._elements(), *self._block]):
                rows, dtype, fill = self._block.get(name, ([], None, None))
                group = self._element(name, rows[0][1].shape, dtype, fill) if rows else self.h5[name]
                data = group["value"]
                width = [max([a] + [v.shape[d] for _, v in rows]) for d, a in enumerate(data.shape[1:])]
                data.resize((n0 + count, *width))
                if rows:
                    data[n0:] = _block_rows(rows, n0, count, width, data)
                for key, values in (("step", steps), ("time", times)):
                    group[key].resize((n0 + count,))
                    group[key][n0:] = values
            if CONTACTS in self.h5:
                self.h5[CONTACTS].attrs["particles_group"] = self.h5[PARTICLES].ref
                self.h5[CONTACTS].attrs[INDEXING_ATTR] = "id"
        self._flushed += count
        self._block, self._block_steps, self._block_bytes = {}, [], 0
        self.h5.flush()

    def write(self, frame: Frame) -> None:
        """Append one frame; a frame refused part way (a FrameError) leaves none of its rows buffered, so
        closing the writer still writes the earlier frames."""
        try:
            self._write(frame)
        except BaseException:
            for rows, _, _ in self._block.values():
                rows[:] = [(row, value) for row, value in rows if row != self.n_frames]
            self._block = {name: entry for name, entry in self._block.items() if entry[0]}
            self._ndim = {}  # an element whose only row was this frame's is unknown again
            raise

    def _write(self, frame: Frame) -> None:
        if self.n_frames and frame.n != self._n:
            raise FrameError(
                f"{self.path}: frame {self.n_frames} has {frame.n} particles; earlier frames have {self._n}"
            )
        if np.any(frame.ids == ID_FILL):
            raise FrameError(f"{self.path}: frame {self.n_frames} has particle id {ID_FILL}, the fill value of "
                             f"{PARTICLES}/id (H5MD: no particle); ids must differ from it")
        self._n = frame.n
        self._write_box(frame)
        self._put(f"{PARTICLES}/position", frame.positions, frame, np.nan)
        self._put(f"{PARTICLES}/id", frame.ids, frame, ID_FILL)
        self._put(f"{PARTICLES}/species", frame.types, frame, -1)
        self._put(f"{PARTICLES}/radius", frame.radii, frame, np.nan)
        optional = {"velocity": frame.velocities, "force": frame.forces}
        present = sorted(k for k, v in optional.items() if v is not None)
        if self.n_frames and present != self._optional:
            raise FrameError(
                f"{self.path}: frame {self.n_frames} has per-particle arrays {present}; "
                f"earlier frames had {self._optional}"
            )
        self._optional = present
        for name in present:
            self._put(f"{PARTICLES}/{name}", optional[name], frame, np.nan)
        properties = {k: np.asarray(v) for k, v in frame.properties.items()}
        particle_properties = self._check_properties("particle", properties, self._particle_properties)
        for name, value in properties.items():
            self._put(f"{PARTICLES}/cfntool_{name}", value, frame, _fill_for(value.dtype))
        self._put("/observables/strain", np.float64(frame.strain), frame, np.nan)
        for name, value in frame.observables.items():
            if name == "strain":
                continue
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise FrameError(f"{self.path}: observable {name!r} of frame {self.n_frames} is not numeric")
            self._put(f"/observables/{name}", arr, frame, _fill_for(arr.dtype))
        contact_properties = self._contact_properties
        if frame.contacts is not None:
            contact_properties = self._write_contacts(frame)
        self._particle_properties, self._contact_properties = particle_properties, contact_properties
        self._block_steps.append((frame.step, frame.time))
        self.n_frames += 1
        if len(self._block_steps) >= BLOCK_FRAMES or self._block_bytes >= BLOCK_BYTES:
            self.flush()

    def _write_box(self, frame: Frame) -> None:
        box = frame.box
        d = box.dimension
        if not self._box_ready:
            box_group = self.h5.require_group(f"{PARTICLES}/box")
            if "dimension" not in box_group.attrs:
                box_group.attrs["dimension"] = d
                box_group.attrs["boundary"] = np.array(
                    ["periodic" if p else "none" for p in box.periodic], dtype=h5_string_dtype()
                )
            self._box_ready = True
        tilted = bool(np.any(box.tilt != 0))
        edges_name = f"{PARTICLES}/box/edges"
        if tilted and self._stored_ndim(edges_name) == 2:
            if edges_name in self.h5:
                self.flush()
                self._edges_to_matrix(edges_name)
            else:  # only buffered rows (a sheared run's first frame has no tilt yet): no flush needed
                rows, dtype, fill = self._block[edges_name]
                self._block[edges_name] = ([(row, np.diag(v)) for row, v in rows], dtype, fill)
                self._ndim[edges_name] = 3
        as_matrix = tilted or self._stored_ndim(edges_name) == 3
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
        self._ndim[name] = 3

    def _write_contacts(self, frame: Frame) -> dict[str, Signature] | None:
        """The contacts' pairs (as ids), forces, states and properties; unknown states are not written (the
        reader reads a frame without a row of them, or with only the fill value, as unknown), nor the
        properties of a frame without contacts (its rows are fill rows, read as no contacts). Returns the
        contact properties later frames are held to."""
        c = frame.contacts
        signatures = self._contact_properties
        if len(c):
            signatures = self._check_properties("contact", c.properties, signatures)
        for suffix, (attr, fill) in CONTACT_FIELDS.items():
            value = getattr(c, attr)
            if value is None or (attr == "state" and not c.states_known):
                continue
            if attr == "pairs":
                value = frame.ids[value]
            if len(c) == 0:  # keep a row for this frame; width 0 grows later
                value = np.asarray(value).reshape((0,) + np.asarray(value).shape[1:])
            self._put(f"{CONTACTS}{suffix}", value, frame, fill)
        if len(c):
            for name, value in c.properties.items():
                self._put(f"{CONTACT_PROPERTY}{name}", value, frame, _fill_for(value.dtype))
        return signatures

    def _check_properties(self, kind: str, arrays: Mapping[str, np.ndarray],
                          first: dict[str, Signature] | None) -> dict[str, Signature]:
        """The ``kind`` properties (:data:`PROPERTY_KINDS`) of this frame: named without '/', numbers or text,
        with the names, row shapes and dtypes of the first frame that had them (``first``; a later dtype must
        cast to it safely), else an OutputError: each is one element, which holds it in every frame. Returns
        the signatures later frames are held to."""
        what, plural, earlier, rows = PROPERTY_KINDS[kind]
        where = f"{self.path}: frame {self.n_frames}"
        found = {name: (value.shape[1:], value.dtype) for name, value in arrays.items()}
        for name, (_, dtype) in found.items():
            if "/" in name:
                raise OutputError(f"{where}: {what} {name!r} has a '/', which cannot be in the name of an H5MD "
                                  "element")
            if dtype.kind not in "biufU":
                raise OutputError(f"{where}: {what} {name!r} has dtype {dtype}; expected numbers or text")
        if first is None:
            return found
        if sorted(found) != sorted(first):
            raise OutputError(f"{where} has {plural} {sorted(found)}; {earlier} had {sorted(first)} (an H5MD "
                              "element holds one property in every frame)")
        for name, (shape, dtype) in found.items():
            shape0, dtype0 = first[name]
            text = dtype0.kind in "OU"  # text stored as HDF5 strings (objects when read from the file)
            if shape != shape0 or (dtype.kind == "U") != text or not (text or np.can_cast(dtype, dtype0)):
                raise OutputError(f"{where}: {what} {name!r} has shape {_rows(rows, shape)} and dtype {dtype}; "
                                  f"{earlier} had {_rows(rows, shape0)} and {dtype0}")
        return first

    def _stored_properties(self) -> tuple[dict[str, Signature] | None, dict[str, Signature] | None]:
        """What :meth:`_check_properties` holds a resumed file's next frames to: its per-particle and contact
        property elements (None before the first frame, and for contacts, before the first frame with
        contacts; no contact properties when it had contacts without them)."""
        if not self.n_frames:
            return None, None
        particles = self.h5[PARTICLES]
        prefix = "cfntool_"
        particle = {k[len(prefix):]: (v["value"].shape[2:], v["value"].dtype) for k, v in particles.items()
                    if k.startswith(prefix)}
        if CONTACTS not in self.h5:
            return particle, None
        stored = {k: self.h5[f"{CONTACT_PROPERTY}{k}/value"] for k in contact_property_names(self.h5)}
        if not stored and self.h5[f"{CONTACTS}/value"].shape[1] == 0:
            return particle, None
        return particle, {k: (v.shape[2:], v.dtype) for k, v in stored.items()}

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
        self.n_frames = self._flushed = n
        if n:
            self._n = int(self.h5[f"{PARTICLES}/position/value"].shape[1])
            self._optional = sorted(k for k in self.h5[PARTICLES].keys() if k in ("velocity", "force"))

    def close(self, success: bool = True) -> Path:
        """Write the buffered frames and close; on success rename the partial file to the final name."""
        if self.h5.id.valid:
            self.flush()
            self.h5.close()
        if success:
            os.replace(self.tmp, self.path)
        return self.path

    def discard(self) -> None:
        """Close without writing the buffered frames, and delete the partial file."""
        if self.h5.id.valid:
            self.h5.close()
        self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> H5MDWriter:
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        # On error the partial file stays (a resumable run can reopen it); it never looks whole.
        self.close(success=exc_type is None)


def h5_string_dtype() -> Any:
    import h5py

    return h5py.string_dtype()


def _rows(rows: str, shape: tuple[int, ...]) -> str:
    """The shape of the values of ``rows`` rows (N particles, M contacts) of one row's ``shape``: '(M,)', '(N, 3)'."""
    return str((rows, *shape)).replace("'", "")


def _fill_for(dtype: np.dtype) -> Any:
    return np.nan if dtype.kind == "f" else "" if dtype.kind == "U" else -1


def _parameter_value(value: Any) -> Any:
    if isinstance(value, (bool, int, float, np.integer, np.floating)):
        return value
    if isinstance(value, str):
        return value
    return json.dumps(value)


def write_h5md(
    frames: Iterable[Frame], path: str | os.PathLike, metadata: Mapping[str, Any] | None = None, **_: Any
) -> None:
    """Write frames (streamed) to ``path`` atomically: on an error nothing is left, not even the partial file,
    which only a writer that resumes (the simulator's) has a use for."""
    writer = H5MDWriter(path, metadata)
    try:
        for frame in frames:
            writer.write(frame)
        writer.close()
    except BaseException:
        writer.discard()
        raise
