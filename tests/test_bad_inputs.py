"""Bad inputs and options, every reader and command: each case ends with the documented exit code
and a one-line message (or a warning) naming the file, frame or field and what to do; no traceback.

The table is the list of cases in docs/errors.md. Inputs are generated here (module fixture);
each case runs in its own temporary directory, so default outputs land there.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from cfntool import Metric
from cfntool.analysis import Checkpoint, SkippedFrame
from cfntool.cli import _load_command_modules, cli, warning_text
from cfntool.errors import EXIT_INPUT, EXIT_INTERNAL, EXIT_OK, EXIT_USAGE
from cfntool.plugins import get_host
from cfntool.synthetic import sheared_trajectory
from cfntool_plugins.edges import Edges
from cfntool_plugins.gsd import write_gsd
from cfntool_plugins.h5md import write_h5md

OK, INPUT, USAGE, INTERNAL = EXIT_OK, EXIT_INPUT, EXIT_USAGE, EXIT_INTERNAL


@pytest.fixture(scope="module", autouse=True)
def _commands():
    if "simulate" not in cli.commands:
        _load_command_modules()


# -- inputs ---------------------------------------------------------------------------------------
def lammps_dump(path: Path, frames: list[tuple[int, list[str]]], columns: str = "id type radius x y z",
                count: int | None = None) -> str:
    """A LAMMPS text dump (header items in LAMMPS's order), 3D box [0, 10)^3."""
    out = []
    for step, rows in frames:
        out += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(len(rows) if count is None else count),
                "ITEM: BOX BOUNDS pp pp pp", "0 10", "0 10", "0 10", f"ITEM: ATOMS {columns}", *rows]
    path.write_text("\n".join(out) + "\n")
    return str(path)


def lammps_local(path: Path, frames: list[tuple[int, list[str]]]) -> str:
    """A LAMMPS dump local of contacts: ids, normal force, tangential force (vector and magnitude)."""
    out = []
    for step, rows in frames:
        out += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ENTRIES", str(len(rows)), "ITEM: BOX BOUNDS pp pp pp",
                "0 10", "0 10", "0 10", "ITEM: ENTRIES patom1 patom2 force p1 p2 p3 p4", *rows]
    path.write_text("\n".join(out) + "\n")
    return str(path)


def atoms(n: int = 4) -> list[str]:
    """n touching discs of radius 0.5 in a row along x."""
    return [f"{i + 1} 1 0.5 {1.0 + i} 1.0 0.0" for i in range(n)]


