"""The package clears its numba cache when any of its sources changed (numba alone would keep the
cached callers of an edited function in another file)."""

from __future__ import annotations

from reference_sim._numba_cache import STAMP, clear_stale_numba_cache


def _cache_files(pkg):
    return sorted(p.name for p in (pkg / "__pycache__").iterdir() if p.suffix in (".nbi", ".nbc"))


def test_cache_cleared_exactly_when_a_source_changes(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "solver.py").write_text("def f(): return 1\n")
    (pkg / "integrator.py").write_text("from .solver import f\n")

    def compiled():
        for name in ("integrator.run-1.py311.nbi", "integrator.run-1.py311.1.nbc"):
            (pkg / "__pycache__" / name).write_bytes(b"x")

    compiled()
    assert clear_stale_numba_cache(pkg)  # no stamp yet: the cache's sources are unknown
    assert _cache_files(pkg) == [] and (pkg / "__pycache__" / STAMP).exists()
    compiled()
    assert not clear_stale_numba_cache(pkg)  # same sources: the cache is kept
    assert len(_cache_files(pkg)) == 2
    (pkg / "solver.py").write_text("def f(): return 2\n")  # an edit in the *callee's* file
    assert clear_stale_numba_cache(pkg)
    assert _cache_files(pkg) == []
    assert not clear_stale_numba_cache(pkg)


def test_cache_elsewhere_is_left_alone(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "a.py").write_text("")
    (pkg / "__pycache__" / "a.f-1.py311.nbi").write_bytes(b"x")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert not clear_stale_numba_cache(pkg)
    assert _cache_files(pkg) == ["a.f-1.py311.nbi"]
