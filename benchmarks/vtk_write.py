"""Cost of writing ParaView series: temporal VTKHDF against the .pvd collection, end to end.

Cases: 500 particles x 3000 frames and 20 000 particles x 50 frames (2D, Lees-Edwards box).
Frames are built in memory before the clock starts: jittered square lattices of discs
(radius 1, spacing 2, jitter 0.05), contacts within 3 % of touching (about 2.6 per particle,
some across the sheared face), random forces with a third of them at the Coulomb limit. At
most 50 distinct frames are generated; longer series cycle through them with increasing
strain (consecutive frames always differ, so nothing is stored once that would not be).

Timed per case and format: building the scenes (wrapping, half-segments, per-layer
coordination, mobilisation) plus writing the file(s), for the default layers
nonsliding,sliding,frictional; "geometry only" times the scenes alone. VTKHDF is the best of
``--repeat`` runs, PVD (pyvista, zlib-compressed XML, one file per block and frame) one run.
Prints a table and writes docs/performance_vtk.md.

    .venv/bin/python benchmarks/vtk_write.py [--repeat 3] [--cases small,large]
"""

from __future__ import annotations

import argparse
import datetime
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from cfntool import Box, Frame
from cfntool.atomic import write_text
from cfntool.contacts import find_contacts
from cfntool.output.pvd import write_pvd
from cfntool.output.scene import SceneBuilder
from cfntool.output.vtkhdf import write_vtkhdf
from cfntool.synthetic import random_contact_forces

CASES = {"small": (500, 3000), "large": (20_000, 50)}
DISTINCT = 50
LAYERS = ("nonsliding", "sliding", "frictional")
STRAIN_STEP = 0.01


def lattice_frames(n: int, count: int, seed: int = 0) -> list[Frame]:
    """``count`` distinct jittered-lattice frames of ``n`` discs (see the module docstring)."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    length = 2.0 * side
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)[:n]
    radii = np.ones(n)
    frames = []
    for k in range(count):
        box = Box.lees_edwards([length, length], (k * STRAIN_STEP * length) % length)
        positions = 2.0 * grid + 1.0 + rng.normal(0.0, 0.05, (n, 2))
        positions[:, 0] += k * STRAIN_STEP * positions[:, 1]  # affine shear
        pairs = find_contacts(positions, radii, box, 0.03)
        contacts = random_contact_forces(positions, box, pairs, 1.0, 0.33, rng)
        frames.append(Frame(positions, radii, box, contacts=contacts, step=k, time=float(k),
                            strain=k * STRAIN_STEP))
    return frames


def series(base: list[Frame], total: int) -> list[Frame]:
    """``total`` frames cycling through ``base`` with increasing strain and time."""
    out = []
    for k in range(total):
        f = base[k % len(base)]
        out.append(Frame(f.positions, f.radii, f.box, ids=f.ids, types=f.types, contacts=f.contacts,
                         step=k, time=float(k), strain=k * STRAIN_STEP))
    return out


def scenes(frames: list[Frame]) -> Iterator[tuple[dict, object]]:
    builder = SceneBuilder(LAYERS, mu=1.0)
    for k, frame in enumerate(frames):
        scene = builder.build(frame, k)
        yield scene.blocks(), scene.stamp


def timed(run: Callable[[Path], None], repeat: int) -> tuple[float, int]:
    """Best wall time of ``run(directory)`` over ``repeat`` fresh directories, and the bytes written."""
    best, size = float("inf"), 0
    for _ in range(repeat):
        work = Path(tempfile.mkdtemp(prefix="vtkbench-"))
        try:
            start = time.perf_counter()
            run(work)
            best = min(best, time.perf_counter() - start)
            size = sum(p.stat().st_size for p in work.rglob("*") if p.is_file())
        finally:
            shutil.rmtree(work)
    return best, size


def measure(frames: list[Frame], repeat: int) -> tuple[float, float, int, float, int]:
    """(geometry s, VTKHDF s, VTKHDF bytes, PVD s, PVD bytes) for one series."""

    def geometry(_: Path) -> None:
        for _blocks in scenes(frames):
            pass

    t_geo, _ = timed(geometry, repeat)
    t_h5, size_h5 = timed(lambda d: write_vtkhdf(d / "run.vtkhdf", scenes(frames)), repeat)
    t_pvd, size_pvd = timed(lambda d: write_pvd(d / "run.pvd", scenes(frames)), 1)
    return t_geo, t_h5, size_h5, t_pvd, size_pvd


def machine() -> str:
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        model = next(line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("Model name"))
    except (OSError, StopIteration):
        model = platform.processor() or "unknown CPU"
    return f"{model}, 2-core shared VM, Python {platform.python_version()}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="VTKHDF runs per case (best is kept)")
    parser.add_argument("--cases", default="small,large", help="small (500 x 3000), large (20000 x 50), or both")
    parser.add_argument("--out", default="docs/performance_vtk.md", help="markdown fragment to write")
    args = parser.parse_args(argv)
    rows = []
    for case in args.cases.split(","):
        n, count = CASES[case]
        frames = series(lattice_frames(n, min(count, DISTINCT)), count)
        contacts = np.mean([len(f.contacts) for f in frames[:DISTINCT]])
        print(f"{n} particles x {count} frames ({contacts:.0f} contacts per frame) ...", flush=True)
        rows.append((n, count, *measure(frames, args.repeat)))
    header = ("| particles x frames | geometry only (s) | VTKHDF (s) | VTKHDF size (MB) | PVD (s) | PVD size (MB) "
              "| PVD / VTKHDF time |")
    lines = [header, "|---|---|---|---|---|---|---|"]
    for n, count, t_geo, t_h5, size_h5, t_pvd, size_pvd in rows:
        lines.append(f"| {n} x {count} | {t_geo:.2f} | {t_h5:.2f} | {size_h5 / 1e6:.0f} | {t_pvd:.1f} | "
                     f"{size_pvd / 1e6:.0f} | {t_pvd / t_h5:.1f} |")
    table = "\n".join(lines)
    print(table)
    command = "python benchmarks/vtk_write.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = f"""# Writing ParaView series: VTKHDF and PVD

Machine: {machine()}. Date: {datetime.date.today().isoformat()}.
Command: `{command.strip()}`

Frames: jittered square lattices of discs in a Lees-Edwards box, contacts within 3 % of
touching, random forces (a third at the Coulomb limit), built in memory before timing
(series longer than {DISTINCT} frames cycle through {DISTINCT} distinct ones with increasing strain).
Timed end to end from frames to files: scenes (drawn cell, half-segments, coordination per layer for
{",".join(LAYERS)}, mobilisation) plus writing. VTKHDF: cfntool's h5py writer, uncompressed, best of
{args.repeat}; PVD: pyvista .vtp/.vtu per block and frame (zlib), one run. Goal: <= 2 s for
20 000 x 50 as VTKHDF. The VM is shared with other jobs: absolute times vary by up to 2x between
runs (the ratio in the last column is measured in the same run).

{table}
"""
    write_text(args.out, text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
