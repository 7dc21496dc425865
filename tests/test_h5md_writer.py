"""H5MD writer: contacts are particle ids as H5MD 1.1 reads them (checked against the raw text of a
real LAMMPS dump local and a plain h5py reading of the specification), files of older cfntool versions
(row indices) still read, per-particle text fields are stored as strings and read back, and contact
properties (LF-DEM's gap, normal, lubrication forces...) survive a conversion (checked against the raw
text of LF-DEM's int_ file)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from cfntool import Box, Contacts, Frame, FrameError, InputError, OutputError
from cfntool.atomic import partial_path
from cfntool.cli import cli
from cfntool_plugins.extxyz import open_extxyz
from cfntool_plugins.h5md import H5MDTrajectory, H5MDWriter, write_h5md
from cfntool_plugins.lammps import open_lammps
from cfntool_plugins.lfdem import open_lfdem

LAMMPS = Path(__file__).parent / "fixtures" / "lammps" / "2d"
LFDEM = Path(__file__).parent / "fixtures" / "validation" / "lfdem_output"
LFDEM_NAME = "init_params_lfdem_stress10r_shear"
pytestmark = pytest.mark.filterwarnings("ignore:.*strain is unwrapped", "ignore:.*no mu was given")


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("CFNTOOL_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))


def local_id_pairs(path: Path) -> list[set[tuple[int, int]]]:
    """A naive parse of a LAMMPS dump local: per frame, the (patom1, patom2) id pairs, sorted."""
    lines = path.read_text().splitlines()
    frames, k = [], 0
    while k < len(lines):
        if lines[k].startswith("ITEM: NUMBER OF"):
            count = int(lines[k + 1])
            while not lines[k].startswith("ITEM: CONTACTS"):
                k += 1
            frames.append({tuple(sorted(map(int, row.split()[:2]))) for row in lines[k + 1:k + 1 + count]})
            k += count
        k += 1
    return frames


def spec_reading(path: Path) -> list[tuple[set[tuple[int, int]], dict[int, np.ndarray]]]:
    """/connectivity/contacts read by the H5MD 1.1 rules alone, with h5py: the tuples of the group
    ``particles_group`` names, ids put in correspondence with the equal values of its ``id``, tuples
    holding the fill value ignored. Per frame: the id pairs, and the position of each id's row."""
    out = []
    with h5py.File(path, "r") as h5:
        contacts = h5["connectivity/contacts"]
        group = h5[contacts.attrs["particles_group"]]
        value = contacts["value"]
        assert value.id.get_create_plist().fill_value_defined() == h5py.h5d.FILL_VALUE_USER_DEFINED
        for k in range(value.shape[0]):
            assert contacts["step"][k] == group["id/step"][k] == group["position/step"][k]
            row_of = {int(i): r for r, i in enumerate(group["id/value"][k])}
            tuples = [t for t in value[k].tolist() if value.fillvalue not in t]
            positions = group["position/value"][k]
            out.append(({tuple(sorted(t)) for t in tuples},
                        {i: positions[row_of[i]] for t in tuples for i in t}))
    return out


def shuffled(frame: Frame, rng: np.random.Generator) -> Frame:
    """``frame`` with its rows in a random order (contacts, and their tangential force's sign, follow)."""
    perm = rng.permutation(frame.n)
    row_of = np.argsort(perm)  # old row -> new row
    c = frame.contacts
    pairs = row_of[c.pairs]
    swap = pairs[:, 0] > pairs[:, 1]
    tangential = c.tangential_force.copy()
    tangential[swap] *= -1
    contacts = Contacts(np.sort(pairs, axis=1), c.state, c.normal_force, tangential, dimension=frame.dimension)
    return Frame(positions=frame.positions[perm], radii=frame.radii[perm], box=frame.box, ids=frame.ids[perm],
                 types=frame.types[perm], velocities=frame.velocities[perm], forces=frame.forces[perm],
                 contacts=contacts, time=frame.time, step=frame.step, strain=frame.strain)


def id_pairs(frame: Frame) -> set[tuple[int, int]]:
    return {tuple(sorted(p)) for p in frame.ids[frame.contacts.pairs].tolist()}


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


# -- contacts are particle ids ---------------------------------------------------------------------
def test_converted_lammps_dump_stores_the_dump_local_id_pairs(tmp_path):
    """A real LAMMPS run (ids 1..200): a spec reader sees the very id pairs of the dump local file."""
    out = tmp_path / "shear.h5md"
    result = run("convert", LAMMPS / "shear.lammpstrj", out)
    assert result.exit_code == 0, result.output
    source = local_id_pairs(LAMMPS / "shear.local")
    assert len(source) == 7 and all(len(s) > 300 for s in source)
    spec = spec_reading(out)
    assert [pairs for pairs, _ in spec] == source
    traj = H5MDTrajectory(out)
    assert traj[0].ids.min() == 1
    assert [id_pairs(frame) for frame in traj] == source
    with h5py.File(out) as h5:
        assert h5["connectivity/contacts"].attrs["cfntool_indexing"] == "id"


