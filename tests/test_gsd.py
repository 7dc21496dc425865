"""GSD plugin: HOOMD box convention, contacts as bonds, atomic writer, round trips."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from cfntool import Box, Contacts, ContactState, Frame, MemoryTrajectory
from cfntool_plugins.gsd import GSDTrajectory, open_gsd, sniff_gsd, write_gsd
from cfntool_plugins.lammps import open_lammps

FIX = Path(__file__).parent / "fixtures" / "lammps"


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
