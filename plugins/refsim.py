"""Plugin ``refsim``: the bundled LF-DEM re-implementation (package ``reference_sim``) as a cfntool source.

- ``cfntool simulate``: run a simulation into H5MD, with a progress bar, checkpoints and resume.
- Simulator ``refsim`` (the registry's, for the sweep, the demo and :func:`cfntool.simulate`):
  the same run from keyword parameters, a jam kept as a result.
- Reader ``refsim`` for ``sim:phi=0.76,stress=10,strain=2`` specs: the run is made on first use
  into the cache directory ``sim/`` (:mod:`cfntool.cache`, keyed by the parameters) and then
  read as H5MD.

Units are LF-DEM's (lengths a, forces F0, time 6 pi eta0 a^2 / F0, stress eta0 gdot0); they are
recorded in the H5MD ``/parameters``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_type_hints

import click
import numpy as np

from cfntool import Box, Contacts, Frame, InputError, ReaderSpec, SimulatorSpec, UsageError, hookimpl
from cfntool.atomic import partial_path
from cfntool.cache import cache_dir as user_cache_dir
from cfntool.cliutil import StrainBar, collector_paused, parse_assignments

UNITS = {
    "length": "a (small-particle radius)",
    "force": "F0 (repulsion at contact)",
    "time": "t0 = 6 pi eta0 a^2 / F0",
    "stress": "eta0 gdot0 = F0 / (6 pi a^2)",
    "shear_rate": "1/t0",
    "viscosity": "eta0",
}


#: radius of the large discs of a random configuration (the small ones have radius 1)
RATIO = 1.4
#: reference_sim.Params fields the spec itself sets (not through overrides / --set)
SPEC_SET = frozenset({"control", "target", "phi"})


def _check_box(sides: tuple[float, ...], max_radius: float, params: Any, what: str) -> None:
    """UsageError when the box is too small for the interaction range (minimum images)."""
    shortest = params.min_box_side(max_radius)
    if min(sides) <= shortest:
        box = " x ".join(f"{side:.3g}" for side in sides)
        raise UsageError(f"{what} give a box of {box}, but {'both' if len(sides) == 2 else 'all'} sides must exceed "
                         f"{shortest:.3g} (twice the interaction range plus skin); use more particles (--n)")


def _positive(value: Any) -> bool:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return False
    return math.isfinite(number) and number > 0


@dataclass(frozen=True)
class SimSpec:
    """One reference simulation: configuration, control, length of the run and parameter overrides.

    ``stress`` (stress control, eta0 gdot0) or ``rate`` (rate control, 1/t0), exactly one. ``config``
    is an LF-DEM configuration file; otherwise a random configuration of ``n`` discs (``dim`` 2, the
    default) or spheres (``dim`` 3) at ``phi`` with ``seed``; a configuration file sets its own dimension.
    ``overrides`` are extra reference_sim.Params fields (e.g. repulsive_length).
    """

    phi: float | None = 0.76
    stress: float | None = None
    rate: float | None = None
    n: int = 500
    strain: float = 1.0
    output_strain: float = 0.01
    seed: int = 1
    preset: str = "paper"
    config: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    dim: int | None = None

    def __post_init__(self) -> None:
        """Validate everything that can be checked without building anything (UsageError)."""
        from reference_sim.config import PHI_MAX, bidisperse_counts
        from reference_sim.config_3d import PHI_MAX_3D, bidisperse_counts_3d

        if self.dim not in (None, 2, 3):
            raise UsageError(f"--dim must be 2 or 3, got {self.dim!r}")
        if self.config is not None and self.dim is not None and self.dim != self.dimension:
            raise UsageError(f"--dim {self.dim} disagrees with the {self.dimension}D configuration {self.config}")
        if (self.stress is None) == (self.rate is None):
            raise UsageError("give exactly one of stress (--stress, stress control) or rate (--rate, rate control)")
        for name, value, unit in (("stress", self.stress, "eta0 gdot0"), ("rate", self.rate, "1/t0")):
            if value is not None and not _positive(value):
                raise UsageError(
                    f"--{name} must be a number > 0 [{unit}], got {value!r}: the simulator shears with the flow "
                    "along +x and the gradient along +y; shearing the other way is the mirror image (x -> -x) of "
                    "the run with the positive value"
                )
        if self.config is None:
            if self.phi is None:
                raise UsageError("give --phi (a random configuration) or --config (an LF-DEM configuration file)")
            phi_max = PHI_MAX if self.dimension == 2 else PHI_MAX_3D
            if not 0 < self.phi < phi_max:
                raise UsageError(f"--phi must lie in (0, {phi_max}) (random packings jam near {phi_max} in "
                                 f"{self.dimension}D), got {self.phi}")
            if self.n < 2:
                raise UsageError(f"--n must be >= 2 discs, got {self.n}")
        if not (math.isfinite(self.strain) and self.strain >= 0):
            raise UsageError(f"--strain must be >= 0, got {self.strain}")
        if not (math.isfinite(self.output_strain) and self.output_strain > 0):
            raise UsageError(f"--output-strain must be > 0, got {self.output_strain}")
        params = self.params()
        if self.config is None:
            if self.dimension == 2:
                n_small, n_large = bidisperse_counts(self.n, RATIO)
                sides = (math.sqrt(math.pi * (n_small + n_large * RATIO**2) / self.phi),) * 2
            else:
                n_small, n_large = bidisperse_counts_3d(self.n, RATIO)
                sides = ((4 * math.pi / 3 * (n_small + n_large * RATIO**3) / self.phi) ** (1 / 3),) * 3
            what = "discs" if self.dimension == 2 else "spheres"
            _check_box(sides, RATIO if n_large else 1.0, params, f"--n {self.n} {what} at --phi {self.phi}")

    @property
    def dimension(self) -> int:
        """2 or 3: ``dim`` for a random configuration (default 2), the file's own for ``config``."""
        if self.config is None:
            return 2 if self.dim is None else self.dim
        from reference_sim.dimension import lfdem_config_dimension

        try:
            return lfdem_config_dimension(self.config)
        except (OSError, ValueError) as exc:
            raise InputError(f"{exc} (--config takes an LF-DEM configuration file)", path=self.config) from None

    def params(self) -> Any:
        """The reference_sim.Params of the run; unknown or invalid --set values are a UsageError."""
        from reference_sim import Params

        settable = sorted({f.name for f in dataclasses.fields(Params)} - SPEC_SET)
        unknown = sorted(set(self.overrides) - set(settable))
        if unknown:
            given = [k for k in unknown if k in SPEC_SET]
            raise UsageError(
                f"--set {', '.join(unknown)}: " + ("set by --stress, --rate and --phi; " if given else "unknown; ")
                + f"the keys --set takes are: {', '.join(settable)}"
            )
        hints = get_type_hints(Params)
        defaults = {f.name: f.default for f in dataclasses.fields(Params)}
        for key, value in self.overrides.items():
            numeric = bool({float, int} & {hints[key], *get_args(hints[key])})  # float | None: number or unset
            if numeric and (isinstance(value, bool) or not isinstance(value, (int, float))):
                default = "unset" if defaults[key] is None else repr(defaults[key])
                raise UsageError(f"--set {key} takes a number (default {default}), got {value!r}")
        control, target = ("stress", self.stress) if self.stress is not None else ("rate", self.rate)
        try:
            return Params.preset(self.preset, control=control, target=float(target), phi=self.phi,
                                 **self.overrides)
        except (TypeError, ValueError) as exc:
            raise UsageError(f"simulation parameters ({', '.join(f'{k}={v!r}' for k, v in self.overrides.items())}"
                             f"{' given with --set' if self.overrides else ''}): {exc}") from None

    def configuration(self) -> Any:
        from reference_sim import random_configuration, random_configuration_3d, read_lfdem_config

        if self.config is None:
            generate = random_configuration if self.dimension == 2 else random_configuration_3d
            return generate(n=self.n, phi=float(self.phi), seed=self.seed, ratio=RATIO)
        try:
            cfg = read_lfdem_config(self.config)
        except ValueError as exc:
            raise InputError(f"{exc} (--config takes an LF-DEM configuration file)") from None
        sides = (cfg.lx, cfg.ly) if self.dimension == 2 else (cfg.lx, cfg.ly, cfg.lz)
        _check_box(sides, float(cfg.radii.max()), self.params(), f"the configuration {self.config}")
        return cfg

    def as_dict(self) -> dict[str, Any]:
        out = {**dataclasses.asdict(self), "overrides": dict(self.overrides)}
        if self.dim is None:
            del out["dim"]  # so the keys of runs made before --dim existed stay valid
        return out

    def key(self) -> str:
        """A stable hash of everything that determines the trajectory (for caches and resume checks)."""
        text = json.dumps({**self.as_dict(), "params": dataclasses.asdict(self.params())}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def snapshot_to_frame(snap: Any, index: int) -> Frame:
    """A reference_sim Snapshot as a cfntool Frame (stress tensors as 2x2 or, in 3D, 3x3; contacts with forces
    and states)."""
    d = snap.positions.shape[1]

    def tensor(s: np.ndarray) -> np.ndarray:
        if d == 3:  # (xx, xy, yy, xz, yz, zz)
            return np.array([[s[0], s[1], s[3]], [s[1], s[2], s[4]], [s[3], s[4], s[5]]])
        return np.array([[s[0], s[1]], [s[1], s[2]]])

    counts = snap.contact_counts
    observables: dict[str, Any] = {
        "shear_rate": snap.shear_rate,
        "stress": tensor(snap.stress),
        "viscosity": snap.viscosity,
        "n1": snap.n1,
        "n2": snap.n2,
        "pressure": snap.pressure,
        "contact_count": np.array([counts["frictionless"], counts["static"], counts["sliding"]], dtype=np.int64),
        "min_gap": snap.min_gap,
        "max_overlap": snap.max_overlap,
        "kn": snap.kn,
        "steps": snap.n_steps,
    }
    for group, s in snap.stress_groups.items():
        observables[f"stress_{group}"] = tensor(s)
        observables[f"viscosity_{group}"] = snap.viscosity_groups[group]
    contacts = Contacts(snap.contact_pairs, snap.contact_state, snap.normal_force, snap.tangential_force,
                        dimension=d)
    return Frame(
        positions=snap.positions,
        radii=snap.radii,
        box=Box.lees_edwards([snap.lx, snap.ly] + ([snap.lz] if d == 3 else []), snap.shear_offset),
        velocities=snap.velocities,
        contacts=contacts,
        time=snap.time,
        step=snap.step,
        strain=snap.strain,
        observables=observables,
        properties={"angular_velocity": snap.angular_velocities},
        source=f"reference simulation, frame {index}",
    )


def checkpoint_path(out: str | os.PathLike) -> Path:
    return Path(str(out) + ".checkpoint.npz")


def run_to_h5md(
    spec: SimSpec,
    out: str | os.PathLike,
    *,
    resume: bool = True,
    checkpoint_seconds: float = 60.0,
    progress: Callable[[float, dict[str, float]], None] | None = None,
) -> Path:
    """Run ``spec`` into the H5MD file ``out``; resumable.

    Frames are buffered and written, with a checkpoint of the full simulation state, every
    ``checkpoint_seconds`` of wall time and at the end, so the partial file on disk always
    matches a checkpoint. A rerun after a crash continues from the last checkpoint; a finished
    ``out`` is returned untouched. ``progress(strain_done, info)`` is called after each frame.

    A run that jams (reference_sim.JammedError: under stress control the rate stays at or below
    zero) is a physical outcome: the frames so far are completed into ``out``, whose
    ``/parameters/jammed`` holds the message, and the JammedError is raised for the caller to
    report. Any other SimulationError keeps the partial file and checkpoint.
    """
    from cfntool_plugins.h5md import H5MDWriter
    from reference_sim import JammedError, load_checkpoint, new_simulation

    out = Path(out)
    if out.exists() and resume:
        return out
    ckpt = checkpoint_path(out)
    metadata = {"generator": "reference_sim", "spec": spec.as_dict(), "spec_key": spec.key(), "units": UNITS,
                "mu": spec.params().mu, "phi": spec.phi if spec.phi is not None else math.nan}
    resuming = resume and ckpt.exists() and partial_path(out).exists() and _same_run(partial_path(out), spec)
    sim = load_checkpoint(ckpt) if resuming else new_simulation(spec.configuration(), spec.params())
    done = int(round(sim.strain / spec.output_strain)) + 1 if resuming else None
    writer = H5MDWriter(out, {**metadata, "params": sim.params_in_force()}, resume=resuming, resume_frames=done)
    remaining = spec.strain - sim.strain if resuming else spec.strain
    skip_first = resuming
    start_strain = sim.strain
    pending: list[Frame] = []
    last_save = time.monotonic()
    wall0, steps0 = time.monotonic(), sim.step

    def flush() -> None:
        for frame in pending:
            writer.write(frame)
        pending.clear()
        writer.flush()
        sim.save_checkpoint(ckpt)

    try:
        for snap in sim.run(strain=max(remaining, 0.0), output_strain=spec.output_strain):
            if skip_first:
                skip_first = False
                continue
            pending.append(snapshot_to_frame(snap, writer.n_frames + len(pending)))
            if progress is not None:
                elapsed = max(time.monotonic() - wall0, 1e-9)
                progress(snap.strain - start_strain, {"strain": snap.strain, "viscosity": snap.viscosity,
                                                      "steps_per_s": (sim.step - steps0) / elapsed})
            if time.monotonic() - last_save > checkpoint_seconds:
                flush()
                last_save = time.monotonic()
        flush()
    except JammedError as exc:
        flush()
        writer.h5["parameters"]["jammed"] = str(exc)
        writer.close()
        ckpt.unlink(missing_ok=True)
        raise
    except BaseException:
        writer.h5.close()  # keep NAME.partial and the last checkpoint for a resume
        raise
    writer.close()
    ckpt.unlink(missing_ok=True)
    return out


def _same_run(partial: Path, spec: SimSpec) -> bool:
    """True when the partial file was written for exactly this spec (else it is not resumed)."""
    import h5py

    try:
        with h5py.File(partial, "r") as h5:
            key = h5["parameters/spec_key"][()]
    except (OSError, KeyError):
        return False
    return (key.decode() if isinstance(key, bytes) else str(key)) == spec.key()


def initial_state(spec: SimSpec) -> dict[str, Any]:
    """The t = 0 resistance problem (no motion): shear rate, stress, viscosity and their parts."""
    from reference_sim import new_simulation

    ev = new_simulation(spec.configuration(), spec.params()).evaluate()

    def parts(s: np.ndarray) -> dict[str, float]:  # (xx, xy, yy) in 2D, then xz, yz, zz in 3D
        return {k: float(v) for k, v in zip(("xx", "xy", "yy", "xz", "yz", "zz"), s, strict=False)}

    groups = ("hydro", "dashpot", "repulsion", "contact")
    return {
        "shear_rate": ev["shear_rate"],
        "stress": parts(ev["stress"]),
        "viscosity": ev["viscosity"],
        "stress_groups": {g: parts(ev[f"stress_{g}"]) for g in groups},
        "viscosity_groups": {g: ev[f"viscosity_{g}"] for g in groups},
        "n1": ev["n1"],
        "n2": ev["n2"],
        "pressure": ev["pressure"],
        "interacting_pairs": ev["interacting_pairs"],
        "units": UNITS,
    }


# -- the sim: pseudo-path -------------------------------------------------------------------------
def parse_sim_spec(text: str) -> SimSpec:
    """``sim:phi=0.76,stress=10,strain=2[,n=..,seed=..,output_strain=..,preset=..,config=..,KEY=..]``.

    Keys that are not SimSpec fields are reference_sim.Params overrides (e.g. repulsive_length=0.05).
    """
    if not text.startswith("sim:"):
        raise UsageError(f"{text!r}: a simulation source starts with 'sim:'")
    fields = {f.name for f in dataclasses.fields(SimSpec)} - {"overrides"}
    kwargs: dict[str, Any] = {}
    overrides: dict[str, Any] = {}
    for item in filter(None, text[4:].split(",")):
        key, sep, raw = item.partition("=")
        if not sep:
            raise UsageError(f"{text!r}: item {item!r} is not KEY=VALUE")
        try:
            value: Any = json.loads(raw)
        except ValueError:
            value = raw
        (kwargs if key in fields else overrides)[key.strip()] = value
    return SimSpec(**kwargs, overrides=overrides)


def cache_dir() -> Path:
    """Where sim: runs are kept; with caching off, a fresh temporary directory (the run is made again)."""
    import tempfile

    return user_cache_dir("sim") or Path(tempfile.mkdtemp(prefix="cfntool-sim-"))


def open_sim(path: str, **_: Any) -> Any:
    """Run (or reuse from the cache) the simulation named by a sim: spec and read it as H5MD."""
    from cfntool_plugins.h5md import H5MDTrajectory

    spec = parse_sim_spec(path)
    out = cache_dir() / f"{spec.key()}.h5md"
    if not out.exists():
        with StrainBar(spec.strain, quiet=False) as bar:
            run_to_h5md(spec, out, progress=bar.progress)
    traj = H5MDTrajectory(out)
    traj.path = path
    return traj


# -- the simulator ----------------------------------------------------------------------------------
def simulate_to(out: str | os.PathLike, *, progress: Callable[[float, dict[str, float]], None] | None = None,
                resume: bool = True, **parameters: Any) -> None:
    """The registry's ``refsim`` simulator: :func:`run_to_h5md` of ``SimSpec(**parameters)``;
    a jam is a result (the file records it in ``/parameters/jammed``), not an error."""
    from reference_sim import JammedError

    known = {f.name for f in dataclasses.fields(SimSpec)}
    unknown = sorted(set(parameters) - known)
    if unknown:
        raise UsageError(f"simulator 'refsim': unknown parameter(s) {', '.join(unknown)}; parameters: "
                         f"{', '.join(sorted(known))} (reference_sim.Params fields go in overrides)")
    try:
        run_to_h5md(SimSpec(**parameters), out, resume=resume, progress=progress)
    except JammedError:
        pass


# -- the command ------------------------------------------------------------------------------------
@click.command()
@click.option("--phi", type=float,
              help="Area (2D) or volume (3D) fraction of a random bidisperse configuration (radii 1 and 1.4).")
@click.option("--stress", type=float, help="Stress control: target shear stress [eta0 gdot0].")
@click.option("--rate", type=float, help="Rate control: shear rate [1/t0, t0 = 6 pi eta0 a^2 / F0].")
@click.option("--n", "n", type=int, default=500, show_default=True, help="Number of discs (2D) or spheres (3D).")
@click.option("--dim", type=click.IntRange(2, 3),
              help="Dimension of a random configuration: 2 (discs, the default) or 3 (spheres); --config files set "
                   "their own.")
@click.option("--strain", type=float, default=30.0, show_default=True,
              help="Strain units to run; 0 prints the t = 0 rate, stress and viscosity as JSON.")
@click.option("--output-strain", type=float, default=0.01, show_default=True, help="Strain between frames.")
@click.option("--seed", type=int, default=1, show_default=True, help="Seed of the random configuration.")
@click.option("--preset", type=click.Choice(["paper", "lfdem"]), default="paper", show_default=True,
              help="paper: Debye length 0.02 a (the paper's); lfdem: LF-DEM's defaults (0.05 a).")
@click.option("--config", type=click.Path(exists=True, dir_okay=False),
              help="Start from an LF-DEM configuration file instead of a random one.")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override a reference_sim.Params field, e.g. --set repulsive_length=0.05 (repeatable).")
@click.option("--out", type=click.Path(dir_okay=False), default="run.h5md", show_default=True,
              help="Output H5MD file (resumed from its checkpoint if a run was interrupted).")
@click.option("--no-resume", is_flag=True, help="Start over even if a checkpoint exists.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def simulate(phi: float | None, stress: float | None, rate: float | None, n: int, dim: int | None, strain: float,
             output_strain: float, seed: int, preset: str, config: str | None, sets: tuple[str, ...], out: str,
             no_resume: bool, quiet: bool) -> None:
    """Run the bundled LF-DEM model (2D monolayer or 3D, lubrication + frictional contacts + repulsion).

    Stress control (--stress) is what the paper uses; --rate gives rate control. Writes H5MD with
    positions, Lees-Edwards box, contacts with forces and states, and stress, rate and viscosity
    per frame. Example: cfntool simulate --phi 0.76 --stress 10 --strain 5 --out run.h5md
    """
    with collector_paused():  # until the first frame: numba's import and kernels (cfntool.cliutil)
        overrides = parse_assignments(sets, "--set")
        spec = SimSpec(phi=phi, stress=stress, rate=rate, n=n, strain=strain, output_strain=output_strain, seed=seed,
                       preset=preset, config=config, overrides=overrides, dim=dim)
        if strain == 0:
            click.echo(json.dumps(initial_state(spec), indent=2))
            return
        if Path(out).exists() and not no_resume:
            raise UsageError(f"{out} exists and is complete; remove it or pass --no-resume to overwrite")
        from cfntool.sources import check_output_file
        from reference_sim import JammedError, SimulationError

        check_output_file(out)
        try:
            with StrainBar(strain, quiet) as bar:
                run_to_h5md(spec, out, resume=not no_resume, progress=bar.progress)
        except JammedError as exc:
            raise click.ClickException(f"{exc}; the frames up to the jam are in {out}") from None
        except SimulationError as exc:
            raise click.ClickException(f"the simulation stopped: {exc}; the frames so far and a checkpoint are kept: "
                                       "the same command resumes, or change the parameters (--set)") from None
    if not quiet:
        click.echo(f"wrote {out}")


@hookimpl
def cfntool_register_commands(cli) -> None:
    cli.add_command(simulate)


@hookimpl
def cfntool_register_simulators(registry) -> None:
    registry.add_simulator(SimulatorSpec(
        name="refsim",
        run=simulate_to,
        format="h5md",
        description="the bundled LF-DEM model (2D or 3D, stress or rate control) into H5MD",
    ))


@hookimpl
def cfntool_register_readers(registry) -> None:
    registry.add_reader(ReaderSpec(
        name="refsim",
        open=open_sim,
        sniff=lambda path: str(path).startswith("sim:"),
        description="run the bundled simulator: sim:phi=0.76,stress=10,strain=2[,n=500,seed=1,...]",
    ))