def test_shuffled_rows_keep_their_contacts(tmp_path):
    """Rows in a different random order in every frame: the ids of the pairs, and the particles at the rows
    they name, are the source's, read by cfntool and by the specification's rules."""
    rng = np.random.default_rng(3)
    frames = [shuffled(f, rng) for f in open_lammps(str(LAMMPS / "shear.lammpstrj"))]
    assert not np.array_equal(frames[0].ids, frames[1].ids)
    path = tmp_path / "shuffled.h5md"
    write_h5md(frames, path)
    source = local_id_pairs(LAMMPS / "shear.local")
    for frame, pairs, (spec_pairs, spec_positions) in zip(frames, source, spec_reading(path), strict=True):
        assert spec_pairs == pairs
        position_of = dict(zip(frame.ids.tolist(), frame.positions))
        assert all(np.array_equal(p, position_of[i]) for i, p in spec_positions.items())
    traj = H5MDTrajectory(path)
    assert [id_pairs(f) for f in traj] == source
    assert all(a == b for a, b in zip(frames, traj, strict=True))  # rows, states and force signs too


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 12), first_id=st.integers(0, 10**6), spread=st.sampled_from([1, 3, 100]),
       seed=st.integers(0, 2**32 - 1))
def test_any_ids_and_row_order_round_trip(tmp_path_factory, n, first_id, spread, seed):
    """Ids in any order, dense (a permutation) or sparse (the reader's two ways of matching them)."""
    rng = np.random.default_rng(seed)
    ids = first_id + rng.choice(spread * n, n, replace=False)
    everything = np.array([(i, j) for i in range(n) for j in range(i + 1, n)])
    pairs = everything[rng.random(len(everything)) < 0.4]
    m = len(pairs)
    frame = Frame(positions=rng.random((n, 2)) * 5, radii=np.full(n, 0.5), box=Box([5.0, 5.0]), ids=ids,
                  contacts=Contacts(pairs, rng.integers(1, 4, m), rng.random(m), rng.normal(size=(m, 2)),
                                    dimension=2))
    path = tmp_path_factory.mktemp("ids") / "t.h5md"
    write_h5md([frame], path)
    assert spec_reading(path)[0][0] == id_pairs(frame)
    assert H5MDTrajectory(path)[0] == frame


@pytest.mark.parametrize(("unknown", "gap"), [(0, False), (201, False), (137, True)])
def test_contact_with_an_id_not_in_the_frame_is_an_error(tmp_path, unknown, gap):
    """Dense ids (LAMMPS's 1..200, or with one gap): an id below them, above them, or in the gap."""
    frames = list(open_lammps(str(LAMMPS / "shear.lammpstrj")))[:2]
    if gap:
        frames = [replace(f, ids=np.where(f.ids >= unknown, f.ids + 1, f.ids)) for f in frames]
    path = tmp_path / "shear.h5md"
    write_h5md(frames, path)
    with h5py.File(path, "a") as h5:
        h5["connectivity/contacts/value"][1, 2] = [5, unknown]
    with pytest.raises(InputError, match=rf"shear.h5md: frame 1: /connectivity/contacts: contact 2 refers to "
                                         rf"particle id {unknown}, which is not in /particles/all/id"):
        H5MDTrajectory(path)[1]
    assert len(H5MDTrajectory(path)[0].contacts) == 376


def test_id_equal_to_the_fill_value_is_an_error(tmp_path):
    frame = Frame(positions=np.zeros((2, 2)) + [[1, 1], [3, 3]], radii=np.ones(2), box=Box([5.0, 5.0]),
                  ids=[-1, 4])
    with pytest.raises(FrameError, match=r"x.h5md: frame 0 has particle id -1, the fill value of "
                                         r"/particles/all/id"):
        write_h5md([frame], tmp_path / "x.h5md")


# -- files of older cfntool versions: row indices --------------------------------------------------
def as_old_writer(path: Path, marker: str | None) -> None:
    """Rewrite a file's contacts as cfntool wrote them before: row indices, marked "row" (or, before
    the marker existed, not marked at all; the creator says cfntool)."""
    with h5py.File(path, "a") as h5:
        contacts = h5["connectivity/contacts"]
        value = contacts["value"]
        for k in range(value.shape[0]):
            row_of = {int(i): r for r, i in enumerate(h5["particles/all/id/value"][k])}
            value[k] = [[-1, -1] if -1 in t else [row_of[t[0]], row_of[t[1]]] for t in value[k].tolist()]
        del contacts.attrs["cfntool_indexing"]
        if marker is not None:
            contacts.attrs["cfntool_indexing"] = marker
        assert h5["h5md/creator"].attrs["name"] == "cfntool"


