"""H5MD: round trips (0 contacts, varying counts, tilts appearing later) and clear errors."""

import h5py
import numpy as np
import pytest

from cfntool import Box, Contacts, Frame, FrameError, InputError
from cfntool.synthetic import sheared_trajectory
from cfntool_plugins.h5md import H5MDTrajectory, H5MDWriter, sniff_h5md, write_h5md


def make_frames(counts, dim=2, tilt_from=1):
    rng = np.random.default_rng(0)
    frames = []
    for k, m in enumerate(counts):
        n = 12
        pairs = np.array(sorted({(i, j) for i in range(n) for j in range(i + 1, n)}))[rng.permutation(66)[:m]]
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if m else np.zeros((0, 2), int)
        contacts = Contacts(pairs, rng.integers(1, 4, m), rng.random(m), rng.normal(size=(m, dim)), dimension=dim)
        tilt = ([0.7 * k] if dim == 2 else [0.7 * k, 0.1, 0.2]) if k >= tilt_from else None
        box = Box([10.0] * dim, origin=[-5.0] * dim, tilt=tilt)
        frames.append(Frame(
            positions=box.wrap(rng.random((n, dim)) * 10)[0], radii=rng.choice([1.0, 1.4], n), box=box,
            ids=np.arange(100, 100 + n), types=rng.integers(0, 2, n), velocities=rng.normal(size=(n, dim)),
            contacts=contacts, step=10 * k, time=0.5 * k, strain=0.01 * k,
            observables={"viscosity": 20.0 + k, "stress": np.eye(dim) * k, "contact_count": np.array([1, 2, 3])},
            properties={"omega": rng.normal(size=n)},
        ))
    return frames


@pytest.mark.parametrize("dim", [2, 3])
def test_round_trip_varying_contacts(tmp_path, dim):
    frames = make_frames([3, 0, 9, 1, 0], dim=dim)
    path = tmp_path / "t.h5md"
    write_h5md(frames, path, {"mu": 1.0, "phi": 0.76, "units": {"length": "a"}})
    traj = H5MDTrajectory(path)
    assert len(traj) == 5
    assert traj.metadata["mu"] == 1.0 and traj.metadata["units"] == {"length": "a"}
    for a, b in zip(frames, traj):
        assert a == b
        assert b.observables["viscosity"] == a.observables["viscosity"]
        assert np.array_equal(b.observables["stress"], a.observables["stress"])
        assert np.array_equal(b.properties["omega"], a.properties["omega"])
    assert traj[2].contacts == frames[2].contacts and len(traj[1].contacts) == 0


def test_layout_follows_h5md(tmp_path):
    path = tmp_path / "t.h5md"
    write_h5md(make_frames([2, 3]), path, {"mu": 0.5})
    with h5py.File(path) as h5:
        assert list(h5["h5md"].attrs["version"]) == [1, 1]
        assert "name" in h5["h5md/author"].attrs and h5["h5md/creator"].attrs["name"] == "cfntool"
        box = h5["particles/all/box"]
        assert box.attrs["dimension"] == 2 and [b.decode() if isinstance(b, bytes) else b
                                                for b in box.attrs["boundary"]] == ["periodic", "periodic"]
        assert box["edges/value"].shape == (2, 2, 2)  # converted to matrices when frame 1 became tilted
        assert np.allclose(box["edges/value"][1], [[10, 0], [0.7, 10]])  # rows are edge vectors
        contacts = h5["connectivity/contacts/value"]
        assert contacts.shape == (2, 3, 2) and contacts[0, 2].tolist() == [-1, -1]
        assert contacts.compression == "gzip" and contacts.chunks is not None
        for name in ("contacts_force_normal", "contacts_force_tangential", "contacts_state"):
            assert h5[f"connectivity/{name}/value"].shape[:2] == (2, 3)
        for name in ("strain", "viscosity", "stress", "contact_count"):
            assert f"observables/{name}/value" in h5
        assert h5["parameters/mu"][()] == 0.5