def contact_rows(fn: float, ft: float) -> list[str]:
    return [f"{i} {i + 1} {fn} {ft} 0 0 {ft}" for i in (1, 2, 3)]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("inputs")
    f: dict[str, str] = {"dir": str(d)}
    traj = sheared_trajectory(n=40, phi=0.78, frames=4)
    write_h5md(iter(traj), d / "run.h5md", traj.metadata)
    f["run"] = str(d / "run.h5md")
    write_h5md([dataclasses.replace(fr, contacts=None, strain=float("nan")) for fr in traj], d / "bare.h5md", {})
    f["bare"] = str(d / "bare.h5md")
    write_gsd(iter(traj), d / "run.gsd", traj.metadata)
    f["gsd"] = str(d / "run.gsd")
    data = (d / "run.gsd").read_bytes()
    (d / "cut.gsd").write_bytes(data[: len(data) // 2])
    f["cut_gsd"] = str(d / "cut.gsd")
    (d / "junk.gsd").write_text("not a gsd file\n")
    f["junk_gsd"] = str(d / "junk.gsd")
    data = Path(f["run"]).read_bytes()
    (d / "cut.h5md").write_bytes(data[: len(data) // 3])
    f["cut_h5md"] = str(d / "cut.h5md")
    (d / "junk.h5md").write_text("not an hdf5 file\n")
    f["junk_h5md"] = str(d / "junk.h5md")
    (d / "empty.h5md").write_bytes(b"")
    f["empty_h5md"] = str(d / "empty.h5md")
    with h5py.File(d / "plain.h5", "w") as h5:
        h5["data"] = np.arange(3)
    f["plain_h5"] = str(d / "plain.h5")
    with h5py.File(d / "nopos.h5md", "w") as h5:
        h5.create_group("h5md").attrs["version"] = np.array([1, 1])
        h5.create_group("particles/all/box").attrs["dimension"] = 2
    f["nopos_h5md"] = str(d / "nopos.h5md")
    header = 'Lattice="10 0 0 0 10 0 0 0 10" Properties=species:S:1:pos:R:3:radius:R:1:q:R:{} pbc="T T T"'
    (d / "q.xyz").write_text(f"1\n{header.format(3)}\nA 1 1 1 0.5 1 2 3\n1\n{header.format(2)}\nA 1 1 1 0.5 1 2\n")
    f["xyz_q_changes"] = str(d / "q.xyz")  # a per-particle property of 3 components, then 2
    (d / "data.weird").write_text("nothing a reader knows\n")
    f["weird"] = str(d / "data.weird")
    (d / "afile").write_text("x\n")
    f["afile"] = str(d / "afile")
    os.mkfifo(d / "fifo.lammpstrj")
    f["fifo"] = str(d / "fifo.lammpstrj")

    two = [(0, atoms()), (100, atoms())]
    f["dump"] = lammps_dump(d / "ok.lammpstrj", two)
    f["local"] = lammps_local(d / "ok.local", [(0, contact_rows(10.0, 1.0)), (100, contact_rows(10.0, 1.0))])
    # fn and ft swapped: |Ft| = 10 |Fn| in every contact, far beyond Coulomb's bound for mu = 0.5
    f["swapped"] = lammps_local(d / "swapped.local", [(0, contact_rows(1.0, 10.0)), (100, contact_rows(1.0, 10.0))])
    f["bigid"] = lammps_dump(d / "bigid.lammpstrj", [(0, [*atoms(3), "100000000000000000000 1 0.5 7 7 0"])])
    f["floatid"] = lammps_dump(d / "floatid.lammpstrj", [(0, [*atoms(3), "4.5 1 0.5 7 7 0"])])
    f["dupid"] = lammps_dump(d / "dupid.lammpstrj", [(0, [*atoms(3), "3 1 0.5 7 7 0"])])
    f["zero"] = lammps_dump(d / "zero.lammpstrj", [(0, [])])
    f["noradius"] = lammps_dump(d / "noradius.lammpstrj", [(0, [r.split(" ", 3)[0] + " 1 " + r.split(" ", 3)[3]
                                                                 for r in atoms()])], columns="id type x y z")
    f["nan"] = lammps_dump(d / "nan.lammpstrj", [(0, [*atoms(3), "4 1 0.5 abc 1 0"])])
    f["short_row"] = lammps_dump(d / "short.lammpstrj", [(0, [*atoms(3), "4 1 0.5 4"])])
    f["count"] = lammps_dump(d / "count.lammpstrj", [(0, atoms())], count=-4)
    text = Path(lammps_dump(d / "cut.lammpstrj", two)).read_text()
    (d / "cut.lammpstrj").write_text(text[: text.rindex("\n", 0, len(text) - 1) + 1])  # drop the last row
    f["cut_dump"] = str(d / "cut.lammpstrj")
    (d / "header.lammpstrj").write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\nfour\n")
    f["header"] = str(d / "header.lammpstrj")

    (d / "bad.dat").write_text("np1 np2\n1 1\n")
    f["bad_config"] = str(d / "bad.dat")
    (d / "bad_line.txt").write_text("# N=4\n0 1\n1 two\n")
    f["edges_bad_line"] = str(d / "bad_line.txt")
    (d / "negative.txt").write_text("# N=4\n0 -1\n")
    f["edges_negative"] = str(d / "negative.txt")
    (d / "no_n.txt").write_text("0 1\n1 2\n")
    f["edges_no_n"] = str(d / "no_n.txt")
    (d / "too_big.txt").write_text("# N=3\n0 1\n1 5\n")
    f["edges_too_big"] = str(d / "too_big.txt")
    (d / "chain.txt").write_text("# N=4\n0 1\n1 2\n2 3\n")
    f["edges_chain"] = str(d / "chain.txt")
    (d / "bad.toml").write_text('name = "x"\nphis = [0.76]\nsigma = [1.0]\n')
    f["bad_toml"] = str(d / "bad.toml")
    (d / "broken.toml").write_text("name = \n")
    f["broken_toml"] = str(d / "broken.toml")
    (d / "sweep_empty").mkdir()
    f["sweep_empty"] = str(d / "sweep_empty")
    return f


# -- plugins with bugs, registered for a case -------------------------------------------------------
@dataclass
class BuggyMetric(Edges):
    """compute looks up a key that is not there: the bug of issue 13 ("Error: fraction")."""

    name = "buggy"

    def compute(self, frame: Any, layer: str) -> dict[str, Any]:
        return {"fraction": {}["fraction"]}


class Forgetful(Metric):
    """Not a dataclass, and its option is not kept: summary.json could not record it."""

    name = "forgetful"

    def __init__(self, level: int = 1) -> None:
        self._level = level

    def compute(self, frame: Any, layer: str) -> dict[str, Any]:
        return {"x": 1.0}


@dataclass
class BadReduce(Edges):
    name = "badreduce"

    def reduce(self, per_frame: Any) -> dict[str, Any]:
        raise ZeroDivisionError("division by zero")


def add_metric(cls: type[Metric]) -> Callable[[Any], None]:
    def setup(monkeypatch: Any, files: dict[str, str]) -> None:
        registry = get_host().registry
        monkeypatch.setitem(registry.metrics, cls.name, cls)
        monkeypatch.setitem(registry.origins, ("metric", cls.name), (f"{cls.name}-plugin", f"{cls.name}-dist"))
    return setup


def buggy_reader(monkeypatch: Any, files: dict[str, str]) -> None:
    """The h5md reader's frames fail with a TypeError (a reader bug)."""
    from cfntool_plugins.h5md import H5MDTrajectory

    def broken(self: Any, index: int) -> Any:
        raise TypeError("unsupported operand type(s) for +: 'int' and 'NoneType'")

    monkeypatch.setattr(H5MDTrajectory, "_read", broken)
    monkeypatch.setattr(H5MDTrajectory, "_iter_indices", lambda self, indices: (self._read(k) for k in indices))


def small_geodesic_limit(monkeypatch: Any, files: dict[str, str]) -> None:
    """The geodesic kernels' component limit (2^21 - 1 nodes) lowered to 3, so small frames reach it."""
    from cfntool_plugins.geodesic import core

    monkeypatch.setattr(core, "MAX_COMPONENT", 3)


def geodesic_out_of_memory(monkeypatch: Any, files: dict[str, str]) -> None:
    """The exact kernels cannot allocate their bit matrix (as for a component of ~10^6 particles)."""
    from types import SimpleNamespace

    from cfntool_plugins.geodesic import core

    def exact(*args: Any) -> Any:
        raise MemoryError("Allocation failed (probably too large).")

    monkeypatch.setattr(core, "_kernels", lambda: SimpleNamespace(exact_tree=exact, exact_dag=exact))


def internal_bug(monkeypatch: Any, files: dict[str, str]) -> None:
    """A bug in cfntool itself (in writing frames.csv)."""
    import cfntool.results

    def broken(result: Any) -> Any:
        raise AttributeError("'NoneType' object has no attribute 'frames'")

    monkeypatch.setattr(cfntool.results, "frame_table", broken)


def unreadable(key: str) -> Callable[[Any, dict[str, str]], None]:
    """Opening the file is refused, as for a mode 000 file (the tests may run as root, which reads anything)."""
    def setup(monkeypatch: Any, files: dict[str, str]) -> None:
        import builtins

        import cfntool.sources

        real = builtins.open

        def guarded(file: Any, *args: Any, **kwargs: Any) -> Any:
            if str(file) == files[key]:
                raise PermissionError(13, "Permission denied", str(file))
            return real(file, *args, **kwargs)

        monkeypatch.setattr(cfntool.sources, "open", guarded, raising=False)
    return setup


def foreign_checkpoint(monkeypatch: Any, files: dict[str, str]) -> None:
    """A checkpoint of another analysis in ./res (--resume must refuse it)."""
    Checkpoint("res", {"metrics": {"voids": {}}}).save([SkippedFrame(0, 0.0)])


def complete_output(monkeypatch: Any, files: dict[str, str]) -> None:
    Path("done.h5md").write_bytes(Path(files["run"]).read_bytes())


# -- the cases ------------------------------------------------------------------------------------
@dataclass
class Case:
    id: str
    args: str  # split on spaces; {name} is replaced by files[name]
    code: int
    expect: tuple[str, ...]  # fragments of the output ({name} replaced too)
    setup: Callable[[Any, dict[str, str]], None] | None = None  # (monkeypatch, files)
    env: dict[str, str] | None = None


C = Case
SIM = "simulate --phi 0.72 --n 100 --strain 0.01 --quiet --out sim.h5md"
CASES = [
    # input files: missing, a directory, not a regular file, unreadable, unknown format
    C("missing-info", "info missing.h5md", INPUT, ("missing.h5md: no such file",)),
    C("missing-analyze", "analyze missing.lammpstrj", INPUT, ("missing.lammpstrj: no such file",)),
    C("missing-vtk", "vtk missing.gsd", INPUT, ("missing.gsd: no such file",)),
    C("missing-snapshot", "snapshot missing.h5md --out s.png", INPUT, ("missing.h5md: no such file",)),
    C("dir-analyze", "analyze {dir}", INPUT, ("{dir}: is a directory", "give a trajectory file")),
    C("dir-convert", "convert {dir} out.h5md", INPUT, ("{dir}: is a directory",)),
    C("dir-export", "export {dir} --out x.vtu", INPUT, ("{dir}: is a directory",)),
    C("device-info", "info /dev/null", INPUT, ("/dev/null: is not a regular file",)),
    C("fifo-analyze", "analyze {fifo}", INPUT, ("{fifo}: is not a regular file",)),
    C("unreadable-analyze", "analyze {run}", INPUT, ("{run}: cannot be read: permission denied",),
      setup=unreadable("run")),
    C("unreadable-contacts", "analyze {dump} --contacts {local}", INPUT, ("{local}: cannot be read",),
      setup=unreadable("local")),
    C("unknown-format", "info {weird}", USAGE, ("{weird}: unrecognised trajectory format", "--format")),
    C("format-unknown-name", "analyze {run} --format xyz", USAGE, ("unknown format 'xyz'; known formats:",)),
    C("contacts-missing", "analyze {dump} --contacts missing.local", USAGE, ("missing.local", "does not exist")),
    # outputs: checked before any work
    C("out-proc-analyze", "analyze {run} --out /proc/x", INPUT, ("/proc/x: cannot be written", "--out")),
    C("out-file-analyze", "analyze {run} --out {afile}", USAGE, ("{afile}' is a file",)),
    C("out-proc-vtk", "vtk {run} --out /proc/x", INPUT, ("/proc/x: cannot be written",)),
    C("out-proc-convert", "convert {run} /proc/x.h5md", INPUT, ("/proc/x.h5md: cannot be written", "OUT")),
    C("out-dir-convert", "convert {run} {dir}", INPUT, ("{dir}: is a directory",)),
    C("out-proc-export", "export {run} --out /proc/x.vtu", INPUT, ("/proc/x.vtu: cannot be written",)),
    C("out-under-file-export", "export {run} --out {afile}/x.vtu", INPUT, ("is a file, not a directory",)),
    C("out-proc-snapshot", "snapshot {run} --out /proc/x.png", INPUT, ("/proc/x.png: cannot be written",)),
    C("out-proc-simulate", f"{SIM} --stress 10 --out /proc/x.h5md", INPUT, ("/proc/x.h5md: cannot be written",)),
    C("out-proc-demo", "demo --quick --quiet --out /proc/x", INPUT, ("/proc/x: cannot be written", "--out")),
    C("out-exists-simulate", f"{SIM} --stress 10 --out done.h5md", USAGE, ("done.h5md exists and is complete",
                                                                          "--no-resume"), setup=complete_output),
    C("out-format-export", "export {run} --out x.foo", USAGE, ("x.foo: no mesh format", ".vtu", "--file-format")),
    C("out-meshio-name", "export {run} --out x.vtu --file-format nosuch", USAGE, ("nosuch", "vtu")),
    C("out-format-snapshot", "snapshot {run} --out s.foo", USAGE, ("s.foo: not a picture format", ".png")),
    C("out-format-convert", "convert {run} out.unknown", USAGE, ("no writer for this file name", "--to")),
    C("out-writer-name", "convert {run} out.h5md --to nosuch", USAGE, ("unknown output format 'nosuch'",)),
    # options
    C("metric-unknown", "analyze {run} --metric nope", USAGE, ("unknown metric 'nope'; known metrics:",)),
    C("layer-unknown", "analyze {run} --layer static", USAGE, ("unknown layer 'static'; known layers:",)),
    C("layer-empty", "analyze {run} --layer ,", USAGE, ("give at least one layer",)),
    C("option-unknown", "analyze {run} --option edges.bins=3", USAGE, ("metric 'edges' has no option(s) bins",
                                                                      "kmax")),
    C("option-syntax", "analyze {run} --option edges=3", USAGE, ("is not METRIC.NAME=VALUE",)),
    C("option-not-requested", "analyze {run} --metric edges --option voids.cell=2", USAGE,
      ("not requested: voids", "--metric")),
    C("option-value", "analyze {run} --metric edges --option edges.kmax=0", USAGE, ("metric 'edges'",
                                                                                  "kmax must be >= 1")),
    C("option-voids-cell", "analyze {run} --metric voids --option voids.cell=-1", USAGE, ("cell must be finite",)),
    C("option-geodesic", "analyze {run} --metric geodesic --option geodesic.variant=x", USAGE, ("variant",)),
    C("reader-option", "analyze {run} --dimension 3", USAGE, ("format 'h5md' does not take --dimension",)),
    C("step-zero", "analyze {run} --step 0", USAGE, ("--step must be >= 1",)),
    C("step-negative", "vtk {run} --step -1", USAGE, ("--step must be >= 1",)),
    C("start-past-end", "analyze {run} --start 100", USAGE, ("{run}: --start 100 selects no frame",
                                                            "4 frames", "strain 0 to")),
    C("stop-zero", "convert {run} out.h5md --stop 0", USAGE, ("--stop 0 selects no frame", "4 frames")),
    C("skip-strain-past-end", "analyze {run} --skip-strain 100", USAGE, ("--skip-strain 100 leaves no frame",
                                                                        "strain 0 to")),
    C("skip-strain-nan", "analyze {run} --skip-strain nan", USAGE, ("--skip-strain must be a finite",)),
    C("skip-strain-no-strain", "analyze {bare} --contact-tol 0.02 --skip-strain 0", INPUT,
      ("{bare}", "--skip-strain needs strains")),
    C("mu-negative", "analyze {run} --mu -1", USAGE, ("--mu", ">= 0, got -1")),
    C("mu-nan", "analyze {dump} --mu nan", USAGE, ("--mu",)),
    C("rtol-range", "analyze {run} --mu 1 --sliding-rtol 2", USAGE, ("--sliding-rtol", "[0, 1)")),
    C("contact-tol-negative", "analyze {bare} --contact-tol -0.1", USAGE, ("--contact-tol must be finite and >= 0",)),
    C("jobs-zero", "analyze {run} --jobs 0", USAGE, ("--jobs must be >= 1",)),
    C("contact-columns-syntax", "analyze {dump} --contacts {local} --contact-columns id1", USAGE,
      ("--contact-columns item 'id1' is not KEY=COLUMN",)),
    C("frame-range-export", "export {run} --frame 99 --out x.vtu", USAGE, ("--frame 99 is out of range",
                                                                          "4 frame(s)")),
    C("frame-range-snapshot", "snapshot {run} --frame -9 --out s.png", USAGE, ("--frame -9 is out of range",)),
    C("vtk-to", "vtk {run} --to nosuch", USAGE, ("'nosuch' is not one of",)),
    C("resume-other-run", "analyze {run} --metric edges --out res --resume", USAGE,
      ("res: its checkpoint is of another analysis", "metrics", "without --resume"), setup=foreign_checkpoint),
    # contacts and layers
    C("no-contacts", "analyze {bare} --metric edges", INPUT, ("needs contacts", "--contacts", "--contact-tol")),
    C("no-contacts-vtk", "vtk {bare}", INPUT, ("no contacts to draw", "--contact-tol")),
    C("mu-without-forces", "analyze {bare} --contact-tol 0.02 --mu 1", INPUT, ("--mu needs contact forces",)),
    C("cutoff-too-long", "analyze {bare} --contact-tol 20 --metric edges", INPUT,
      ("{bare}", "frame 0", "contact cut-off", "lower --contact-tol")),
    C("contact-tol-default-layers", "analyze {bare} --contact-tol 0.02 --metric edges", OK,
      ("note: {bare}: layer all, not the default", "no friction states")),
    C("contact-tol-state-layer", "analyze {bare} --contact-tol 0.02 --metric edges --layer sliding", INPUT,
      ("{bare}, frame 0: contacts derived from geometry (--contact-tol) have no friction states",
       "layer 'sliding' cannot be formed", "--layer all")),
    C("contact-tol-state-layer-vtk", "vtk {bare} --contact-tol 0.02 --layer nonsliding", INPUT,
      ("{bare}, frame 0:", "layer 'nonsliding' cannot be formed", "--layer all")),
    C("contact-tol-snapshot", "snapshot {bare} --contact-tol 0.02 --out s.png", OK, ("layer all",)),
    C("coulomb-metadata-mu", "analyze {run} --metric edges --mu 0.1", OK,
      ("warning: {run}:", "|Ft| > mu |Fn| (mu = 0.1", "--contact-columns", "--mu")),
    # LAMMPS
    C("lammps-ok", "analyze {dump} --contacts {local} --mu 0.5 --metric edges", OK, ("2 frames analysed",)),
    C("lammps-swapped-columns", "analyze {dump} --contacts {swapped} --mu 0.5 --metric edges", OK,
      ("warning: {dump}: 100% of the 6 contacts", "|Ft| > mu |Fn|", "--contact-columns", "--mu")),
    C("lammps-swapped-convert", "convert {dump} out.h5md --contacts {swapped} --mu 0.5", OK,
      ("warning: {dump}: 100% of the 6 contacts",)),
    C("lammps-column-name", "analyze {dump} --contacts {local} --contact-columns id1=patom1,id2=nosuch", INPUT,
      ("{local}", "unknown column name(s)", "id2=nosuch", "patom1 patom2 force")),
    C("lammps-column-key", "analyze {dump} --contacts {local} --contact-columns force_n=force", USAGE,
      ("contact_columns: unknown key(s) force_n", "keys are id1, id2, fn")),
    C("lammps-columns-without-contacts", "info {noradius} --contact-columns id1=patom1", USAGE,
      ("contact_columns given but no contacts file",)),
    C("lammps-contacts-are-atoms", "analyze {dump} --contacts {dump}", INPUT,
      ("{dump}", "cannot tell which columns hold the two atom ids", "--contact-columns")),
    C("lammps-huge-id", "analyze {bigid} --contact-tol 0.01", INPUT, ("{bigid}", "frame 0", "line 13",
                                                                      "atom id 1e+20 is not an integer")),
    C("lammps-float-id-analyze", "analyze {floatid} --contact-tol 0.01", INPUT, ("line 13", "atom id 4.5")),
    C("lammps-duplicate-id", "analyze {dupid} --contact-tol 0.01", INPUT, ("{dupid}", "frame 0", "3")),
    C("lammps-zero-atoms-voids", "analyze {zero} --contact-tol 0.01 --metric voids", INPUT,
      ("{zero}", "frame 0", "no particles", "check the input", "voids.cells")),
    C("lammps-zero-atoms-edges", "analyze {zero} --contact-tol 0.01 --metric edges", INPUT,
      ("{zero}", "frame 0", "no particles", "metric 'edges' is per particle", "--start")),
    C("lammps-zero-atoms-geodesic", "analyze {zero} --contact-tol 0.01 --metric geodesic", INPUT,
      ("{zero}", "frame 0", "no particles", "metric 'geodesic'")),
    C("lammps-no-radius", "analyze {noradius} --contact-tol 0.01 --metric edges", OK,
      ("warning: {noradius}: no radius or diameter column", "--radius")),
    C("lammps-no-radius-given", "analyze {noradius} --contact-tol 0.01 --radius 0.5 --metric edges", OK,
      ("1 frames analysed",)),
    C("lammps-not-numeric", "analyze {nan} --contact-tol 0.01", INPUT, ("{nan}", "frame 0", "line")),
    C("lammps-short-row", "analyze {short_row} --contact-tol 0.01", INPUT, ("{short_row}", "frame 0", "line")),
    C("lammps-negative-count", "info {count}", INPUT, ("{count}", "negative")),
    C("lammps-header", "info {header}", INPUT, ("{header}", "line 5", "NUMBER OF ATOMS is not an integer")),
    C("lammps-truncated", "analyze {cut_dump} --contact-tol 0.01", INPUT, ("{cut_dump}", "frame 1",
                                                                          "--skip-truncated")),
    C("lammps-truncated-skipped", "analyze {cut_dump} --contact-tol 0.01 --skip-truncated --metric edges", OK,
      ("truncated", "1 frames analysed")),
    C("lammps-dimension", "analyze {dump} --dimension 4", USAGE, ("'4' is not one of",)),
    # H5MD
    C("h5md-junk", "info {junk_h5md}", INPUT, ("{junk_h5md}",)),
    C("h5md-empty", "analyze {empty_h5md}", INPUT, ("{empty_h5md}",)),
    C("h5md-truncated", "analyze {cut_h5md}", INPUT, ("{cut_h5md}",)),
    C("h5md-plain-hdf5", "info {plain_h5}", INPUT, ("{plain_h5}", "not an H5MD file")),
    C("h5md-no-positions", "info {nopos_h5md}", INPUT, ("{nopos_h5md}", "position")),
    C("h5md-out-property-changes", "convert {xyz_q_changes} out.h5md", INPUT,
      ("out.h5md: frame 1: per-particle property 'q' has shape (N, 2)", "earlier frames had (N, 3)")),
    # GSD
    C("gsd-junk", "info {junk_gsd}", INPUT, ("{junk_gsd}",)),
    C("gsd-truncated", "analyze {cut_gsd}", INPUT, ("{cut_gsd}",)),
    C("gsd-option", "analyze {gsd} --contacts {local}", USAGE, ("format 'gsd' does not take --contacts",)),
    C("gsd-skip-strain", "analyze {gsd} --skip-strain 100", USAGE, ("leaves no frame",)),
    # the simulator and sim: sources
    C("sim-n-zero", f"{SIM} --stress 10 --n 0", USAGE, ("--n must be >= 2 discs, got 0",)),
    C("sim-n-one", f"{SIM} --stress 10 --n 1", USAGE, ("--n must be >= 2",)),
    C("sim-box-too-small", f"{SIM} --stress 10 --n 4", USAGE, ("--n 4 discs at --phi 0.72", "must exceed", "--n")),
    C("sim-phi-high", f"{SIM} --stress 10 --phi 0.9", USAGE, ("--phi must lie in (0, 0.84)", "got 0.9")),
    C("sim-phi-zero", f"{SIM} --stress 10 --phi 0", USAGE, ("--phi must lie in (0, 0.84)",)),
    C("sim-stress-negative", f"{SIM} --stress -10", USAGE, ("--stress must be a number > 0 [eta0 gdot0]", "-10",
                                                           "mirror image")),
    C("sim-stress-zero", f"{SIM} --stress 0", USAGE, ("--stress must be a number > 0",)),
    C("sim-stress-inf", f"{SIM} --stress inf", USAGE, ("--stress must be a number > 0",)),
    C("sim-rate-negative", f"{SIM} --rate -1", USAGE, ("--rate must be a number > 0 [1/t0]",)),
    C("sim-both-controls", f"{SIM} --stress 1 --rate 1", USAGE, ("exactly one of stress (--stress",)),
    C("sim-no-control", SIM, USAGE, ("exactly one of stress (--stress",)),
    C("sim-set-unknown", f"{SIM} --stress 10 --set nosuch=1", USAGE, ("--set nosuch: unknown", "repulsive_length",
                                                                     "kn")),
    C("sim-set-reserved", f"{SIM} --stress 10 --set control=rate", USAGE, ("--set control: set by --stress",)),
    C("sim-set-invalid", f"{SIM} --stress 10 --set kn=-1", USAGE, ("kn=-1 given with --set", "kn must be > 0")),
    C("sim-set-type", f"{SIM} --stress 10 --set kn=abc", USAGE, ("--set kn takes a number", "'abc'")),
    C("sim-set-syntax", f"{SIM} --stress 10 --set kn", USAGE, ("--set 'kn' is not KEY=VALUE",)),
    C("sim-output-strain", f"{SIM} --stress 10 --output-strain 0", USAGE, ("--output-strain must be > 0",)),
    C("sim-strain-negative", f"{SIM} --stress 10 --strain -1", USAGE, ("--strain must be >= 0",)),
    C("sim-config", f"{SIM} --stress 10 --config {{bad_config}} --strain 0", INPUT,
      ("{bad_config}: expected two '#' header lines", "--config takes an LF-DEM configuration file")),
    C("sim-preset", f"{SIM} --stress 10 --preset nosuch", USAGE, ("'nosuch' is not one of",)),
    C("simsource-no-control", "analyze sim:phi=0.72,strain=0.01", USAGE, ("exactly one of stress",)),
    C("simsource-negative", "analyze sim:phi=0.72,stress=-1,strain=0.01", USAGE, ("--stress must be a number > 0",)),
    C("simsource-unknown-key", "info sim:phi=0.72,stress=1,nosuch=3", USAGE, ("--set nosuch: unknown",)),
    C("simsource-syntax", "info sim:phi", USAGE, ("item 'phi' is not KEY=VALUE",)),
    C("simsource-n", "info sim:phi=0.72,stress=1,n=1", USAGE, ("--n must be >= 2",)),
    # geodesic, sweep, figures
    C("geodesic-bad-line", "geodesic {edges_bad_line}", INPUT, ("{edges_bad_line}:3", "expected an edge 'i j'")),
    C("geodesic-negative", "geodesic {edges_negative}", INPUT, ("{edges_negative}:2", "negative node id")),
    C("geodesic-no-n", "geodesic {edges_no_n}", INPUT, ("number of nodes is unknown", "--n")),
    C("geodesic-id-too-big", "geodesic {edges_too_big}", INPUT, ("{edges_too_big}",)),
    C("geodesic-missing", "geodesic missing.txt", USAGE, ("missing.txt", "does not exist")),
    C("geodesic-component-limit", "analyze {run} --metric geodesic --layer all", INPUT,
      ("{run}", "frame 0", "layer 'all'", "the geodesic kernels handle at most 2", "--layer"),
      setup=small_geodesic_limit),
    C("geodesic-out-of-memory", "analyze {run} --metric geodesic --layer all", USAGE,
      ("{run}", "frame 0", "layer 'all'", "bit matrix", "--option geodesic.low_memory=true",
       "--option geodesic.variant=sampled"), setup=geodesic_out_of_memory),
    C("geodesic-cli-component-limit", "geodesic {edges_chain}", INPUT,
      ("{edges_chain}: a connected component has 4 nodes",), setup=small_geodesic_limit),
    C("geodesic-cli-out-of-memory", "geodesic {edges_chain}", USAGE, ("{edges_chain}", "bit matrix",
                                                                      "--variant sampled"),
      setup=geodesic_out_of_memory),
    C("sweep-nothing", "sweep", USAGE, ("give a SWEEP.toml or --preset NAME",)),
    C("sweep-preset", "sweep --preset nosuch", USAGE, ("unknown preset 'nosuch'",)),
    C("sweep-unknown-key", "sweep {bad_toml}", INPUT, ("{bad_toml}: unknown key(s) sigma", "known keys")),
    C("sweep-broken-toml", "sweep {broken_toml}", INPUT, ("{broken_toml}: not valid TOML",)),
    C("figures-no-points", "figures {sweep_empty}", INPUT, ("{sweep_empty}: no finished sweep points",)),
    C("figures-missing", "figures missing_dir", USAGE, ("missing_dir", "does not exist")),
    # plugin and internal errors: exit 3, named, traceback only on request
    C("plugin-compute-bug", "analyze {run} --metric buggy --layer sliding", INTERNAL,
      ("metric 'buggy' of plugin 'buggy-plugin' (buggy-dist)", "frame 0, layer 'sliding'", "KeyError: 'fraction'",
       "--traceback"), setup=add_metric(BuggyMetric)),
    C("plugin-compute-traceback", "--traceback analyze {run} --metric buggy --layer sliding", INTERNAL,
      ("Traceback (most recent call last)", "in compute", "metric 'buggy'"), setup=add_metric(BuggyMetric)),
    C("plugin-compute-traceback-last", "analyze {run} --metric buggy --layer sliding --traceback", INTERNAL,
      ("Traceback (most recent call last)", "metric 'buggy'"), setup=add_metric(BuggyMetric)),
    C("plugin-compute-traceback-env", "analyze {run} --metric buggy --layer sliding", INTERNAL,
      ("Traceback (most recent call last)", "metric 'buggy'"), setup=add_metric(BuggyMetric),
      env={"CFNTOOL_TRACEBACK": "1"}),
    C("plugin-reduce-bug", "analyze {run} --metric badreduce", INTERNAL,
      ("metric 'badreduce' of plugin 'badreduce-plugin'", "ZeroDivisionError"), setup=add_metric(BadReduce)),
    C("plugin-parameters", "analyze {run} --metric forgetful", INTERNAL,
      ("metric 'forgetful' does not keep its option(s) level", "dataclass"), setup=add_metric(Forgetful)),
    C("plugin-reader-bug", "analyze {run} --metric edges", INTERNAL,
      ("reader 'h5md' of plugin 'h5md' (cfntool", "frame 0", "TypeError"), setup=buggy_reader),
    C("plugin-reader-bug-info", "info {run}", INTERNAL,
      ("reader 'h5md' of plugin 'h5md' (cfntool", "frame 0", "TypeError"), setup=buggy_reader),
    C("internal-bug", "analyze {run} --metric edges", INTERNAL,
      ("internal error: AttributeError", "test_bad_inputs.py", "please report it", "--traceback"),
      setup=internal_bug),
]


def run_case(case: Case, files: dict[str, str]) -> tuple[int, str]:
    """Exit code and output (warnings appended as the command line shows them); no RuntimeWarning."""
    args = [a.format(**files) for a in case.args.split()]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = CliRunner().invoke(cli, args, env=case.env)
    numpy_warnings = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert not numpy_warnings, numpy_warnings
    return result.exit_code, result.output + "".join(warning_text(w.message, w.category) + "\n" for w in caught)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, files: dict[str, str], tmp_path: Path, monkeypatch: Any) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CFNTOOL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("CFNTOOL_TRACEBACK", raising=False)
    if case.setup is not None:
        case.setup(monkeypatch, files)
    code, output = run_case(case, files)
    assert code == case.code, output
    for fragment in case.expect:
        assert fragment.format(**files) in output, output
    if "Traceback" not in " ".join(case.expect):
        assert "Traceback" not in output, output
    if code != OK:
        errors = [line for line in output.splitlines() if line.startswith("Error:")]
        assert len(errors) == 1, output  # one line, one message


def test_the_table_is_big_enough_and_documented():
    """At least 80 cases, and docs/errors.md lists every one of them."""
    assert len(CASES) >= 80 and len({c.id for c in CASES}) == len(CASES)
    doc = (Path(__file__).resolve().parents[1] / "docs" / "errors.md").read_text()
    assert [c.id for c in CASES if f"`{c.id}`" not in doc] == []