@pytest.mark.parametrize("marker", ["row", None])
def test_row_indexed_files_of_older_versions_still_read(tmp_path, marker):
    rng = np.random.default_rng(5)
    frames = [shuffled(f, rng) for f in open_lammps(str(LAMMPS / "shear.lammpstrj"))][:3]
    path = tmp_path / "old.h5md"
    write_h5md(frames, path)
    as_old_writer(path, marker)
    with h5py.File(path) as h5:  # the old layout: a spec reader would not find these ids
        assert h5["connectivity/contacts/value"][0].max() < 200 <= h5["particles/all/id/value"][0].max()
    traj = H5MDTrajectory(path)
    assert all(a == b for a, b in zip(frames, traj, strict=True))
    assert [id_pairs(f) for f in traj] == local_id_pairs(LAMMPS / "shear.local")[:3]


def test_resume_refuses_a_row_indexed_partial_file(tmp_path):
    frames = [shuffled(f, np.random.default_rng(0)) for f in open_lammps(str(LAMMPS / "shear.lammpstrj"))][:2]
    path = tmp_path / "run.h5md"
    with pytest.raises(RuntimeError), H5MDWriter(path) as writer:
        writer.write(frames[0])
        raise RuntimeError("killed")
    partial = tmp_path / "run.h5md.partial"
    with h5py.File(partial, "a") as h5:
        h5["connectivity/contacts"].attrs["cfntool_indexing"] = "row"
    with pytest.raises(FrameError, match=r"run.h5md.partial: its contacts are row indices \(written by an older "
                                         r"cfntool\)"):
        H5MDWriter(path, resume=True)


# -- per-particle text fields -----------------------------------------------------------------------
XYZ = """\
3
Lattice="10 0 0 0 10 0 0 0 10" Properties=species:S:1:pos:R:3:radius:R:1:tag:S:1:flag:L:1 pbc="T T T"
A 1 1 1 0.5 a T
B 2 2 2 0.5 bb F
A 3 3 3 0.5 c T
3
Lattice="10 0 0 0 10 0 0 0 10" Properties=species:S:1:pos:R:3:radius:R:1:tag:S:1:flag:L:1 pbc="T T T"
A 1 1 2 0.5 longer F
B 2 2 3 0.5 x F
A 3 3 4 0.5 αβ T
"""


def test_converted_extxyz_text_column_is_stored_as_strings(tmp_path):
    source = tmp_path / "tags.xyz"
    source.write_text(XYZ, encoding="utf-8")
    out = tmp_path / "tags.h5md"
    result = run("convert", source, out)
    assert result.exit_code == 0, result.output
    tags = [["a", "bb", "c"], ["longer", "x", "αβ"]]
    with h5py.File(out) as h5:
        value = h5["particles/all/cfntool_tag/value"]
        assert h5py.check_string_dtype(value.dtype).encoding == "utf-8"
        assert [[s.decode("utf-8") for s in row] for row in value[...]] == tags
    traj = H5MDTrajectory(out)
    for frame, original, expected in zip(traj, open_extxyz(str(source)), tags, strict=True):
        assert frame.properties["tag"].tolist() == expected and frame.properties["tag"].dtype.kind == "U"
        assert np.array_equal(frame.properties["flag"], original.properties["flag"])
        assert frame == original


def test_text_fields_of_any_shape_round_trip(tmp_path):
    names = np.array([["", "é"], ["a b", "ccc"], ["d", "e"]])
    frame = Frame(positions=np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]), radii=np.ones(3),
                  box=Box([5.0, 5.0]), properties={"names": names, "label": np.array(["x", "y", "z"])})
    path = tmp_path / "t.h5md"
    write_h5md([frame, frame], path)
    for read in H5MDTrajectory(path):
        assert read.properties["names"].tolist() == names.tolist()
        assert read.properties["label"].tolist() == ["x", "y", "z"]


@settings(max_examples=6, deadline=None)
@given(block=st.integers(1, 4), counts=st.lists(st.integers(0, 6), min_size=1, max_size=7), late=st.integers(0, 6),
       seed=st.integers(0, 2**32 - 1))
def test_frames_buffered_in_blocks_read_back_as_written(tmp_path_factory, block, counts, late, seed):
    """Frames are written in blocks of any size (BLOCK_FRAMES): contact lists that grow, shrink and vanish across
    block boundaries, and an observable that first appears mid-run (earlier frames read it as missing), come
    back frame by frame as given; an interrupted writer's partial file holds every flushed frame."""
    from cfntool_plugins.h5md import writer as h5md_writer

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(h5md_writer, "BLOCK_FRAMES", block)
        _check_blocks(tmp_path_factory, h5md_writer, block, counts, late, seed)


