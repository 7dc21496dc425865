"""Helpers shared by the commands (cfntool.cliutil) and the one cache variable (cfntool.cache)."""

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from cfntool import UsageError
from cfntool.cache import CACHE_ENV, cache_dir
from cfntool.cliutil import parse_assignments, parse_metric_options, parse_value, split_list


def test_split_list_and_values():
    assert split_list(" edges, geodesic,,voids ") == ["edges", "geodesic", "voids"]
    assert split_list(None) == [] and split_list("") == []
    assert parse_value("3") == 3 and parse_value("2e4") == 2e4 and parse_value("true") is True
    assert parse_value("[1, 2]") == [1, 2] and parse_value("sampled") == "sampled"


def test_metric_options():
    assert parse_metric_options(["geodesic.variant=sampled", "voids.cell=2", "geodesic.samples=64"]) == {
        "geodesic": {"variant": "sampled", "samples": 64}, "voids": {"cell": 2}}
    for bad in ("edges=3", "edges.kmax", ".kmax=3", "edges.=3"):
        with pytest.raises(UsageError, match="is not METRIC.NAME=VALUE"):
            parse_metric_options([bad])


def test_assignments_are_their_own_parser():
    """--set KEY=VALUE: a dotted key is a key, not a metric and an option."""
    assert parse_assignments(["repulsive_length=0.05", "kn_mode=adaptive", "a.b=1"]) == {
        "repulsive_length": 0.05, "kn_mode": "adaptive", "a.b": 1}
    with pytest.raises(UsageError, match="--set 'kn' is not KEY=VALUE"):
        parse_assignments(["kn"])
    with pytest.raises(UsageError, match="--set '=3' is not KEY=VALUE"):
        parse_assignments(["=3"])


def test_simulate_set_option_reaches_the_parameters(monkeypatch):
    """`cfntool simulate --set` goes through parse_assignments into the run's overrides."""
    seen = {}

    def initial_state(spec):
        seen.update(spec.overrides)
        return {}

    import cfntool_plugins.refsim as refsim

    monkeypatch.setattr(refsim, "initial_state", initial_state)
    result = CliRunner().invoke(refsim.simulate, ["--phi", "0.7", "--stress", "1", "--strain", "0", "--set",
                                                  "repulsive_length=0.05", "--set", "kn_mode=adaptive"])
    assert result.exit_code == 0, result.output
    assert seen == {"repulsive_length": 0.05, "kn_mode": "adaptive"}


def test_one_cache_variable(monkeypatch, tmp_path):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert cache_dir("sim") == tmp_path / "sim" and cache_dir("lammps-index") == tmp_path / "lammps-index"
    for off in ("off", "0", "none", "", " OFF "):
        monkeypatch.setenv(CACHE_ENV, off)
        assert cache_dir("sim") is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir("sim") == tmp_path / "xdg" / "cfntool" / "sim"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir("sim") == Path.home() / ".cache" / "cfntool" / "sim"


def test_every_cache_follows_the_variable(monkeypatch, tmp_path):
    from cfntool_plugins.lammps import _source
    from cfntool_plugins.refsim import cache_dir as sim_cache

    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert _source.cache_dir() == tmp_path / "lammps-index" and sim_cache() == tmp_path / "sim"
    monkeypatch.setenv(CACHE_ENV, "off")
    assert _source.cache_dir() is None
    first, second = sim_cache(), sim_cache()  # the simulator still needs a place: a fresh temporary directory
    assert first.is_dir() and second.is_dir() and first != second
    shutil.rmtree(first), shutil.rmtree(second)


def test_collector_pause_lasts_until_the_first_frame_and_freezes_what_was_built(monkeypatch):
    """collector_paused (around the simulate command) turns cyclic collection off; the first progress report turns
    it back on after gc.freeze(), and so does the block's end if no frame came (a --strain 0 run, an error);
    without a pause, resume_collector does nothing (library callers of StrainBar, e.g. the sim: source in a
    notebook, keep their collector and their objects unfrozen)."""
    import gc

    import cfntool.cliutil as cu

    frozen = []
    monkeypatch.setattr(gc, "freeze", lambda: frozen.append(True))
    assert gc.isenabled()
    cu.resume_collector()
    assert gc.isenabled() and not frozen
    with cu.collector_paused():
        assert not gc.isenabled()
        with cu.StrainBar(1.0, quiet=True) as bar:
            bar.progress(0.5, {"viscosity": 1.0})
            assert gc.isenabled() and frozen == [True]
            bar.progress(1.0, {})
    assert gc.isenabled() and frozen == [True]
    with pytest.raises(RuntimeError), cu.collector_paused():
        raise RuntimeError("no frame")
    assert gc.isenabled() and frozen == [True, True]
