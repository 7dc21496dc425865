"""The numeric tokenizer: a whitespace-separated table of numbers in a byte buffer -> float64 array.

A numba kernel walks the bytes once. Numbers with at most 19 significant digits whose value is
m * 10^e with m < 2^53 and |e| <= 22 are converted exactly with one IEEE multiply or divide
(the correctly rounded fast path); any other token (17-digit output, nan, inf, hex) goes to the C
library's ``strtod``, so every value equals what ``float(token)`` gives. Each row must hold
exactly ``ncols`` tokens; the kernel stops at the first defect and reports row, column and byte
offset, which :func:`parse_rows` turns into an error naming file, line and frame.

numba is imported on first use, so importing the plugin stays cheap.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from cfntool import FrameError

#: kernel status codes (the same in ._kernel)
OK, BAD_TOKEN, FEW_COLUMNS, MANY_COLUMNS, EXTRA_DATA = 0, 1, 2, 3, 4


def kernel() -> Callable[..., Any]:
    """The compiled kernel (numba is imported, and the kernel compiled or loaded, on first use)."""
    from ._kernel import parse

    return parse


def parse_rows(
    buf: bytearray, n: int, nrows: int, columns: list[str], *, where: str, first_line: int, offset: int
) -> np.ndarray:
    """Parse ``nrows`` rows of ``len(columns)`` numbers from ``buf[:n]`` (buf[n] must be NUL).

    ``where`` names file and frame; ``first_line`` is the file line of the first row and
    ``offset`` the byte offset of buf[0] in the (uncompressed) file, for error messages.
    """
    ncols = len(columns)
    out = np.empty((nrows, ncols), dtype=np.float64)
    info = np.zeros(4, dtype=np.int64)
    data = np.frombuffer(buf, dtype=np.uint8)
    kernel()(data, n, nrows, ncols, out, info)
    status, row, col, pos = (int(v) for v in info)
    if status == OK:
        return out
    line_start = bytes(buf[:pos]).rfind(b"\n") + 1 if pos else 0
    line_end = bytes(buf[pos : pos + 4096]).find(b"\n")
    text = bytes(buf[line_start : pos + (line_end if line_end >= 0 else 80)]).decode("latin-1")[:200]
    at = f"{where}, line {first_line + row} (byte {offset + pos})"
    if status == BAD_TOKEN:
        token = bytes(buf[pos : pos + 40]).split()[0].decode("latin-1") if pos < n else ""
        raise FrameError(f"{at}: column {col + 1} ({columns[col]!r}) is not a number: {token!r}; line: {text!r}")
    if status == FEW_COLUMNS:
        raise FrameError(f"{at}: row has {col} value(s); expected {ncols} ({' '.join(columns)}); line: {text!r}")
    if status == MANY_COLUMNS:
        raise FrameError(f"{at}: row has more than {ncols} values; expected {ncols} ({' '.join(columns)}); "
                         f"line: {text!r}")
    raise FrameError(f"{at}: unexpected data after the {nrows} rows the header announced: {text!r}")