def _check_blocks(tmp_path_factory, h5md_writer, block, counts, late, seed):
    rng = np.random.default_rng(seed)
    n = 7
    everything = np.array([(i, j) for i in range(n) for j in range(i + 1, n)])
    frames = []
    for k, m in enumerate(counts):
        pairs = everything[rng.choice(len(everything), m, replace=False)]
        observables = {"viscosity": float(rng.random())} | ({"kn": float(k)} if k >= late else {})
        frames.append(Frame(positions=rng.random((n, 2)) * 5, radii=np.full(n, 0.5), box=Box([5.0, 5.0]),
                            contacts=Contacts(pairs, rng.integers(1, 4, m), rng.random(m), rng.normal(size=(m, 2)),
                                              dimension=2), step=10 * k, time=0.5 * k, observables=observables))
    path = tmp_path_factory.mktemp("blocks") / "t.h5md"
    write_h5md(frames, path)
    traj = H5MDTrajectory(path)
    assert len(traj) == len(frames)
    for k, (frame, back) in enumerate(zip(frames, traj, strict=True)):
        assert np.array_equal(back.positions, frame.positions) and (back.step, back.time) == (frame.step, frame.time)
        assert id_pairs(back) == id_pairs(frame)
        assert back.observables["viscosity"] == frame.observables["viscosity"]
        assert ("kn" in back.observables and back.observables["kn"] == k) if k >= late else \
            ("kn" not in back.observables or np.isnan(back.observables["kn"]))
    partial = tmp_path_factory.mktemp("partial") / "t.h5md"
    writer = H5MDWriter(partial)
    for frame in frames:
        writer.write(frame)
    flushed = len(frames) // block * block
    writer.h5.close()  # a crash: the buffered frames are lost, the flushed ones stay
    with h5py.File(h5md_writer.partial_path(partial), "r") as h5:
        rows = [h5[f"{name}/step"].shape[0] if name in h5 else 0
                for name in ("particles/all/position", "particles/all/box/edges", "observables/viscosity")]
        assert rows == [flushed] * 3
        if flushed:
            assert h5["particles/all/position/value"].shape[0] == flushed


# -- contact properties -----------------------------------------------------------------------------
def int_file_rows(path: Path) -> list[dict[tuple[int, int], list[float]]]:
    """A naive parse of an LF-DEM int_ file: per frame, the rows whose state (column 3) is not 0, by
    (particle 1, particle 2) label, as the numbers written."""
    frames: list[dict[tuple[int, int], list[float]]] = []
    for line in path.read_text().splitlines():
        if line.startswith("# cumulated strain"):
            frames.append({})
        elif line.strip() and not line.startswith("#") and frames:
            row = [float(v) for v in line.split()]
            if row[2] != 0:
                frames[-1][int(row[0]), int(row[1])] = row
    return frames


def assert_same_contact_properties(back: Contacts, source: Contacts) -> None:
    assert back == source  # pairs, states and forces
    assert back.properties.keys() == source.properties.keys()
    for name, value in source.properties.items():
        read = back.properties[name]
        assert (read.dtype.kind == "U" if value.dtype.kind == "U" else read.dtype == value.dtype), name
        assert np.array_equal(read, value), name


def refused(frames: list[Frame], path: Path, error: type[Exception], message: str) -> list[Frame]:
    """Frames of which one is refused with ``error`` matching ``message``: write_h5md leaves no file at all,
    and a resumable writer (an H5MDWriter closed by the error) no file under the name; the frames its partial
    file holds, the ones before the refused frame, are returned."""
    with pytest.raises(error, match=message):
        write_h5md(frames, path)
    assert not path.exists() and not partial_path(path).exists()
    with pytest.raises(error, match=message), H5MDWriter(path) as writer:
        for frame in frames:
            writer.write(frame)
    assert not path.exists()
    return list(H5MDTrajectory(partial_path(path)))


def test_converted_lfdem_run_keeps_every_contact_property(tmp_path):
    """Every int_ column cfntool has no slot for comes back from the H5MD file in every frame: equal to the
    LF-DEM reader's arrays, and to the numbers of the int_ file (the 2D normal is LF-DEM's x and z)."""
    out = tmp_path / "run.h5md"
    result = run("convert", LFDEM / f"par_{LFDEM_NAME}.dat", out)
    assert result.exit_code == 0, result.output
    source, back = list(open_lfdem(str(LFDEM / f"par_{LFDEM_NAME}.dat"))), H5MDTrajectory(out)
    assert back.metadata["contact_properties"] == sorted(source[0].contacts.properties)
    assert {"normal", "gap", "lubrication_tangential_force", "viscosity_contribution"} <= set(back.metadata[
        "contact_properties"])
    raw = int_file_rows(LFDEM / f"int_{LFDEM_NAME}.dat")
    assert len(raw) == len(source) == len(back) == 11
    for frame, original, rows in zip(back, source, raw, strict=True):
        assert_same_contact_properties(frame.contacts, original.contacts)
        c = frame.contacts
        written = np.array([rows[i, j] for i, j in c.pairs.tolist()])
        assert len(c) == len(rows) > 400
        assert np.array_equal(c.properties["normal"], written[:, [3, 5]])
        assert np.array_equal(c.properties["gap"], written[:, 6])
        assert np.array_equal(c.properties["lubrication_tangential_force"], written[:, [8, 10]])
        assert np.array_equal(c.properties["viscosity_contribution"], written[:, 16])
    with h5py.File(out) as h5:  # one element a property, sampled with the contacts
        gap = h5["connectivity/contacts_cfntool_gap"]
        assert gap["value"].shape == h5["connectivity/contacts_force_normal/value"].shape
        assert h5["connectivity/contacts_cfntool_normal/value"].shape[2] == 2
        assert np.array_equal(gap["step"], h5["connectivity/contacts/step"])


