"""Named arrays of any shape and dtype in GSD ``log/`` chunks, described so that they read back exactly.

GSD chunks hold 1D or 2D arrays of (u)int8..64 and float32/64, or ASCII text. The GSD plugin keeps
a frame's extra arrays in them: per-particle properties (``Frame.properties``) as
``log/particles/cfntool/NAME`` (N rows, HOOMD's place for per-particle quantities), per-contact
properties (``Contacts.properties``) as ``log/bonds/cfntool/NAME`` (one row per bond, the contacts'
order) and observables as ``log/cfntool/obs/NAME``; trailing axes are flattened into the columns,
booleans are stored as uint8, float16 as float32, and text as a JSON list under
``log/cfntool/text/GROUP/NAME``. Arrays of no values have no chunk. Other dtypes (complex, object,
bytes, dates, float128) are an OutputError.

``log/cfntool/fields``, a JSON object in every frame, gives each array's dtype and shape (per row
for properties) and the log chunks the frame holds. gsd's readers give a frame that lacks a chunk
the chunk of frame 0, and fail when frame 0 lacks it too; so every frame has every log name of the
file (:class:`LogNames`), as an empty stand-in where it has no value, and the description says
which chunks are the frame's own.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from cfntool import FrameError, OutputError
from cfntool.atomic import atomic_path

#: log name of the per-frame description: {"chunks": [log names], group: {name: [dtype, shape]}}
FIELDS = "cfntool/fields"
#: where each group's numeric arrays go (+ NAME)
PREFIX = {"particles": "particles/cfntool/", "contacts": "bonds/cfntool/", "observables": "cfntool/obs/"}
#: what the groups hold, for messages
WHAT = {"particles": "per-particle property", "contacts": "contact property", "observables": "observable"}


def chunk_name(group: str, name: str, dtype: np.dtype) -> str:
    """The log name (without ``log/``) of array ``name`` of ``group``."""
    return f"cfntool/text/{group}/{name}" if dtype.kind == "U" else PREFIX[group] + name


def _stored(value: np.ndarray, what: str) -> np.ndarray | str:
    """``value`` as GSD can store it: a native numeric array of a GSD type, or JSON text; else an OutputError."""
    kind, size = value.dtype.kind, value.dtype.itemsize
    if kind == "U":
        return json.dumps(value.tolist())  # ASCII: GSD text chunks take nothing else
    if kind == "b" or (kind == "f" and size == 2):
        return value.astype(np.uint8 if kind == "b" else np.float32)
    if kind in "iu" or (kind == "f" and size in (4, 8)):
        return np.ascontiguousarray(value, dtype=value.dtype.newbyteorder("="))  # gsd copies others, and says so
    raise OutputError(f"{what} has dtype {value.dtype}; GSD stores integers, floats of up to 64 bits, booleans "
                      "and text")


# -- writing ----------------------------------------------------------------------------------
def write_fields(log: dict[str, Any], groups: Mapping[str, Mapping[str, Any] | None], where: str) -> None:
    """Add each group's arrays to ``log``, then the description of them and of every chunk in ``log``;
    ``where`` (file, frame) starts errors. ``particles`` and ``contacts`` arrays have one row per
    particle or contact; the shape recorded for them is a row's. A group given as None (contacts of a
    frame without any) is described as null."""
    fields: dict[str, Any] = {}
    for group, arrays in groups.items():
        fields[group] = None if arrays is None else {}
        for name, raw in (arrays or {}).items():
            value = np.asarray(raw)
            stored = _stored(value, f"{where}: {WHAT[group]} {name!r}")
            per_row = group != "observables"
            fields[group][name] = [value.dtype.str, list(value.shape[1:] if per_row else value.shape)]
            if value.size == 0:
                continue
            if not isinstance(stored, str):
                stored = stored.reshape((len(value), -1) if per_row and value.ndim > 1 else -1)
            log[chunk_name(group, name, value.dtype)] = stored
    fields["chunks"] = sorted([*log, FIELDS])
    log[FIELDS] = json.dumps(fields)


class LogNames:
    """The log names of a file being written. :meth:`complete` gives a frame an empty chunk of each
    earlier frame's name that it lacks; :meth:`late` are the names frame 0 lacks, for
    :func:`add_to_first_frame` (gsd's readers fail on a frame that lacks a chunk frame 0 lacks)."""

    def __init__(self) -> None:
        self._empty: dict[str, np.ndarray] = {}
        self._first: set[str] | None = None

    def complete(self, log: dict[str, Any]) -> None:
        for name, empty in self._empty.items():
            log.setdefault(name, empty)
        for name, value in log.items():
            self._empty.setdefault(name, np.zeros(0, value.dtype if isinstance(value, np.ndarray) else np.uint8))
        if self._first is None:
            self._first = set(log)

    def late(self) -> dict[str, np.ndarray]:
        return {name: empty for name, empty in self._empty.items() if name not in (self._first or ())}


def add_to_first_frame(path: str | os.PathLike, log: Mapping[str, np.ndarray]) -> None:
    """Rewrite the GSD file ``path`` (atomically) with these log chunks added to its frame 0."""
    import gsd.fl

    with atomic_path(path) as tmp:
        with gsd.fl.open(path, "r") as src, gsd.fl.open(tmp, "w", application=src.application, schema=src.schema,
                                                        schema_version=src.schema_version) as dst:
            names = src.find_matching_chunk_names("")
            for k in range(src.nframes):
                for name in names:
                    if src.chunk_exists(frame=k, name=name):
                        dst.write_chunk(name, src.read_chunk(frame=k, name=name))
                for name, value in log.items() if k == 0 else ():
                    dst.write_chunk(f"log/{name}", value)
                dst.end_frame()


# -- reading ----------------------------------------------------------------------------------
def frame_log(log: Mapping[str, Any], where: str) -> tuple[Mapping[str, Any], dict[str, Any] | None]:
    """The chunks the frame holds itself (the ones its description lists; all of them in files without
    one: other writers', older cfntool's) and the description (None when there is none)."""
    if FIELDS not in log:
        return log, None
    try:
        fields = json.loads(str(log[FIELDS]))
        own = set(fields["chunks"])
        for group in WHAT:
            entries = fields.get(group, {})
            fields[group] = None if entries is None else {
                name: (np.dtype(dtype), tuple(int(s) for s in shape)) for name, (dtype, shape) in entries.items()}
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise FrameError(f"{where}: log/{FIELDS} is not cfntool's description of the frame's arrays: "
                         f"{type(exc).__name__}: {exc}") from None
    return {name: value for name, value in log.items() if name in own}, fields


def read_fields(log: Mapping[str, Any], fields: dict[str, Any] | None, group: str, rows: int | None,
                where: str) -> dict[str, Any] | None:
    """The arrays of ``group`` that the description ``fields`` lists, from the frame's ``log`` (``rows`` rows
    each, or None for observables: see :func:`_scalar`); None without a description, or when it
    describes the group as null."""
    if fields is None or fields[group] is None:
        return None
    out: dict[str, Any] = {}
    for name, (dtype, shape) in fields[group].items():
        if rows is not None:
            shape = (rows, *shape)
        key = chunk_name(group, name, dtype)
        if int(np.prod(shape)) == 0:
            out[name] = np.zeros(shape, dtype)
            continue
        if key not in log:
            raise FrameError(f"{where}: log/{key} is missing; log/{FIELDS} lists {WHAT[group]} {name!r}")
        try:
            value = np.array(json.loads(log[key]) if dtype.kind == "U" else log[key]).astype(dtype)
        except (ValueError, TypeError) as exc:
            raise FrameError(f"{where}: log/{key} does not hold {WHAT[group]} {name!r} ({dtype}): {exc}") from None
        if value.size != int(np.prod(shape)):
            raise FrameError(f"{where}: log/{key} has {value.size} values; {WHAT[group]} {name!r} has shape "
                             f"{shape} in log/{FIELDS}")
        out[name] = _scalar(value.reshape(shape))
    return out


def _scalar(value: np.ndarray) -> Any:
    """An array, or a 0-d one as a Python number or text when that keeps its dtype (else a numpy scalar)."""
    if value.ndim:
        return value
    python = value.item()
    return python if np.asarray(python).dtype == value.dtype else value[()]
