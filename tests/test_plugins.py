"""The plugin host: entry points, inline plugins, failure isolation, switches, misspelt hooks."""

import types

import numpy as np
import pytest

import cfntool
from cfntool import Metric, PluginError, ReaderSpec, WriterSpec, hookimpl
from cfntool.plugins import PluginHost, PluginWarning


def module(name, **hooks):
    mod = types.ModuleType(name)
    for key, fn in hooks.items():
        setattr(mod, key, hookimpl(fn))
    return mod


class Count(Metric):
    name = "count"
    description = "number of particles"

    def compute(self, frame, layer):
        return {"n": float(frame.n)}


def test_builtins_load_through_entry_points():
    host = PluginHost(raise_errors=True)
    host.load_entry_points()
    info = host.info()
    readers = {r["name"]: r for r in info["readers"]}
    metrics = {m["name"]: m for m in info["metrics"]}
    assert "h5md" in readers and "edges" in metrics
    assert readers["h5md"]["distribution"] == "cfntool" and metrics["edges"]["plugin"] == "edges"
    assert {p["name"] for p in info["plugins"]} >= {"edges", "h5md"}


def test_inline_plugin_registers_reader_writer_metric(tmp_path):
    def readers(registry):
        registry.add_reader(ReaderSpec(name="fake", open=lambda p, **_: None, patterns=("*.fake",)))

    def writers(registry):
        registry.add_writer(WriterSpec(name="fake", write=lambda *a, **k: None, patterns=("*.fake",)))

    def metrics(registry):
        registry.add_metric(Count)

    host = PluginHost(raise_errors=True)
    assert host.register(module("mine", cfntool_register_readers=readers, cfntool_register_writers=writers,
                                cfntool_register_metrics=metrics), "mine")
    reg = host.registry
    (tmp_path / "x.fake").write_text("")
    assert reg.resolve_reader(str(tmp_path / "x.fake")).name == "fake" and reg.writer_for("y.FAKE").name == "fake"
    assert reg.metric("count") is Count and reg.origins[("metric", "count")] == ("mine", "(inline)")


def test_failing_registration_is_a_warning_naming_the_plugin_and_adds_nothing():
    def metrics(registry):
        registry.add_metric(Count)
        raise RuntimeError("boom")

    host = PluginHost()
    host.register(module("broken", cfntool_register_metrics=metrics), "broken", "broken-dist")
    with pytest.warns(PluginWarning, match="'broken' from broken-dist was skipped.*boom"):
        reg = host.registry
    assert "count" not in reg.metrics and host.records["broken"].status == "failed"


def test_raise_switch(monkeypatch):
    monkeypatch.setenv("CFNTOOL_RAISE_PLUGIN_ERRORS", "1")
    host = PluginHost()

    def metrics(registry):
        raise RuntimeError("boom")

    host.register(module("broken", cfntool_register_metrics=metrics), "broken")
    with pytest.raises(PluginError, match="broken"):
        _ = host.registry


def test_import_failure_is_isolated(monkeypatch):
    from importlib import metadata

    bad = metadata.EntryPoint(name="ghost", value="no_such_module_xyz", group="cfntool")
    real = metadata.entry_points

    def fake(group):
        return [*real(group=group), bad]

    monkeypatch.setattr(metadata, "entry_points", fake)
    host = PluginHost()
    with pytest.warns(PluginWarning, match="'ghost'.*no_such_module_xyz"):
        host.load_entry_points()
    assert host.records["ghost"].status == "failed"
    assert "edges" in host.registry.metrics  # the others still load


def test_disable_switch(monkeypatch):
    monkeypatch.setenv("CFNTOOL_DISABLE_PLUGINS", "edges, h5md")
    host = PluginHost()
    host.load_entry_points()
    assert host.records["edges"].status == "disabled" and "edges" not in host.registry.metrics
    assert "h5md" not in host.registry.readers


def test_misspelt_hook_is_an_error_with_a_suggestion():
    def typo(registry):
        registry.add_metric(Count)

    host = PluginHost(raise_errors=True)
    with pytest.raises(PluginError, match="cfntool_register_metric.*did you mean 'cfntool_register_metrics'"):
        host.register(module("typo", cfntool_register_metric=typo), "typo")
    host = PluginHost()
    with pytest.warns(PluginWarning, match="typo"):
        assert not host.register(module("typo", cfntool_register_metric=typo), "typo")
    assert "count" not in host.registry.metrics


def test_name_collisions_are_refused():
    def metrics(registry):
        registry.add_metric(Count)

    host = PluginHost()
    host.register(module("a", cfntool_register_metrics=metrics), "a")
    host.register(module("b", cfntool_register_metrics=metrics), "b")
    with pytest.warns(PluginWarning, match="registers metric 'count', already registered by plugin 'a'"):
        reg = host.registry
    assert reg.origins[("metric", "count")][0] == "a"


def test_format_resolution_order(tmp_path):
    """--format beats sniffing, sniffing beats the file-name pattern; misses list known formats."""
    def readers(registry):
        registry.add_reader(ReaderSpec(name="sniffy", open=lambda p, **_: "sniffy", patterns=("*.a",),
                                       sniff=lambda p: open(p).read().startswith("SNIFF")))
        registry.add_reader(ReaderSpec(name="pattern", open=lambda p, **_: "pattern", patterns=("*.b",)))

    host = PluginHost(raise_errors=True)
    host.register(module("r", cfntool_register_readers=readers), "r")
    reg = host.registry
    f = tmp_path / "data.b"
    f.write_text("SNIFF me")
    assert reg.resolve_reader(str(f)).name == "sniffy"
    assert reg.resolve_reader(str(f), "pattern").name == "pattern"
    g = tmp_path / "other.b"
    g.write_text("plain")
    assert reg.resolve_reader(str(g)).name == "pattern"
    h = tmp_path / "unknown.zzz"
    h.write_text("?")
    with pytest.raises(KeyError, match=r"unrecognised trajectory format; known formats: pattern \(\*.b\); sniffy"):
        reg.resolve_reader(str(h))
    with pytest.raises(KeyError, match="unknown format 'nope'"):
        reg.resolve_reader(str(h), "nope")


def test_metric_options_are_checked():
    from cfntool_plugins.edges import Edges

    assert Edges.create({"kmax": 8}).kmax == 8
    with pytest.raises(ValueError, match="metric 'edges' has no option.*bins.*its options are: kmax"):
        Edges.create({"bins": 3})


# -- every hookspec has a test: extend HOOK_TESTS when a hook is added ---------------------------
HOOK_TESTS = {
    "cfntool_register_readers": test_inline_plugin_registers_reader_writer_metric,
    "cfntool_register_writers": test_inline_plugin_registers_reader_writer_metric,
    "cfntool_register_metrics": test_failing_registration_is_a_warning_naming_the_plugin_and_adds_nothing,
    "cfntool_register_commands": "tests/test_cli.py::test_plugin_command_hook",
}


def test_every_hookspec_has_a_test():
    from cfntool import hookspecs

    specs = {n for n in dir(hookspecs) if n.startswith("cfntool_") and callable(getattr(hookspecs, n))}
    assert specs == set(HOOK_TESTS), f"hooks without a test: {sorted(specs - set(HOOK_TESTS))}"


def test_public_api_is_importable_without_heavy_libraries():
    import subprocess
    import sys

    code = ("import sys, cfntool, cfntool.cli, cfntool_plugins.edges, cfntool_plugins.h5md; "
            "heavy = [m for m in ('numba', 'igraph', 'pyvista', 'vtk', 'h5py', 'scipy', 'matplotlib') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    assert cfntool.__version__ and np is not None