def test_lfdem_frame_without_interactions_between_frames_with_them(tmp_path):
    """LF-DEM writes no int_ frame for a configuration without interactions: that frame's contacts (none,
    without properties) are written as fill rows and read back as no contacts with empty properties."""
    for kind in ("par", "data"):
        (tmp_path / f"{kind}_{LFDEM_NAME}.dat").write_bytes((LFDEM / f"{kind}_{LFDEM_NAME}.dat").read_bytes())
    text = (LFDEM / f"int_{LFDEM_NAME}.dat").read_text()
    start, end = text.index("# cumulated strain : 1.03\n"), text.index("# cumulated strain : 1.04\n")
    (tmp_path / f"int_{LFDEM_NAME}.dat").write_text(text[:start] + text[end:])
    with pytest.warns(UserWarning, match="1 of 11 par_ frames have no int_ frame"):
        source = list(open_lfdem(str(tmp_path / f"par_{LFDEM_NAME}.dat")))
    assert len(source[3].contacts) == 0 and not source[3].contacts.properties
    out = tmp_path / "run.h5md"
    write_h5md(source, out)
    back = list(H5MDTrajectory(out))
    for k, (frame, original) in enumerate(zip(back, source, strict=True)):
        if k == 3:
            assert frame.contacts == original.contacts
            assert {n: v.shape for n, v in frame.contacts.properties.items()} == {
                n: (0, *v.shape[1:]) for n, v in source[2].contacts.properties.items()}
        else:
            assert_same_contact_properties(frame.contacts, original.contacts)


def contact_frame(rng: np.random.Generator, m: int, ids: np.ndarray, properties: bool = True, step: int = 0) -> Frame:
    """A 3D frame of len(ids) particles with ``m`` contacts carrying a vector, a scalar, an integer pair,
    a 2 x 2 matrix and a text property (none at all when not ``properties``)."""
    n = len(ids)
    everything = np.array([(i, j) for i in range(n) for j in range(i + 1, n)])
    pairs = everything[np.sort(rng.choice(len(everything), m, replace=False))].reshape(m, 2)
    props = {"normal": rng.normal(size=(m, 3)), "gap": rng.random(m), "code": rng.integers(-5, 5, (m, 2)),
             "stress": rng.normal(size=(m, 2, 2)), "label": np.array([f"c{k}é" * (k % 3) for k in range(m)])}
    return Frame(positions=rng.random((n, 3)) * 5, radii=np.full(n, 0.5), box=Box([5.0, 5.0, 5.0]), ids=ids,
                 contacts=Contacts(pairs, rng.integers(1, 4, m), rng.random(m), rng.normal(size=(m, 3)),
                                   props if properties else None, dimension=3), step=step)


@settings(max_examples=20, deadline=None)
@given(counts=st.lists(st.integers(0, 8), min_size=1, max_size=7), bare=st.lists(st.booleans(), min_size=7,
       max_size=7), block=st.integers(1, 4), seed=st.integers(0, 2**32 - 1))
def test_vector_contact_properties_and_frames_without_contacts_round_trip(tmp_path_factory, counts, bare, block,
                                                                          seed):
    """Frames with any number of contacts, zero included (with empty properties or none), in blocks of any
    size, particle ids in any order: each frame's contact properties come back as given, values, shapes and
    dtypes; a frame without contacts has each of the file's properties with no rows."""
    from cfntool_plugins.h5md import writer as h5md_writer

    rng = np.random.default_rng(seed)
    ids = rng.permutation(40)[:8] * 3
    frames = [contact_frame(rng, m, ids, properties=bool(m) or not b, step=k)
              for k, (m, b) in enumerate(zip(counts, bare))]
    path = tmp_path_factory.mktemp("props") / "t.h5md"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(h5md_writer, "BLOCK_FRAMES", block)
        write_h5md(frames, path)
    back = list(H5MDTrajectory(path))
    shapes = {n: v.shape[1:] for n, v in contact_frame(rng, 1, ids).contacts.properties.items()}
    for frame, original in zip(back, frames, strict=True):
        if len(original.contacts):
            assert_same_contact_properties(frame.contacts, original.contacts)
        else:
            assert frame.contacts == original.contacts
            expected = {n: (0, *s) for n, s in shapes.items()} if any(counts) else {}
            assert {n: v.shape for n, v in frame.contacts.properties.items()} == expected


