"""Keep numba's on-disk cache of this package consistent with its sources.

numba re-validates a cached function only against the timestamp of the file that defines it, not
against the files whose jitted functions it calls and compiles into itself. After an edit to
solver.py, the cached kernels of integrator.py would still carry the old solver, silently. So on
import the package hashes its own sources and, when the hash differs from the one recorded beside
the cache, deletes the package's cache files: the next use recompiles everything once.
"""

from __future__ import annotations

import hashlib
import os
from itertools import chain
from pathlib import Path

STAMP = "numba_sources.sha256"


def clear_stale_numba_cache(package_dir: Path) -> bool:
    """Delete ``package_dir/__pycache__``'s numba cache files if the package's sources changed since
    they were written; returns True when it cleared. A read-only install, or a cache moved elsewhere
    with NUMBA_CACHE_DIR, is left alone (its sources do not change under it)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    digest = hashlib.sha256()
    for source in sorted(package_dir.glob("*.py")):
        digest.update(source.name.encode() + b"\0" + source.read_bytes() + b"\0")
    cache = package_dir / "__pycache__"
    stamp = cache / STAMP
    try:
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return False
        for stale in chain(cache.glob("*.nbi"), cache.glob("*.nbc")):
            stale.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        return False
    return True
