"""The command line: plugins, info, analyze, convert, errors, speed of --help, plugin commands."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from cfntool.cli import cli, main
from cfntool.synthetic import sheared_trajectory
from cfntool_plugins.h5md import write_h5md

ROOT = Path(__file__).resolve().parents[1]
# numpy's RuntimeWarnings (0/0, all-NaN reductions) must never reach the user: make them errors here
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")
CFNTOOL = str(Path(sys.executable).with_name("cfntool"))


@pytest.fixture(scope="module")
def traj_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("traj") / "run.h5md"
    synthetic = sheared_trajectory(n=80, phi=0.78, frames=6)
    write_h5md(iter(synthetic), path, synthetic.metadata)
    return path


def run(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result


def test_help_imports_no_heavy_library():
    """`cfntool --help` stays fast because numba, igraph, pyvista, vtk, h5py, scipy, matplotlib,
    dask and gsd are only imported inside the commands that use them (docs/performance.md has
    the measured start-up time)."""
    code = ("import sys; from cfntool.cli import main; sys.argv = ['cfntool', '--help']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "heavy = ('numba', 'igraph', 'pyvista', 'vtk', 'h5py', 'scipy', 'matplotlib', 'dask', 'gsd', 'meshio')\n"
            "print('HEAVY', sorted(m for m in heavy if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "analyze" in out and "convert" in out and "plugins" in out and "simulate" in out
    assert out.strip().splitlines()[-1] == "HEAVY []"


def test_every_command_help_exits_cleanly():
    """`cfntool CMD --help` prints its help and exits 0 (click's Exit is a RuntimeError, which the
    group's error handler must let through rather than report as "Error: 0")."""
    main_help = subprocess.run([CFNTOOL, "--help"], capture_output=True, text=True, check=True).stdout
    commands = [line.split()[0] for line in main_help.split("Commands:")[1].splitlines() if line.strip()]
    assert {"analyze", "simulate", "sweep", "vtk"} <= set(commands)
    for command in commands:
        out = subprocess.run([CFNTOOL, command, "--help"], capture_output=True, text=True)
        assert out.returncode == 0 and out.stderr == "", (command, out.stderr)
        assert out.stdout.startswith(f"Usage: cfntool {command}"), command


def test_plugins_json_lists_builtins_with_distribution():
    out = subprocess.run([CFNTOOL, "plugins", "--json"], capture_output=True, text=True, check=True)
    info = json.loads(out.stdout)
    metric = {m["name"]: m for m in info["metrics"]}
    assert metric["edges"]["distribution"] == "cfntool"
    assert {r["name"] for r in info["readers"]} >= {"h5md"}


def test_analyze_writes_summary_and_frames(traj_path, tmp_path):
    out = tmp_path / "res"
    result = run("analyze", traj_path, "--metric", "edges", "--layer", "nonsliding,sliding", "--out", out,
                 "--skip-strain", "0.05", "--quiet")
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_frames"] == 5 and summary["frames_skipped"] == 1
    q = summary["metrics"]["edges"]["nonsliding"]["mean_coordination"]
    assert set(q) == {"mean", "stderr", "n"} and q["n"] == 5
    assert summary["parameters"]["skip_strain"] == 0.05 and summary["source"]["format"] == "h5md"
    with (out / "frames.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 5 and "edges.sliding.degree_distribution[0]" in rows[0]
    mean = sum(float(r["edges.nonsliding.mean_coordination"]) for r in rows) / 5
    assert abs(mean - q["mean"]) < 1e-12


def test_analyze_in_a_process_pool_equals_serial(traj_path, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run("analyze", traj_path, "--metric", "edges", "--out", a, "--quiet").exit_code == 0
    assert run("analyze", traj_path, "--metric", "edges", "--out", b, "--jobs", "2", "--quiet").exit_code == 0
    assert (a / "frames.csv").read_text() == (b / "frames.csv").read_text()


def test_mu_reclassifies_stored_forces(traj_path, tmp_path):
    out = tmp_path / "mu"
    assert run("analyze", traj_path, "--metric", "edges", "--mu", "100", "--out", out, "--quiet").exit_code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["edges"]["sliding"]["mean_coordination"]["mean"] == 0.0
    assert summary["parameters"]["mu"] == 100.0


def test_info_and_convert(traj_path, tmp_path):
    result = run("info", traj_path)
    assert result.exit_code == 0 and "6 frames" in result.output and "80 (2D)" in result.output
    desc = json.loads(run("info", traj_path, "--json").output)
    assert desc["frames"] == 6 and desc["contacts"]["with_forces"]
    out = tmp_path / "copy.h5md"
    assert run("convert", traj_path, out, "--start", "2", "--quiet").exit_code == 0
    assert json.loads(run("info", out, "--json").output)["frames"] == 4


@pytest.mark.parametrize(
    "args, message",
    [
        (["analyze", "missing.h5md"], "missing.h5md: no such file"),
        (["analyze", "{traj}", "--metric", "nope"], "unknown metric 'nope'; known metrics:"),
        (["analyze", "{traj}", "--layer", "static"], "unknown layer 'static'"),
        (["analyze", "{traj}", "--option", "edges.bins=3"], "metric 'edges' has no option"),
        (["analyze", "{traj}", "--option", "edges=3"], "is not METRIC.NAME=VALUE"),
        (["analyze", "{traj}", "--dimension", "3"], "format 'h5md' does not take --dimension"),
        (["analyze", "{traj}", "--format", "xyz"], "unknown format 'xyz'"),
        (["convert", "{traj}", "out.unknown"], "no writer for this file name"),
    ],
)
def test_errors_are_one_line_messages(traj_path, args, message):
    result = CliRunner().invoke(cli, [a.format(traj=traj_path) for a in args])
    assert result.exit_code != 0
    assert message in result.output, result.output
    assert "Traceback" not in result.output


def test_unknown_format_lists_known_formats(tmp_path):
    f = tmp_path / "data.weird"
    f.write_text("nothing")
    result = CliRunner().invoke(cli, ["info", str(f)])
    assert "unrecognised trajectory format; known formats:" in result.output and "h5md (*.h5md" in result.output


def test_plugin_command_hook():
    """cfntool_register_commands: a plugin adds a click command to the group."""
    from cfntool import hookimpl
    from cfntool.plugins import PluginHost

    @click.command(name="hello")
    def hello():
        click.echo("hello from a plugin")

    class Plugin:
        @hookimpl
        def cfntool_register_commands(self, cli):
            cli.add_command(hello)

    group = click.Group()
    host = PluginHost(raise_errors=True)
    host.register(Plugin(), "hello-plugin")
    host.add_commands(group)
    assert CliRunner().invoke(group, ["hello"]).output == "hello from a plugin\n"


def test_plugin_command_named_like_an_existing_one_is_refused():
    """A plugin's `info` does not replace the built-in; a second plugin's `hello` does not
    replace the first's; the plugins that tried are marked failed."""
    from cfntool import hookimpl
    from cfntool.plugins import PluginHost, PluginWarning

    def plugin_with(command):
        class Plugin:
            @hookimpl
            def cfntool_register_commands(self, cli):
                cli.add_command(command)

        return Plugin()

    group = click.Group(commands=[click.Command("info", callback=lambda: click.echo("built-in info"))])
    host = PluginHost()
    host.register(plugin_with(click.Command("info", callback=lambda: click.echo("impostor"))), "impostor")
    host.register(plugin_with(click.Command("hello", callback=lambda: click.echo("first"))), "first")
    host.register(plugin_with(click.Command("hello", callback=lambda: click.echo("second"))), "second")
    with pytest.warns(PluginWarning) as caught:
        host.add_commands(group)
    text = " ".join(str(w.message) for w in caught)
    assert "plugin 'impostor' ((inline)) adds command 'info', which exists already (added by cfntool itself)" in text
    # pluggy calls the last registered first: "second" adds hello, "first" is refused
    assert "plugin 'first' ((inline)) adds command 'hello', which exists already (added by plugin 'second')" in text
    assert CliRunner().invoke(group, ["info"]).output == "built-in info\n"
    assert CliRunner().invoke(group, ["hello"]).output == "second\n"
    assert {n for n, r in host.records.items() if r.status == "failed"} == {"impostor", "first"}


def test_third_party_plugin_installs_and_works(tmp_path):
    """The example plugin in docs/examples, pip-installed like any third party's."""
    example = ROOT / "docs" / "examples" / "cfntool-example-plugin"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "install", "--no-deps", "--no-build-isolation", str(example)], check=True,
                   capture_output=True)
    try:
        info = json.loads(subprocess.run([CFNTOOL, "plugins", "--json"], capture_output=True, text=True,
                                         check=True).stdout)
        assert {"name": "xyr", "distribution": "cfntool-example-plugin"}.items() <= next(
            r for r in info["readers"] if r["name"] == "xyr").items()
        assert any(m["name"] == "largest_cluster" for m in info["metrics"])
        data = tmp_path / "p.xyr"
        lines = ["frame 0 0.0 20 20 0", "4", "1 1 1", "3 1 1", "10 10 1", "19.5 1 1"]
        data.write_text("\n".join(lines) + "\n")
        out = tmp_path / "res"
        subprocess.run([CFNTOOL, "analyze", str(data), "--contact-tol", "0.01", "--metric",
                        "largest_cluster,edges", "--layer", "all", "--out", str(out), "--quiet"], check=True)
        summary = json.loads((out / "summary.json").read_text())
        # discs 0-1 touch, and 0 touches 3 through the periodic x boundary: one cluster of 3 of 4
        assert summary["metrics"]["largest_cluster"]["all"]["largest_fraction"]["mean"] == 0.75
        assert summary["metrics"]["edges"]["all"]["mean_coordination"]["mean"] == 1.0
    finally:
        subprocess.run([*pip, "uninstall", "-y", "cfntool-example-plugin"], check=True, capture_output=True)


def test_main_entry_point_runs(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["cfntool", "--version"])
    with pytest.raises(SystemExit) as exc:
        main()
    assert exc.value.code == 0 and "cfntool" in capsys.readouterr().out


def test_summary_is_strict_json(tmp_path):
    """Undefined means (NaN: no frictional contact in any frame, so no sliding fraction) are
    written as null: any JSON parser reads summary.json."""
    import dataclasses

    from cfntool.contacts import contacts_from_geometry

    frames = [dataclasses.replace(f, contacts=contacts_from_geometry(f, 0.03))
              for f in sheared_trajectory(n=60, phi=0.78, frames=3)]
    path = tmp_path / "frictionless.h5md"
    write_h5md(frames, path)
    out = tmp_path / "strict"
    assert run("analyze", path, "--metric", "edges", "--layer", "all", "--out", out, "--quiet").exit_code == 0
    text = (out / "summary.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    summary = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert summary["metrics"]["edges"]["all"]["sliding_fraction"]["mean"] is None