def test_file_without_contact_property_elements_reads_as_before(tmp_path):
    """A file of an older cfntool (no contacts_cfntool_* elements) reads: the same contacts, no properties."""
    frames = [contact_frame(np.random.default_rng(k), m, np.arange(6), step=k) for k, m in enumerate([4, 0, 6])]
    path = tmp_path / "old.h5md"
    write_h5md(frames, path)
    with h5py.File(path, "a") as h5:
        for name in [k for k in h5["connectivity"] if k.startswith("contacts_cfntool_")]:
            del h5["connectivity"][name]
        assert sorted(h5["connectivity"]) == ["contacts", "contacts_force_normal", "contacts_force_tangential",
                                              "contacts_state"]
    traj = H5MDTrajectory(path)
    assert "contact_properties" not in traj.metadata
    for frame, original in zip(traj, frames, strict=True):
        assert frame.contacts == original.contacts and frame.contacts.properties == {}


@pytest.mark.parametrize(("change", "message"), [
    (lambda p: p | {"extra": np.zeros(len(p["gap"]))},
     r"frame 1 has contact properties \['code', 'extra', 'gap', 'label', 'normal', 'stress'\]; earlier frames with "
     r"contacts had \['code', 'gap', 'label', 'normal', 'stress'\]"),
    (lambda p: {k: v for k, v in p.items() if k != "gap"}, r"frame 1 has contact properties \['code', 'label', "),
    (lambda p: p | {"normal": p["normal"][:, :2]},
     r"frame 1: contact property 'normal' has shape \(M, 2\) and dtype float64; earlier frames with contacts had "
     r"\(M, 3\)"),
    (lambda p: p | {"gap": p["gap"][:, None]}, r"contact property 'gap' has shape \(M, 1\) and dtype float64; "
                                                r"earlier frames with contacts had \(M,\) and float64"),
    (lambda p: p | {"code": p["code"] + 0.5}, r"contact property 'code' has shape \(M, 2\) and dtype float64; "
                                               r"earlier frames with contacts had \(M, 2\) and int64"),
    (lambda p: p | {"label": np.arange(len(p["gap"]))}, r"contact property 'label' has shape \(M,\) and dtype int64"),
    (lambda p: p | {"gap": p["gap"].astype(object)}, r"contact property 'gap' has dtype object; expected numbers "
                                                      r"or text"),
    (lambda p: p | {"a/b": p["gap"]}, r"contact property 'a/b' has a '/', which cannot be in the name of an H5MD "
                                      r"element"),
])
def test_contact_properties_that_change_between_frames_are_an_error(tmp_path, change, message):
    """Each property is one element holding it in every frame with contacts: a frame that adds or lacks one,
    or changes its shape or its dtype to one the element cannot hold, is an OutputError naming it."""
    rng = np.random.default_rng(1)
    first, second = contact_frame(rng, 4, np.arange(6)), contact_frame(rng, 3, np.arange(6), step=1)
    c = second.contacts
    second = replace(second, contacts=Contacts(c.pairs, c.state, c.normal_force, c.tangential_force,
                                               change(c.properties), dimension=3))
    kept = refused([first, second], tmp_path / "bad.h5md", OutputError,
                   r"bad.h5md: frame 1.*" + message if "frame 1" not in message else message)
    assert len(kept) == 1 and kept[0].contacts == first.contacts


@pytest.mark.parametrize(("change", "error", "message"), [
    ({"properties": {"omega": np.zeros(6)}}, OutputError, r"frame 1 has per-particle properties \['omega'\]; "
                                                          r"earlier frames had \[\]"),
    ({"observables": {"phase": "solid"}}, FrameError, r"observable 'phase' of frame 1 is not numeric"),
])
def test_frame_refused_part_way_leaves_the_earlier_frames(tmp_path, change, error, message):
    """A frame refused after some of its rows were buffered: the error is the refusal, and a resumable
    writer's partial file holds the frames before it."""
    first = contact_frame(np.random.default_rng(0), 4, np.arange(6))
    kept = refused([first, replace(first, step=1, **change)], tmp_path / "bad.h5md", error, message)
    assert len(kept) == 1 and kept[0] == first


def test_a_later_dtype_that_casts_safely_is_stored(tmp_path):
    """int32 values into the int64 element of frame 0, integers into a float one: stored, read as the element's."""
    rng = np.random.default_rng(2)
    first, second = contact_frame(rng, 4, np.arange(6)), contact_frame(rng, 3, np.arange(6), step=1)
    p = second.contacts.properties
    p["code"], p["gap"] = p["code"].astype(np.int32), np.array([1, 2, 3])
    write_h5md([first, second], tmp_path / "t.h5md")
    back = H5MDTrajectory(tmp_path / "t.h5md")[1].contacts.properties
    assert back["code"].dtype == np.int64 and back["code"].tolist() == p["code"].tolist()
    assert back["gap"].dtype == np.float64 and back["gap"].tolist() == [1.0, 2.0, 3.0]


