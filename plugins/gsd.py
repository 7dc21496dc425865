"""Built-in plugin ``gsd``: HOOMD-blue GSD files, read and written (contacts as bonds, for OVITO).

Box convention. HOOMD boxes are centred on 0 and their tilt factors are dimensionless: the
lattice vectors are a1 = (Lx, 0, 0), a2 = (xy Ly, Ly, 0), a3 = (xz Lz, yz Lz, Lz). cfntool (and
LAMMPS) tilts are lengths, so tilt = (xy Ly, xz Lz, yz Lz), and the box corner is
-(a1 + a2 + a3) / 2. The writer wraps positions into the HOOMD box, records the removed
lattice shifts in ``particles/image`` and the cfntool box origin in ``log/cfntool/origin``, so
that reading gives back the original (unwrapped) positions; files from elsewhere are read with
the corner as origin.

Contacts are bonds of types ``frictionless``, ``nonsliding``, ``sliding`` (the contact state),
or of the one type ``contact`` when their states are unknown (contacts from geometry...);
forces, when known, are ``log/bonds/force_normal`` (M,) and ``log/bonds/force_tangential`` (M, d).
Bonds of other types are not contacts (the frame then has none). Per-particle and per-contact
properties and the observables are typed arrays in ``log/`` chunks (:mod:`._gsdlog`). The HOOMD
schema stores positions, velocities and diameters in single precision: a round trip keeps them to
float32 accuracy, and everything else (ids, types, contacts, forces, properties, observables, box,
step, time, strain) exactly.

``gsd`` is imported inside the functions that need it (plugins must import fast).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from cfntool import Box, Contacts, ContactState, Frame, FrameError, ReaderSpec, Trajectory, WriterSpec, hookimpl
from cfntool.atomic import atomic_path

from ._gsdlog import LogNames, add_to_first_frame, frame_log, read_fields, write_fields

BOND_TYPES = ["frictionless", "nonsliding", "sliding"]
#: the one bond type of contacts whose states are unknown
UNKNOWN_BOND = "contact"
_STATE_OF = {name: int(state) for name, state in zip(BOND_TYPES, ContactState)}


def lattice3(box: Box) -> np.ndarray:
    """The box's lattice vectors as the columns of a 3 x 3 matrix (a 2D box gets Lz = 1)."""
    h = np.eye(3)
    h[: box.dimension, : box.dimension] = box.matrix
    return h


def hoomd_box(box: Box) -> tuple[list[float], np.ndarray]:
    """The HOOMD box [Lx, Ly, Lz, xy, xz, yz] of a cfntool Box and its centre in cfntool coordinates."""
    h = lattice3(box)
    centre = np.zeros(3)
    centre[: box.dimension] = box.origin
    centre += h.sum(axis=1) / 2
    lx, ly, lz = np.diag(h)
    return [float(lx), float(ly), float(lz), h[0, 1] / ly, h[0, 2] / lz, h[1, 2] / lz], centre


def read_box(hbox: Any, dimensions: int, log: Mapping[str, Any], where: str) -> tuple[Box, np.ndarray, np.ndarray]:
    """The cfntool Box of a GSD frame, its 3x3 lattice and the HOOMD box centre in cfntool coordinates.

    The HOOMD box is single precision; the writer's exact copy (``log/cfntool/box``: Lx, Ly, Lz
    and the tilts as lengths) is used when it agrees with it to float32 accuracy.
    """
    lx, ly, lz, xy, xz, yz = (float(v) for v in hbox)
    origin = log.get("cfntool/origin")
    origin = None if origin is None else np.asarray(origin, dtype=np.float64).ravel()[:dimensions]
    periodic = np.asarray(log.get("cfntool/periodic", [1, 1, 1])).astype(bool)[:dimensions]
    box = Box.from_hoomd([lx, ly, lz, xy, xz, yz], dimensions, origin, periodic, source=where)
    exact = log.get("cfntool/box")
    if exact is not None:
        exact = np.asarray(exact, dtype=np.float64).ravel()
        values = [lx, ly, lz, xy * ly, xz * lz, yz * lz]
        if exact.size == 6 and np.allclose(exact, values, rtol=1e-6, atol=1e-6 * max(lx, ly, lz)):
            lengths, tilt = (exact[:2], exact[3:4]) if dimensions == 2 else (exact[:3], exact[3:])
            box = Box(lengths, box.origin, periodic, tilt, source=where)
    h = lattice3(box)
    corner = np.zeros(3)
    corner[:dimensions] = box.origin
    return box, h, corner + h.sum(axis=1) / 2


