"""GSD plugin: HOOMD box convention, contacts as bonds, atomic writer, round trips; per-particle and
per-contact properties and observables in log chunks (checked against gsd's own reader and against
LF-DEM's output converted on the command line)."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from cfntool import Box, Contacts, ContactState, Frame, FrameError, MemoryTrajectory, OutputError
from cfntool.cli import cli
from cfntool_plugins.gsd import GSDTrajectory, open_gsd, sniff_gsd, write_gsd
from cfntool_plugins.h5md import H5MDTrajectory
from cfntool_plugins.lammps import open_lammps
from cfntool_plugins.lfdem import open_lfdem

FIX = Path(__file__).parent / "fixtures" / "lammps"
LFDEM = Path(__file__).parent / "fixtures" / "validation" / "lfdem_output" / "par_init_params_lfdem_stress10r_shear.dat"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("CFNTOOL_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))


@pytest.mark.parametrize("path", [FIX / "2d" / "shear.lammpstrj", FIX / "3d" / "shear3d.lammpstrj"])
def test_round_trip_from_lammps(tmp_path, path):
    traj = open_lammps(str(path), mu=0.5)
    out = tmp_path / "t.gsd"
    write_gsd(iter(traj), out, metadata=traj.metadata)
    assert sniff_gsd(str(out)) and not sniff_gsd(str(path))
    back = open_gsd(str(out))
    assert len(back) == len(traj) and back.metadata["mu"] == 0.5
    for a, b in zip(traj, back):
        assert a.box == b.box and a.step == b.step and a.strain == b.strain and a.time == b.time
        assert np.array_equal(a.ids, b.ids) and np.array_equal(a.types, b.types) and np.array_equal(a.radii, b.radii)
        assert a.contacts == b.contacts  # pairs, states and forces exactly
        assert np.abs(a.positions - b.positions).max() < 1e-5  # float32 in the HOOMD schema
        assert np.abs(a.velocities - b.velocities).max() < 1e-4 * max(1.0, np.abs(a.velocities).max())
        assert b.observables["shear_offset_unwrapped"] == a.observables["shear_offset_unwrapped"]
        assert_same_arrays(b.properties, a.properties)  # omega (and image in 3D)


def test_hoomd_box_convention(tmp_path):
    """A file written by HOOMD conventions (no cfntool log): centred box, dimensionless tilts."""
    import gsd.hoomd

    snap = gsd.hoomd.Frame()
    snap.configuration.box = [10.0, 8.0, 6.0, 0.5, 0.25, -0.5]
    snap.configuration.dimensions = 3
    snap.configuration.step = 42
    snap.particles.N = 2
    snap.particles.types = ["A", "B"]
    snap.particles.typeid = [0, 1]
    snap.particles.position = [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]
    snap.particles.image = [[0, 0, 0], [1, 0, 0]]
    snap.particles.diameter = [1.0, 2.0]
    snap.bonds.N = 1
    snap.bonds.types = ["polymer"]
    snap.bonds.group = [[0, 1]]
    with gsd.hoomd.open(tmp_path / "h.gsd", "w") as f:
        f.append(snap)
    frame = open_gsd(str(tmp_path / "h.gsd"))[0]
    assert frame.box.tilt.tolist() == [4.0, 1.5, -3.0]  # xy Ly, xz Lz, yz Lz
    h = frame.box.matrix
    assert np.allclose(frame.box.origin, -h.sum(axis=1) / 2)  # the HOOMD box corner
    assert np.allclose(frame.positions[1], [1.0, 2.0, 3.0] + h[:, 0])  # image shifts by a1
    assert frame.types.tolist() == [0, 1] and frame.radii.tolist() == [0.5, 1.0] and frame.step == 42
    assert frame.contacts is None  # bonds that are not contact states


def test_2d_contacts_as_bonds_and_reversed_groups(tmp_path):
    box = Box([4.0, 4.0], origin=[1.0, -1.0], tilt=[1.5])
    contacts = Contacts([[0, 1], [1, 2]], [ContactState.SLIDING, ContactState.NONSLIDING], [1.0, 2.0],
                        [[0.5, 0.0], [0.1, -0.2]])
    frame = Frame(positions=[[1.5, 0.0], [2.4, 0.1], [7.0, 2.5]], radii=[0.5, 0.5, 0.5], box=box, ids=[5, 7, 9],
                  types=[2, 2, 3], contacts=contacts, step=3, strain=0.375)
    write_gsd([frame], tmp_path / "c.gsd")
    back = open_gsd(str(tmp_path / "c.gsd"))
    import gsd.hoomd

    with gsd.hoomd.open(tmp_path / "c.gsd") as f:
        snap = f[0]
        assert snap.configuration.dimensions == 2 and snap.bonds.types == ["frictionless", "nonsliding", "sliding"]
        assert snap.bonds.typeid.tolist() == [2, 1]
        assert snap.configuration.box[3] == pytest.approx(1.5 / 4.0)
    got = back[0]
    assert got.contacts == contacts and got.box == box and got.ids.tolist() == [5, 7, 9]
    assert np.allclose(got.positions, frame.positions, atol=1e-6)
    clone = pickle.loads(pickle.dumps(back))
    assert clone._file is None and clone[0].contacts == contacts


def test_writer_is_atomic(tmp_path):
    good = Frame(positions=[[0.5, 0.5]], radii=[0.5], box=Box([2.0, 2.0]))

    def frames():
        yield good
        raise RuntimeError("source failed")

    with pytest.raises(RuntimeError):
        write_gsd(frames(), tmp_path / "x.gsd")
    assert list(tmp_path.iterdir()) == []
    write_gsd(MemoryTrajectory([good]), tmp_path / "x.gsd")
    assert isinstance(open_gsd(str(tmp_path / "x.gsd")), GSDTrajectory)


# -- properties and observables ---------------------------------------------------------------------
def assert_same_arrays(got: dict, expected: dict) -> None:
    """The same names, and for each the same values, shape and dtype (numpy ``str`` of any width for text)."""
    assert got.keys() == expected.keys()
    for name, value in expected.items():
        read, value = np.asarray(got[name]), np.asarray(value)
        assert read.shape == value.shape, name
        assert read.dtype.kind == "U" if value.dtype.kind == "U" else read.dtype == value.dtype, name
        assert np.array_equal(read, value, equal_nan=read.dtype.kind == "f"), name


def property_frame(n: int, pairs: list[tuple[int, int]], properties: dict, contact_properties: dict,
                   observables: dict, step: int = 0) -> Frame:
    m = len(pairs)
    contacts = Contacts(np.array(pairs, np.int64).reshape(m, 2), np.full(m, 2), np.arange(m) + 1.0,
                        np.ones((m, 2)), contact_properties, dimension=2)
    return Frame(positions=np.stack([np.arange(n) + 0.5, np.full(n, 2.0)], axis=1), radii=np.full(n, 0.5),
                 box=Box([float(n) + 1, 4.0]), contacts=contacts, step=step, observables=observables,
                 properties=properties)


def test_properties_of_every_kind_round_trip_and_follow_each_frame(tmp_path):
    """Frame 0 has properties of every storable dtype and shape; frame 1 drops some, changes the shape of one
    and adds one (GSD stores each frame's own), frame 2 has no contacts: each frame reads back exactly as
    given, and a property of frame 0 that frame 1 lacks is not read into frame 1 (gsd's reader gives a frame
    without a chunk frame 0's)."""
    n, pairs = 4, [(0, 1), (1, 2), (2, 3)]
    first = property_frame(n, pairs, {
        "omega": np.array([0.5, -1.0, 2.0, 0.0]), "image": np.arange(8, dtype=np.int32).reshape(4, 2),
        "flag": np.array([True, False, True, True]), "half": np.array([0.1, 0.2, 0.3, 0.4], np.float16),
        "stress": np.arange(16.0).reshape(4, 2, 2), "column": np.ones((4, 1), np.uint8), "none": np.zeros((4, 0)),
        "tag": np.array(["a", "", "αβ", "d e"]), "big": np.array([2**62, -1, 0, 7], np.int64),
        "nan": np.array([np.nan, 1.0, np.inf, -0.0])}, {
        "normal": np.array([[1.0, 0.0], [0.0, 1.0], [0.6, 0.8]]), "gap": np.array([-1e-3, 2e-3, 0.0]),
        "code": np.array([3, 1, 2], np.uint16), "label": np.array(["x", "yy", "é"])}, {
        "stress": np.array([[1.0, 0.5], [0.5, -1.0]]), "steps": 12, "jammed": False, "phase": "flowing",
        "counts": np.array([1, 2, 3], np.int64), "viscosity": 2.5})
    second = property_frame(n, pairs[:2], {"omega": np.array([1.0, 2.0, 3.0, 4.0]),
                                           "image": np.zeros((4, 3), np.int32), "late": np.arange(4)},
                            {"gap": np.array([5.0, 6.0])}, {"viscosity": 3.5}, step=1)
    third = property_frame(n, [], {"omega": np.zeros(4)}, {"gap": np.zeros(0)}, {}, step=2)
    write_gsd([first, second, third], tmp_path / "p.gsd")
    back = list(open_gsd(str(tmp_path / "p.gsd")))
    for frame, original in zip(back, [first, second, third], strict=True):
        assert frame.contacts == original.contacts
        assert_same_arrays(frame.properties, original.properties)
        assert_same_arrays(frame.contacts.properties, original.contacts.properties)
        assert_same_arrays(frame.observables, original.observables)
    assert isinstance(back[0].observables["steps"], int) and back[0].observables["phase"] == "flowing"
    assert back[2].contacts.properties["gap"].shape == (0,)


def test_gsd_reads_the_property_chunks_as_hoomd_logs(tmp_path):
    """gsd's own reader opens the file: each property is a log chunk of one row per particle (or bond, in
    the bonds' order), trailing axes flattened; HOOMD's read_log takes the per-particle ones as time series."""
    import gsd.hoomd

    frames = [property_frame(3, [(0, 2), (1, 2)], {"omega": np.arange(3.0) + k, "stress": np.ones((3, 2, 2)) * k},
                             {"normal": np.array([[1.0, 0.0], [0.0, 1.0]]) * k}, {"kn": 10.0 * k}, step=k)
              for k in range(3)]
    write_gsd(frames, tmp_path / "h.gsd")
    with gsd.hoomd.open(tmp_path / "h.gsd") as f:
        assert len(f) == 3
        snap = f[2]
        assert snap.particles.N == 3 and snap.bonds.N == 2 and snap.bonds.group.tolist() == [[0, 2], [1, 2]]
        assert snap.log["particles/cfntool/omega"].tolist() == [2.0, 3.0, 4.0]
        assert snap.log["particles/cfntool/stress"].shape == (3, 4)
        assert snap.log["bonds/cfntool/normal"].tolist() == [[2.0, 0.0], [0.0, 2.0]]
        assert json.loads(snap.log["cfntool/fields"])["particles"]["stress"] == ["<f8", [2, 2]]
    series = gsd.hoomd.read_log(str(tmp_path / "h.gsd"), glob_pattern="log/particles/*")
    assert series["log/particles/cfntool/omega"].tolist() == [[0.0, 1.0, 2.0], [1.0, 2.0, 3.0], [2.0, 3.0, 4.0]]
    assert series["configuration/step"].tolist() == [0, 1, 2]


def test_converted_lfdem_run_keeps_every_property_through_gsd_to_h5md(tmp_path):
    """LF-DEM -> GSD -> H5MD on the command line: every frame's particle properties, contact properties
    (the int_ columns) and observables are the LF-DEM reader's, exactly, in both files."""
    gsd_path, h5md_path = tmp_path / "run.gsd", tmp_path / "run.h5md"
    for source, out in ((LFDEM, gsd_path), (gsd_path, h5md_path)):
        result = CliRunner().invoke(cli, ["convert", str(source), str(out)], catch_exceptions=False)
        assert result.exit_code == 0, result.output
    source = list(open_lfdem(str(LFDEM)))
    assert {"gap", "normal", "lubrication_tangential_force"} <= source[0].contacts.properties.keys()
    assert {"angular_velocity", "non_affine_displacement"} <= source[0].properties.keys()
    for traj in (open_gsd(str(gsd_path)), H5MDTrajectory(h5md_path)):
        for frame, original in zip(traj, source, strict=True):
            assert frame.contacts == original.contacts and len(frame.contacts) > 400
            assert_same_arrays(frame.properties, original.properties)
            assert_same_arrays(frame.contacts.properties, original.contacts.properties)
            assert_same_arrays(frame.observables, original.observables)


DTYPES = [np.float64, np.float32, np.float16, np.int64, np.int8, np.uint32, np.bool_, np.str_]


def random_array(rng: np.random.Generator, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    if dtype is np.str_:
        return np.array([f"t{v}" * (v % 3) for v in rng.integers(0, 9, shape).ravel()]).reshape(shape)
    if dtype is np.bool_:
        return rng.random(shape) < 0.5
    return (rng.normal(size=shape) * 50).astype(dtype)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 5), m=st.integers(0, 4), seed=st.integers(0, 2**32 - 1),
       specs=st.lists(st.tuples(st.sampled_from(["particles", "contacts", "observables"]),
                                st.lists(st.integers(0, 3), max_size=3), st.sampled_from(range(len(DTYPES)))),
                      max_size=6))
def test_any_property_shape_and_dtype_round_trips(tmp_path_factory, n, m, seed, specs):
    """Any number of particles and contacts (zero included) and arrays of any shape (zero-length axes too)
    and storable dtype: they read back with their values, shapes and dtypes."""
    rng = np.random.default_rng(seed)
    n = max(n, 2) if m else n
    everything = [(i, j) for i in range(n) for j in range(i + 1, n)]
    pairs = [everything[k] for k in sorted(rng.choice(len(everything), min(m, len(everything)), replace=False))]
    groups: dict[str, dict] = {"particles": {}, "contacts": {}, "observables": {}}
    for k, (group, shape, dtype) in enumerate(specs):
        rows = {"particles": (n,), "contacts": (len(pairs),), "observables": ()}[group]
        groups[group][f"p{k}"] = random_array(rng, (*rows, *shape), DTYPES[dtype])
    frame = property_frame(n, pairs, groups["particles"], groups["contacts"], groups["observables"])
    path = tmp_path_factory.mktemp("props") / "t.gsd"
    write_gsd([frame, frame], path)
    for back in open_gsd(str(path)):
        assert_same_arrays(back.properties, frame.properties)
        assert_same_arrays(back.contacts.properties, frame.contacts.properties)
        assert_same_arrays(back.observables, frame.observables)


@pytest.mark.parametrize(("where", "value", "message"), [
    ("properties", np.ones(2, complex), r"frame 1: per-particle property 'bad' has dtype complex128; GSD stores "
                                        r"integers, floats of up to 64 bits, booleans and text"),
    ("contacts", np.array([{}], dtype=object), r"frame 1: contact property 'bad' has dtype object"),
    ("observables", np.longdouble(1.5), r"frame 1: observable 'bad' has dtype float128"),
    ("properties", np.array([b"a", b"b"]), r"frame 1: per-particle property 'bad' has dtype \|S1"),
])
def test_array_gsd_cannot_hold_is_an_error_and_no_file(tmp_path, where, value, message):
    """An array GSD has no type for is an OutputError naming the file, frame, array and dtype; the file is
    not written at all (no partial file either)."""
    good = property_frame(2, [(0, 1)], {}, {}, {})
    bad = property_frame(2, [(0, 1)], {"bad": value} if where == "properties" else {},
                         {"bad": value} if where == "contacts" else {},
                         {"bad": value} if where == "observables" else {}, step=1)
    with pytest.raises(OutputError, match=r"x.gsd: " + message):
        write_gsd([good, bad], tmp_path / "x.gsd")
    assert list(tmp_path.iterdir()) == []


def hand_written(path: Path, fields: dict, log: dict) -> None:
    """A one-particle GSD frame written with gsd alone, with this description and these log chunks."""
    import gsd.hoomd

    snap = gsd.hoomd.Frame()
    snap.configuration.box = [4.0, 4.0, 1.0, 0.0, 0.0, 0.0]
    snap.configuration.dimensions = 2
    snap.particles.N = 1
    snap.particles.types = ["A"]
    if fields:
        log = log | {"cfntool/fields": json.dumps({"chunks": ["cfntool/fields", *log]} | fields)}
    snap.log = log
    with gsd.hoomd.open(path, "w") as f:
        f.append(snap)


@pytest.mark.parametrize(("fields", "log", "message"), [
    ({"particles": {"omega": ["<f8", []]}}, {}, r"frame 0\): log/particles/cfntool/omega is missing; "
                                               r"log/cfntool/fields lists per-particle property 'omega'"),
    ({"particles": {"omega": ["<f8", [3]]}}, {"particles/cfntool/omega": np.ones(2)},
     r"log/particles/cfntool/omega has 2 values; per-particle property 'omega' has shape \(1, 3\) in "
     r"log/cfntool/fields"),
    ({"particles": {"omega": ["<x9", []]}}, {}, r"log/cfntool/fields is not cfntool's description"),
    ({"particles": {"omega": ["<f8", [3]]}}, {"particles/cfntool/omega": "[1, 2]"},
     r"log/particles/cfntool/omega does not hold per-particle property 'omega' \(float64\)"),
])
def test_damaged_description_is_an_error(tmp_path, fields, log, message):
    hand_written(tmp_path / "d.gsd", fields, log)
    with pytest.raises(FrameError, match=r"d.gsd \(frame 0\): " if "frame 0" not in message else message):
        open_gsd(str(tmp_path / "d.gsd"))[0]


def test_file_without_description_reads_its_scalar_observables(tmp_path):
    """Files of older cfntool versions: observables are the scalar log/cfntool/obs/* chunks, no properties."""
    hand_written(tmp_path / "old.gsd", {}, {"cfntool/obs/viscosity": np.array([2.5]),
                                            "particles/other": np.array([7.0])})
    frame = open_gsd(str(tmp_path / "old.gsd"))[0]
    assert frame.observables == {"viscosity": 2.5} and frame.properties == {}


def test_arrays_that_come_and_go_leave_every_frame_readable_by_gsd(tmp_path):
    """A property and contact forces first met in frame 2, contacts that vanish, velocities that stop: gsd's
    own reader opens every frame (it fails on a frame without a chunk that frame 0 lacks, so the writer adds
    empty ones), and cfntool reads each frame as given, not frame 0's values where a frame has none."""
    import gsd.hoomd

    def frame(k: int, late: bool, contacts: Contacts | None, velocities: bool) -> Frame:
        return Frame(positions=[[0.5, 0.5], [1.5, 0.5], [2.5, 0.5]], radii=[0.5] * 3, box=Box([4.0, 4.0]),
                     velocities=np.full((3, 2), k + 1.0) if velocities else None, contacts=contacts, step=k,
                     properties={"late": np.arange(3) * k} if late else {}, observables={"k": k} if late else {})

    with_forces = Contacts([[0, 1], [1, 2]], [2, 3], [1.0, 2.0], [[0.1, 0.0], [0.0, 0.2]])
    frames = [frame(0, False, Contacts([[0, 1]], [1]), True), frame(1, False, None, True),
              frame(2, True, with_forces, False), frame(3, False, None, False), frame(4, True, with_forces, True)]
    write_gsd(frames, tmp_path / "t.gsd")
    assert [p.name for p in tmp_path.iterdir()] == ["t.gsd"]
    with gsd.hoomd.open(tmp_path / "t.gsd") as f:
        logs = [f[k].log for k in range(len(frames))]
    assert logs[2]["particles/cfntool/late"].tolist() == [0, 2, 4] and logs[1]["particles/cfntool/late"].size == 0
    assert logs[3]["bonds/force_normal"].size == 0
    back = list(open_gsd(str(tmp_path / "t.gsd")))
    for got, original in zip(back, frames, strict=True):
        assert got.contacts == original.contacts and (got.contacts is None) == (original.contacts is None)
        assert_same_arrays(got.properties, original.properties)
        assert got.observables == original.observables
        assert (got.velocities is None) == (original.velocities is None)
        assert original.velocities is None or np.array_equal(got.velocities, original.velocities)


def test_converted_extxyz_property_that_changes_shape_is_kept_frame_by_frame(tmp_path):
    """GSD stores each frame's own arrays: an Extended XYZ column of 3 components, then 2, and a text column,
    come back as the extxyz reader gives them."""
    from cfntool_plugins.extxyz import open_extxyz

    header = 'Lattice="10 0 0 0 10 0 0 0 10" Properties=species:S:1:pos:R:3:radius:R:1:q:R:{}:tag:S:1 pbc="T T T"'
    source = tmp_path / "q.xyz"
    source.write_text(f"1\n{header.format(3)}\nA 1 1 1 0.5 1 2 3 x\n1\n{header.format(2)}\nA 1 1 1 0.5 1 2 yz\n")
    result = CliRunner().invoke(cli, ["convert", str(source), str(tmp_path / "q.gsd")], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    back, original = list(open_gsd(str(tmp_path / "q.gsd"))), list(open_extxyz(str(source)))
    assert [f.properties["q"].tolist() for f in back] == [[[1.0, 2.0, 3.0]], [[1.0, 2.0]]]
    assert [f.properties["tag"].tolist() for f in back] == [["x"], ["yz"]]
    for got, expected in zip(back, original, strict=True):
        assert_same_arrays(got.properties, expected.properties)