def test_resumed_file_keeps_its_contact_properties(tmp_path):
    """A restarted run appends to its partial file: frames with the file's properties are stored, a frame
    with others is an error (the file's elements say which properties earlier frames had)."""
    rng = np.random.default_rng(4)
    frames = [contact_frame(rng, m, np.arange(6), step=k) for k, m in enumerate([3, 0, 5, 2])]
    path = tmp_path / "run.h5md"
    with pytest.raises(RuntimeError), H5MDWriter(path) as writer:
        writer.write(frames[0])
        writer.write(frames[1])
        raise RuntimeError("killed")
    bare = contact_frame(rng, 2, np.arange(6), properties=False, step=2)
    with pytest.raises(OutputError, match=r"run.h5md: frame 2 has contact properties \[\]; earlier frames with "
                                         r"contacts had \['code', 'gap', 'label', 'normal', 'stress'\]"):
        H5MDWriter(path, resume=True, resume_frames=2).write(bare)
    with H5MDWriter(path, resume=True, resume_frames=2) as writer:
        writer.write(frames[2])
        writer.write(frames[3])
    for frame, original in zip(H5MDTrajectory(path), frames, strict=True):
        if len(original.contacts):
            assert_same_contact_properties(frame.contacts, original.contacts)


def test_contact_property_without_a_row_per_tuple_is_an_error(tmp_path):
    path = tmp_path / "t.h5md"
    write_h5md([contact_frame(np.random.default_rng(0), 4, np.arange(6))], path)
    with h5py.File(path, "a") as h5:
        del h5["connectivity/contacts_cfntool_gap/value"]
        h5["connectivity/contacts_cfntool_gap/value"] = np.zeros((1, 5))
    with pytest.raises(InputError, match=r"t.h5md: frame 0: /connectivity/contacts_cfntool_gap: has shape \(5,\) "
                                         r"in this frame; expected one row per tuple of /connectivity/contacts "
                                         r"\(4, ...\)"):
        H5MDTrajectory(path)[0]


