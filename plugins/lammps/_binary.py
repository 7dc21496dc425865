"""LAMMPS binary dumps (``dump custom``/``dump atom`` to a ``*.bin`` file).

Layout of one frame, as written by LAMMPS built with the default integer sizes (64-bit
``bigint`` for timestep and atom count), in the machine's byte order:

    [int64 -len(magic), magic ("DUMPCUSTOM"/"DUMPATOM"), int32 endian (1), int32 revision]
    int64 timestep, int64 natoms, int32 triclinic, int32 boundary[3][2] (0 p, 1 f, 2 s, 3 m),
    float64 xlo xhi ylo yhi zlo zhi (the bounding box), [float64 xy xz yz if triclinic],
    int32 size_one (columns),
    [revision >= 2: int32 len + unit style, int8 has_time + [float64 time], int32 len + column names]
    int32 nchunk, then nchunk times: int32 n, n float64 (n / size_one rows, one chunk per writer rank)

Files without the magic string (LAMMPS before 2021) carry no column names: ``dump atom`` files
are read as ``id type xs ys zs``, other old files are refused with a pointer to binary2txt.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from cfntool import FrameError

from ._text import TextIndex

BOUNDARY = "pfsm"
ATOM_COLUMNS = ("id", "type", "xs", "ys", "zs")


def _reader(f: Any, path: str, frame: int):
    def take(n: int, what: str) -> bytes:
        pos = f.tell()
        data = f.read(n)
        if len(data) < n:
            raise _Short(f"{path} (frame {frame}), byte {pos}: file ends inside {what}")
        return data

    return take


class _Short(FrameError):
    pass


def scan(path: str) -> TextIndex:
    """Index every frame of a binary dump by walking its headers and chunk sizes."""
    rows: dict[str, list[Any]] = {k: [] for k in ("start", "data", "end", "line", "data_line", "timestep", "count",
                                                 "time", "box", "triclinic", "layout", "size_one")}
    layouts: list[list[Any]] = []
    truncated = None
    with open(path, "rb") as f:
        f.seek(0, 2)
        size = f.tell()
        f.seek(0)
        if size == 0:
            raise FrameError(f"{path}: empty file (0 bytes, no frame)")
        frame = 0
        while f.tell() < size:
            start = f.tell()
            take = _reader(f, path, frame)
            try:
                header = _header(take, path, frame, start)
                data = f.tell()
                nchunk = struct.unpack(header["e"] + "i", take(4, "the chunk count"))[0]
                total = 0
                for _ in range(nchunk):
                    n = struct.unpack(header["e"] + "i", take(4, "a chunk size"))[0]
                    if n < 0:
                        raise FrameError(f"{path} (frame {frame}), byte {f.tell() - 4}: negative chunk size {n}")
                    total += n
                    if f.tell() + 8 * n > size:
                        raise _Short(f"{path} (frame {frame}), byte {f.tell()}: file ends inside the atom data "
                                     f"({(size - f.tell()) // 8} of {n} values)")
                    f.seek(8 * n, 1)
            except _Short as exc:
                truncated = str(exc)
                break
            size_one, natoms = header["size_one"], header["natoms"]
            if total != natoms * size_one:
                raise FrameError(f"{path} (frame {frame}), byte {start}: header says {natoms} atoms x {size_one} "
                                 f"columns but the chunks hold {total} values")
            layout = [header["magic"], list(header["columns"]), header["boundary"], header["units"],
                      header["e"]]
            if layout not in layouts:
                layouts.append(layout)
            for key, value in (("start", start), ("data", data), ("end", f.tell()), ("line", -1),
                               ("data_line", -1), ("timestep", header["timestep"]), ("count", natoms),
                               ("time", header["time"]), ("box", header["box"]),
                               ("triclinic", header["triclinic"]), ("layout", layouts.index(layout)),
                               ("size_one", size_one)):
                rows[key].append(value)
            frame += 1
    dtypes = {"box": np.float64, "time": np.float64, "triclinic": bool, "layout": np.int32}
    arrays = {k: np.asarray(v, dtype=dtypes.get(k, np.int64)) for k, v in rows.items()}
    if arrays["box"].size == 0:
        arrays["box"] = arrays["box"].reshape(0, 9)
    return TextIndex(arrays, layouts, truncated)


def _header(take, path: str, frame: int, start: int) -> dict[str, Any]:
    where = f"{path} (frame {frame}), byte {start}"
    raw = take(8, "the header")
    little, big = struct.unpack("<q", raw)[0], struct.unpack(">q", raw)[0]
    magic, revision, e = "", 1, "<"
    if little < 0 or big < 0:
        # a negative first word is -len(magic), in one byte order or the other
        n = -little if 0 < -little < 64 else -big
        if not 0 < n < 64:
            raise FrameError(f"{where}: not a LAMMPS binary dump header")
        magic = take(n, "the magic string").decode("latin-1")
        if not magic.startswith("DUMP"):
            raise FrameError(f"{where}: magic string {magic!r}; expected DUMPCUSTOM or DUMPATOM")
        raw = take(4, "the endian flag")
        e = "<" if struct.unpack("<i", raw)[0] == 1 else ">"
        if struct.unpack(e + "i", raw)[0] != 1:
            raise FrameError(f"{where}: unknown endian flag {raw.hex()}")
        (revision,) = struct.unpack(e + "i", take(4, "the revision"))
        (timestep,) = struct.unpack(e + "q", take(8, "the timestep"))
    else:
        timestep = little
    natoms, triclinic = struct.unpack(e + "qi", take(12, "the atom count"))
    if triclinic not in (0, 1):
        raise FrameError(f"{where}: triclinic flag {triclinic} (general triclinic boxes are not supported)")
    bflags = struct.unpack(e + "6i", take(24, "the boundary flags"))
    if any(not 0 <= b < 4 for b in bflags):
        raise FrameError(f"{where}: boundary flags {bflags}; expected 0..3")
    boundary = " ".join(BOUNDARY[bflags[2 * k]] + BOUNDARY[bflags[2 * k + 1]] for k in range(3))
    box = list(struct.unpack(e + "6d", take(48, "the box")))
    box += list(struct.unpack(e + "3d", take(24, "the tilt"))) if triclinic else [0.0, 0.0, 0.0]
    (size_one,) = struct.unpack(e + "i", take(4, "the column count"))
    units, time, columns = "", float("nan"), ()
    if magic and revision > 1:
        (n,) = struct.unpack(e + "i", take(4, "the unit style"))
        units = take(n, "the unit style").decode("latin-1") if n > 0 else ""
        if take(1, "the time flag") != b"\0":
            (time,) = struct.unpack(e + "d", take(8, "the time"))
        (n,) = struct.unpack(e + "i", take(4, "the column names"))
        columns = tuple(take(n, "the column names").decode("latin-1").split())
    elif magic == "DUMPATOM" or (not magic and size_one == len(ATOM_COLUMNS)):
        columns = ATOM_COLUMNS
    if not columns:
        raise FrameError(f"{where}: this binary dump (revision {revision}) names no columns; convert it with "
                         "LAMMPS tools/binary2txt and add the column names to the ITEM: ATOMS line")
    if len(columns) != size_one:
        raise FrameError(f"{where}: {size_one} columns per atom but {len(columns)} names: {' '.join(columns)}")
    if natoms < 0:
        raise FrameError(f"{where}: negative atom count {natoms}")
    return {"magic": magic, "e": e, "timestep": timestep, "natoms": natoms, "triclinic": bool(triclinic),
            "boundary": boundary, "box": box, "size_one": size_one, "units": units, "time": time,
            "columns": columns}


def read_rows(buf: bytearray, natoms: int, size_one: int, endian: str, where: str) -> np.ndarray:
    """The (natoms, size_one) table of one frame from its bytes (nchunk, chunks...)."""
    view = memoryview(buf)
    (nchunk,) = struct.unpack_from(endian + "i", view, 0)
    pos, parts = 4, []
    dtype = np.dtype(endian + "f8")
    for _ in range(nchunk):
        (n,) = struct.unpack_from(endian + "i", view, pos)
        parts.append(np.frombuffer(view, dtype=dtype, count=n, offset=pos + 4))
        pos += 4 + 8 * n
    values = parts[0] if len(parts) == 1 else np.concatenate(parts) if parts else np.zeros(0)
    if values.size != natoms * size_one:
        raise FrameError(f"{where}: {values.size} values; expected {natoms} x {size_one}")
    out = values.reshape(natoms, size_one)
    return out.astype(np.float64) if endian == ">" else out