# -- reading ----------------------------------------------------------------------------------
class GSDTrajectory(Trajectory):
    """A GSD (HOOMD schema) file; opened lazily (again after unpickling)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = str(path)
        self._file: Any = None
        self._pid = -1
        f = self._handle()
        self._n = len(f)
        if self._n == 0:
            raise FrameError(f"{self.path}: no frame")
        first = f[0]
        log = first.log
        self.metadata = {"format": "gsd", "dimension": int(first.configuration.dimensions)}
        if "cfntool/mu" in log:
            self.metadata["mu"] = float(np.asarray(log["cfntool/mu"]).ravel()[0])

    def _handle(self) -> Any:
        import gsd.hoomd

        if self._file is None or self._pid != os.getpid():
            try:
                self._file = gsd.hoomd.open(self.path, "r")
            except Exception as exc:  # noqa: BLE001 - gsd raises several types for a bad file
                raise FrameError(f"{self.path}: not a readable GSD file: {exc}") from None
            self._pid = os.getpid()
        return self._file

    def __len__(self) -> int:
        return self._n

    def _read(self, index: int) -> Frame:
        snap = self._handle()[index]
        where = f"{self.path} (frame {index})"
        d = int(snap.configuration.dimensions)
        log, fields = frame_log(snap.log, where)
        box, h, centre = read_box(snap.configuration.box, d, log, where)
        pos = np.asarray(snap.particles.position, dtype=np.float64)
        image = np.asarray(snap.particles.image, dtype=np.float64)
        pos = pos + image @ h.T + centre
        n = pos.shape[0]
        diameter = np.asarray(snap.particles.diameter, dtype=np.float64)
        radii = np.asarray(log["particles/cfntool_radius"], dtype=np.float64) if "particles/cfntool_radius" in log \
            else diameter / 2
        names = list(snap.particles.types)
        typeid = np.asarray(snap.particles.typeid, dtype=np.int64)
        if names and all(t.lstrip("-").isdigit() for t in names):
            types = np.array([int(t) for t in names], dtype=np.int32)[typeid] if n else np.zeros(0, np.int32)
        else:
            types = typeid.astype(np.int32)
        ids = np.asarray(log["particles/cfntool_id"], dtype=np.int64) if "particles/cfntool_id" in log else None
        vel = np.asarray(snap.particles.velocity, dtype=np.float64)[:, :d]
        forces = np.asarray(log["particles/cfntool_force"], dtype=np.float64) if "particles/cfntool_force" in log \
            else None
        observables = read_fields(log, fields, "observables", None, where)
        if observables is None:  # no description (older cfntool): the scalars
            observables = {k[len("cfntool/obs/"):]: float(np.asarray(v).ravel()[0]) for k, v in log.items()
                           if k.startswith("cfntool/obs/")}

        def number(key: str) -> float:
            return float(np.asarray(log[key]).ravel()[0]) if key in log else float("nan")

        return Frame(positions=pos[:, :d], radii=radii, box=box, ids=ids, types=types,
                     velocities=vel if np.any(vel) else None, forces=forces,
                     contacts=self._contacts(snap, log, fields, d, where), time=number("cfntool/time"),
                     step=int(snap.configuration.step), strain=number("cfntool/strain"), observables=observables,
                     properties=read_fields(log, fields, "particles", n, where) or {}, source=where)

    @staticmethod
    def _contacts(snap: Any, log: Mapping[str, Any], fields: dict[str, Any] | None, d: int,
                  where: str) -> Contacts | None:
        if fields is not None and fields["contacts"] is None:  # bonds of earlier frames that gsd repeats
            return None
        bonds = snap.bonds
        names = [t.lower() for t in bonds.types]
        known = names != [UNKNOWN_BOND]
        if not names or (known and any(t not in _STATE_OF for t in names)):
            return None
        group = np.asarray(bonds.group, dtype=np.int64).reshape(-1, 2)
        pairs = np.sort(group, axis=1)  # in the bonds' order, which is the written contacts'
        state = None
        if known:
            codes = np.array([_STATE_OF[t] for t in names], dtype=np.int8)
            state = codes[np.asarray(bonds.typeid, dtype=np.int64)] if group.shape[0] else np.zeros(0, np.int8)
        why = f"bonds of type {UNKNOWN_BOND!r} have no friction states"
        properties = read_fields(log, fields, "contacts", len(group), where) or {}
        fn = log.get("bonds/force_normal")
        ft = log.get("bonds/force_tangential")
        if fn is None:
            return Contacts(pairs, state, properties=properties, dimension=d, source=where, why_unknown=why)
        fn = np.array(fn, dtype=np.float64).reshape(-1)
        ft = np.zeros((fn.size, d)) if ft is None or not fn.size else np.array(ft, np.float64).reshape(fn.size, -1)
        ft[group[:, 0] > group[:, 1]] *= -1.0  # stored on the bond's first particle
        return Contacts(pairs, state, fn, ft, properties, dimension=d, source=where, why_unknown=why)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_file"] = None
        state["_pid"] = -1
        return state


def sniff_gsd(path: str) -> bool:
    """GSD files start with the magic number 0x65DF65DF65DF65DF."""
    try:
        with open(path, "rb") as f:
            return f.read(8) == bytes.fromhex("df65df65df65df65")
    except OSError:
        return False


def open_gsd(path: str, **_: Any) -> GSDTrajectory:
    return GSDTrajectory(path)


# -- writing ----------------------------------------------------------------------------------
def _snapshot(frame: Frame, metadata: Mapping[str, Any], where: str) -> Any:
    """The GSD frame of ``frame``; ``where`` (file, frame) starts the OutputError of an array GSD cannot hold."""
    import gsd.hoomd

    d = frame.dimension
    hbox, centre = hoomd_box(frame.box)
    h = lattice3(frame.box)
    pos = np.zeros((frame.n, 3))
    pos[:, :d] = frame.positions
    rel = pos - centre
    frac = np.linalg.solve(h, rel.T).T
    image = np.floor(frac + 0.5)
    image[:, [axis for axis in range(3) if axis >= d or not frame.box.periodic[axis]]] = 0.0
    wrapped = rel - image @ h.T
    snap = gsd.hoomd.Frame()
    snap.configuration.step = max(int(frame.step), 0)
    snap.configuration.dimensions = d
    snap.configuration.box = hbox
    snap.particles.N = frame.n
    snap.particles.position = wrapped.astype(np.float32)
    snap.particles.image = image.astype(np.int32)
    snap.particles.diameter = (2.0 * frame.radii).astype(np.float32)
    types, typeid = np.unique(frame.types, return_inverse=True)
    snap.particles.types = [str(int(t)) for t in types] or ["0"]
    snap.particles.typeid = typeid.astype(np.uint32)
    vel = np.zeros((frame.n, 3))  # zeros when there are none (gsd's readers would give frame 0's)
    if frame.velocities is not None:
        vel[:, :d] = frame.velocities
    snap.particles.velocity = vel.astype(np.float32)
    log: dict[str, Any] = {
        "particles/cfntool_id": frame.ids.astype(np.int64),
        "particles/cfntool_radius": frame.radii.astype(np.float64),
        "cfntool/origin": np.asarray(frame.box.origin, dtype=np.float64),
        "cfntool/box": np.array([*np.diag(h), h[0, 1], h[0, 2], h[1, 2]]),
        "cfntool/periodic": np.asarray(frame.box.periodic, dtype=np.uint8),
        "cfntool/time": np.array([frame.time]),
        "cfntool/strain": np.array([frame.strain]),
    }
    if frame.forces is not None:
        log["particles/cfntool_force"] = frame.forces.astype(np.float64)
    mu = metadata.get("mu")
    if isinstance(mu, (int, float)) and np.isfinite(mu):
        log["cfntool/mu"] = np.array([float(mu)])
    c = frame.contacts
    if c is not None:
        snap.bonds.N = len(c)
        snap.bonds.types = list(BOND_TYPES) if c.states_known else [UNKNOWN_BOND]
        snap.bonds.typeid = (c.state.astype(np.int64) - 1 if c.states_known else np.zeros(len(c))).astype(np.uint32)
        snap.bonds.group = c.pairs.astype(np.uint32).reshape(-1, 2)
        if c.has_forces:
            log["bonds/force_normal"] = c.normal_force.astype(np.float64)
            log["bonds/force_tangential"] = c.tangential_force.astype(np.float64)
    write_fields(log, {"particles": frame.properties, "contacts": None if c is None else c.properties,
                       "observables": frame.observables}, where)
    snap.log = log
    return snap


def write_gsd(frames: Iterable[Frame], path: str | os.PathLike, metadata: Mapping[str, Any] | None = None,
              **_: Any) -> None:
    """Write frames (streamed, one in memory) to a GSD file atomically (temp file, then rename). Every
    frame gets every log name (:class:`._gsdlog.LogNames`): names first met after frame 0 are added to
    it at the end, by a second pass over the file."""
    import gsd.hoomd

    names = LogNames()
    with atomic_path(path) as tmp:
        with gsd.hoomd.open(tmp, "w") as f:
            for k, frame in enumerate(frames):
                snap = _snapshot(frame, metadata or {}, f"{path}: frame {k}")
                names.complete(snap.log)
                f.append(snap)
        if names.late():
            add_to_first_frame(tmp, names.late())


@hookimpl
def cfntool_register_readers(registry) -> None:
    registry.add_reader(ReaderSpec(name="gsd", open=open_gsd, patterns=("*.gsd",), sniff=sniff_gsd,
                                   description="HOOMD-blue GSD (particles, box, contacts as bonds)"))


@hookimpl
def cfntool_register_writers(registry) -> None:
    registry.add_writer(WriterSpec(name="gsd", write=write_gsd, patterns=("*.gsd",),
                                   description="HOOMD-blue GSD: contacts as bonds typed by state (for OVITO)"))
