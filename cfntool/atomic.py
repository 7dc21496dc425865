"""Atomic output: write to a temporary file next to the target, then rename over it.

A crash or an exception leaves either the old file or no file, never a half-written file
under the final name.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def partial_path(path: str | os.PathLike) -> Path:
    """The name a file has while it is being written (``name.partial``)."""
    p = Path(path)
    return p.with_name(p.name + ".partial")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the same directory; on success rename it to ``path``, on error
    delete it. The temporary name ends like ``path`` (``.tmp-PID-NAME``), so writers that pick
    the format from the extension (pyvista, meshio, matplotlib) still do."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".tmp-{os.getpid()}-{final.name}")
    try:
        yield tmp
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def strict_json(data: Any) -> Any:
    """``data`` with NaN and infinities replaced by None, so the JSON is standard (null)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: strict_json(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [strict_json(v) for v in data]
    return data


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Write standard JSON atomically (undefined values as null)."""
    write_text(path, json.dumps(strict_json(data), indent=2, allow_nan=False) + "\n")