@pytest.mark.parametrize("block, tilt_from", [(256, 1), (2, 3), (1, 2)])
def test_tilt_after_untilted_frames_converts_buffered_and_flushed_edges(tmp_path, monkeypatch, block, tilt_from):
    """A box that becomes tilted after untilted frames (a sheared run's first frame has no offset yet) turns the
    edge vectors into matrices, whether the untilted frames are still buffered or already in the file."""
    from cfntool_plugins.h5md import writer as h5md_writer

    monkeypatch.setattr(h5md_writer, "BLOCK_FRAMES", block)
    frames = make_frames([1, 2, 3, 4, 5], tilt_from=tilt_from)
    path = tmp_path / "t.h5md"
    write_h5md(frames, path)
    for a, b in zip(frames, H5MDTrajectory(path), strict=True):
        assert a == b and np.array_equal(a.box.matrix, b.box.matrix)
    with h5py.File(path) as h5:
        assert h5["particles/all/box/edges/value"].shape == (5, 2, 2)


def test_writer_is_atomic_and_resumable(tmp_path):
    path = tmp_path / "run.h5md"
    frames = make_frames([1, 2, 3, 4])
    with pytest.raises(RuntimeError):
        with H5MDWriter(path) as w:
            w.write(frames[0])
            w.write(frames[1])
            raise RuntimeError("killed")
    assert not path.exists() and (tmp_path / "run.h5md.partial").exists()
    with H5MDWriter(path, resume=True, resume_frames=1) as w:
        assert w.n_frames == 1
        for f in frames[1:]:
            w.write(f)
    traj = H5MDTrajectory(path)
    assert len(traj) == 4 and all(a == b for a, b in zip(frames, traj))
    assert not (tmp_path / "run.h5md.partial").exists()


def test_synthetic_trajectory_round_trip_and_pickle(tmp_path):
    import pickle

    synthetic = sheared_trajectory(n=60, phi=0.75, frames=3)
    path = tmp_path / "s.h5md"
    write_h5md(iter(synthetic), path)
    traj = pickle.loads(pickle.dumps(H5MDTrajectory(path)))
    assert [f == g for f, g in zip(synthetic, traj)] == [True] * 3
    assert sniff_h5md(str(path)) and not sniff_h5md(str(tmp_path / "missing.h5md"))


def test_particle_count_change_is_an_error(tmp_path):
    frames = make_frames([1])
    small = Frame(frames[0].positions[:5], frames[0].radii[:5], frames[0].box)
    with pytest.raises(FrameError, match="frame 1 has 5 particles; earlier frames have 12"):
        write_h5md([frames[0], small], tmp_path / "x.h5md")


def test_missing_groups_are_named(tmp_path):
    path = tmp_path / "bad.h5md"
    write_h5md(make_frames([1]), path)
    with h5py.File(path, "a") as h5:
        del h5["particles/all/radius"]
    with pytest.raises(InputError, match=r"bad.h5md: frame 0: radius: no /particles/all/radius \(or diameter\) "
                                         r"in the file; give the radii with --radius R"):
        H5MDTrajectory(path)[0]
    assert H5MDTrajectory(path, radius=0.7)[0].radii.tolist() == [0.7] * 12
    with h5py.File(path, "a") as h5:
        del h5["particles/all/box/edges"]
    with pytest.raises(InputError, match=r"bad.h5md: frame 0: missing H5MD item /particles/all/box/edges \(a "
                                         r"periodic box needs its edges\)"):
        H5MDTrajectory(path, radius=0.7)[0]
    with h5py.File(path, "a") as h5:
        del h5["h5md"]
    with pytest.raises(InputError, match="not an H5MD file"):
        H5MDTrajectory(path)


def test_truncated_and_foreign_files(tmp_path):
    path = tmp_path / "t.h5md"
    write_h5md(make_frames([2, 2, 2]), path)
    data = path.read_bytes()
    cut = tmp_path / "cut.h5md"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="cut.h5md"):
        traj = H5MDTrajectory(cut)
        [f for f in traj]
    text = tmp_path / "text.h5md"
    text.write_text("ITEM: TIMESTEP\n")
    with pytest.raises(InputError, match="not an HDF5 file"):
        H5MDTrajectory(text)


def test_nan_positions_are_reported_with_frame(tmp_path):
    path = tmp_path / "t.h5md"
    write_h5md(make_frames([1, 1]), path)
    with h5py.File(path, "a") as h5:
        h5["particles/all/position/value"][1, 3, 0] = np.nan
    with pytest.raises(FrameError, match=r"t.h5md, frame 1: field 'positions' has 1 non-finite value.*row 3"):
        H5MDTrajectory(path)[1]
