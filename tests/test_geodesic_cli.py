"""``cfntool geodesic EDGES_FILE``: oracles, options, and errors naming file and line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

import cfntool_plugins.geodesic as plugin

GRID = "\n".join(f"{i} {j}" for i, j in [(0, 1), (1, 2), (3, 4), (4, 5), (6, 7), (7, 8), (0, 3), (3, 6), (1, 4),
                                          (4, 7), (2, 5), (5, 8)])


@pytest.fixture(scope="module")
def group() -> click.Group:
    cli = click.Group()
    plugin.cfntool_register_commands(cli)
    return cli


def run(group: click.Group, tmp_path: Path, text: str, *args: str) -> tuple[int, str, str]:
    path = tmp_path / "edges.txt"
    path.write_text(text)
    res = CliRunner().invoke(group, ["geodesic", str(path), *args])
    return res.exit_code, res.stdout, res.stderr


def test_grid_oracle_json(group, tmp_path) -> None:
    code, out, _ = run(group, tmp_path, "# 3x3 grid, row-major\n# N=9\n" + GRID + "\n", "--json", "--counts")
    assert code == 0, out
    data = json.loads(out)
    assert data["total"] == 35 and data["n_kept"] == 9
    assert data["index"] == pytest.approx(43.2099, abs=5e-5)
    assert data["counts"] == [3, 4, 3, 4, 6, 4, 3, 5, 3]


def test_text_output_and_n_option(group, tmp_path) -> None:
    code, out, _ = run(group, tmp_path, "0 1\n1 2\n2 3  # a comment after the edge\n", "--n", "4", "--counts")
    assert code == 0, out
    assert "total: 4" in out and "index: 25 " in out and "kept paths: 1" in out and "counts: 1 1 1 1" in out
    # --n overrides the header, with a note; isolated nodes count in N
    code, out, err = run(group, tmp_path, "# N=4\n0 1\n1 2\n2 3\n", "--n", "8", "--json")
    assert code == 0 and json.loads(out)["index"] == pytest.approx(100 * 4 / 64)
    assert "overrides" in err


@pytest.mark.parametrize("variant", ["invariant", "sampled"])
def test_other_variants(group, tmp_path, variant) -> None:
    ring = "# N=6\n" + "\n".join(f"{k} {(k + 1) % 6}" for k in range(6))
    code, out, _ = run(group, tmp_path, ring, "--variant", variant, "--of", "invariant", "--json")
    assert code == 0, out
    data = json.loads(out)
    assert data["total"] == 12 and data["n_kept"] == 3  # antipodal pairs only
    if variant == "sampled":
        assert data["index_stderr"] == 0.0  # a component smaller than --samples is done exactly


def test_self_loops_and_duplicates_are_dropped_with_a_note(group, tmp_path) -> None:
    code, out, err = run(group, tmp_path, "# N=4\n0 1\n1 0\n1 1\n1 2\n2 3\n2 3\n", "--json")
    assert code == 0
    assert json.loads(out)["total"] == 4
    assert "1 self-loop" in err and "2 repeated" in err


@pytest.mark.parametrize(
    ("text", "args", "message"),
    [
        ("# N=3\n0 1\n1 3\n", (), ":3: node id 3 >= N = 3 (from the '# N=' header)"),
        ("0 1\n1 5\n", ("--n", "4"), ":2: node id 5 >= N = 4 (from --n)"),
        ("# N=3\n0 -1\n", (), ":2: negative node id"),
        ("# N=3\n0 1 2\n", (), ":2: expected an edge 'i j'"),
        ("# N=3\n\n0 x\n", (), ":3: expected an edge 'i j'"),
        ("# N=3\n0 1.5\n", (), ":2: expected an edge 'i j'"),
        ("# N=abc\n0 1\n", (), ":1: header '# N=<n>' needs an integer"),
        ("0 1\n", (), "number of nodes is unknown"),
        ("0 1\n", ("--variant", "sampled", "--samples", "1", "--n", "2"), "--samples must be >= 2 and --pilot >= 0"),
    ],
)
def test_errors_name_file_and_line(group, tmp_path, text, args, message) -> None:
    code, out, err = run(group, tmp_path, text, *args)
    assert code == 1
    assert message in err
    if message.startswith(":"):
        assert f"edges.txt{message}" in err


def test_missing_file(group, tmp_path) -> None:
    res = CliRunner().invoke(group, ["geodesic", str(tmp_path / "nope.txt")])
    assert res.exit_code == 2 and "does not exist" in res.stderr


def test_through_the_cfntool_command(tmp_path) -> None:
    """The installed command line loads the plugin's command through the hook."""
    path = tmp_path / "grid.txt"
    path.write_text("# N=9\n" + GRID)
    cmd = [sys.executable, "-c", "from cfntool.cli import main; main()", "geodesic", str(path), "--json"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["total"] == 35