# -- per-particle properties ------------------------------------------------------------------------
def particle_frame(properties: dict, step: int = 0) -> Frame:
    """Four particles in a 2D box with these per-particle properties."""
    return Frame(positions=[[0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [3.5, 0.5]], radii=np.full(4, 0.5),
                 box=Box([5.0, 5.0]), step=step, properties=properties)


FIRST = {"omega": np.array([[1.0, 2.0, 3.0]] * 4), "image": np.arange(4), "tag": np.array(["a", "b", "c", "d"])}


@pytest.mark.parametrize(("change", "message"), [
    ({"omega": np.ones((4, 2))}, r"per-particle property 'omega' has shape \(N, 2\) and dtype float64; earlier "
                                 r"frames had \(N, 3\) and float64"),
    ({"omega": np.ones((4, 3, 1))}, r"'omega' has shape \(N, 3, 1\) and dtype float64; earlier frames had \(N, 3\)"),
    ({"image": np.arange(4) + 0.5}, r"'image' has shape \(N,\) and dtype float64; earlier frames had \(N,\) and "
                                    r"int64"),
    ({"image": np.array(["1", "2", "3", "4"])}, r"'image' has shape \(N,\) and dtype <U1; earlier frames had "
                                                r"\(N,\) and int64"),
    ({"tag": np.arange(4)}, r"'tag' has shape \(N,\) and dtype int64; earlier frames had \(N,\) and <U1"),
    ({"extra": np.zeros(4)}, r"has per-particle properties \['extra', 'image', 'omega', 'tag'\]; earlier frames had "
                             r"\['image', 'omega', 'tag'\] \(an H5MD element holds one property in every frame\)"),
    ({"omega": None}, r"has per-particle properties \['image', 'tag'\]; earlier frames had \['image', 'omega', "),
    ({"image": np.ones(4, complex)}, r"per-particle property 'image' has dtype complex128; expected numbers or text"),
    ({"a/b": np.zeros(4)}, r"per-particle property 'a/b' has a '/', which cannot be in the name of an H5MD element"),
])
def test_per_particle_property_that_changes_between_frames_is_an_error(tmp_path, change, message):
    """Each per-particle property is one element: a frame whose property has another row shape, or a dtype
    the element cannot hold, or that adds or lacks one, is an OutputError naming the file, frame, property
    and what earlier frames had; no file is left under its name (nor any, by write_h5md), and a resumable
    writer's partial file holds the frames before (nothing of the refused one)."""
    properties = {k: v for k, v in (FIRST | change).items() if v is not None}
    first = particle_frame(FIRST)
    kept = refused([first, particle_frame(properties, step=1), particle_frame(FIRST, step=2)], tmp_path / "bad.h5md",
                   OutputError, r"bad.h5md: frame 1\b.*" + message)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.h5md.partial"]
    assert len(kept) == 1 and kept[0] == first
    assert {k: v.tolist() for k, v in kept[0].properties.items()} == {k: v.tolist() for k, v in FIRST.items()}


def test_a_later_per_particle_dtype_that_casts_safely_is_stored(tmp_path):
    """int32 values into the int64 element of frame 0, integers into a float one, longer text: read as the
    element's dtype, with the values given."""
    second = {"omega": np.arange(12, dtype=np.int16).reshape(4, 3), "image": np.arange(4, dtype=np.int32) - 9,
              "tag": np.array(["longer", "", "é", "d"])}
    write_h5md([particle_frame(FIRST), particle_frame(second, step=1)], tmp_path / "t.h5md")
    back = H5MDTrajectory(tmp_path / "t.h5md")[1].properties
    assert back["omega"].dtype == np.float64 and back["omega"].tolist() == second["omega"].tolist()
    assert back["image"].dtype == np.int64 and back["image"].tolist() == [-9, -8, -7, -6]
    assert back["tag"].tolist() == ["longer", "", "é", "d"]


def test_resumed_file_keeps_its_per_particle_properties(tmp_path):
    """A restarted run's next frames are held to the properties of the partial file it appends to."""
    path = tmp_path / "run.h5md"
    with pytest.raises(RuntimeError), H5MDWriter(path) as writer:
        writer.write(particle_frame(FIRST))
        raise RuntimeError("killed")
    with pytest.raises(OutputError, match=r"run.h5md: frame 1: per-particle property 'omega' has shape \(N, 2\)"):
        H5MDWriter(path, resume=True).write(particle_frame(FIRST | {"omega": np.ones((4, 2))}, step=1))
    with H5MDWriter(path, resume=True, resume_frames=1) as writer:
        writer.write(particle_frame(FIRST | {"omega": np.zeros((4, 3))}, step=1))
    back = list(H5MDTrajectory(path))
    assert [f.properties["omega"].tolist() for f in back] == [FIRST["omega"].tolist(), np.zeros((4, 3)).tolist()]


PROPERTY_DTYPES = [np.float64, np.float32, np.int64, np.int16, np.uint8, np.bool_, np.str_]


def property_values(rng: np.random.Generator, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    if dtype is np.str_:
        return np.array([f"s{v}" for v in rng.integers(0, 99, shape).ravel()]).reshape(shape)
    return (rng.normal(size=shape) * 20).astype(dtype)


@settings(max_examples=30, deadline=None)
@given(shapes=st.lists(st.lists(st.integers(1, 3), max_size=2), min_size=2, max_size=2),
       dtypes=st.lists(st.sampled_from(range(len(PROPERTY_DTYPES))), min_size=2, max_size=2),
       kind=st.sampled_from(["particle", "contact"]), seed=st.integers(0, 2**32 - 1))
def test_property_shapes_and_dtypes_across_frames(tmp_path_factory, shapes, dtypes, kind, seed):
    """A property in two frames with any row shapes and dtypes: the file is written exactly when the shapes are
    equal and the second dtype is text like the first or a number numpy casts safely to it, and reads back
    the values given; otherwise it is an OutputError for frame 1 and no file under the name."""
    rng = np.random.default_rng(seed)
    values = [property_values(rng, (4 if kind == "particle" else 3, *shape), PROPERTY_DTYPES[d])
              for shape, d in zip(shapes, dtypes)]
    first, second = (np.dtype(PROPERTY_DTYPES[d]) for d in dtypes)
    text = first.kind == "U"
    ok = shapes[0] == shapes[1] and (second.kind == "U" if text else second.kind != "U" and
                                     np.can_cast(second, first))

    def frame(value: np.ndarray, step: int) -> Frame:
        if kind == "particle":
            return particle_frame({"p": value}, step)
        contacts = Contacts([[0, 1], [1, 2], [2, 3]], [1, 2, 3], np.ones(3), np.zeros((3, 2)), {"p": value})
        return replace(particle_frame({}, step), contacts=contacts)

    path = tmp_path_factory.mktemp("sig") / "t.h5md"
    frames = [frame(values[0], 0), frame(values[1], 1)]
    if not ok:
        with pytest.raises(OutputError, match=rf"t.h5md: frame 1: {'per-particle' if kind == 'particle' else 'contact'}"
                                              r" property 'p' has shape"):
            write_h5md(frames, path)
        assert list(path.parent.iterdir()) == []
        return
    write_h5md(frames, path)
    for back, value in zip(H5MDTrajectory(path), values, strict=True):
        read = (back.properties if kind == "particle" else back.contacts.properties)["p"]
        assert read.dtype.kind == "U" if text else read.dtype == first
        assert read.tolist() == value.tolist()


def test_converting_a_file_whose_property_changes_leaves_nothing(tmp_path):
    """On the command line: an Extended XYZ file whose per-particle property has 3 components, then 2, is
    refused with one error line, and convert leaves no output file, partial or not."""
    header = 'Lattice="10 0 0 0 10 0 0 0 10" Properties=species:S:1:pos:R:3:radius:R:1:q:R:{} pbc="T T T"'
    source = tmp_path / "q.xyz"
    source.write_text(f"1\n{header.format(3)}\nA 1 1 1 0.5 1 2 3\n1\n{header.format(2)}\nA 1 1 1 0.5 1 2\n")
    result = CliRunner().invoke(cli, ["convert", str(source), str(tmp_path / "out.h5md")])
    assert result.exit_code == 1
    assert "out.h5md: frame 1: per-particle property 'q' has shape (N, 2)" in result.output
    assert [p.name for p in tmp_path.iterdir()] == ["q.xyz"]
