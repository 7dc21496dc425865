"""Run metrics over the frames of a trajectory (serially, in a process pool, or on Dask) and reduce.

Each frame goes through :func:`prepare_frame` (contacts from geometry when the source has
none and a tolerance is given; sliding re-classification with the user's mu when the reader
did not apply it), then every requested metric on every requested layer. Per-frame results
are small dicts, so the whole table is kept for the reduction.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .contacts import classify_sliding, contacts_from_geometry
from .frame import LAYERS, Contacts, Frame, FrameError, check_layer
from .registry import Metric, Registry
from .stats import summarize
from .trajectory import Trajectory


@dataclass(frozen=True)
class FrameOptions:
    """How frames are completed before analysis.

    contact_tol: derive contacts from geometry (|r| <= (a_i + a_j)(1 + tol)) when a frame has
        none; None means "never" (metrics that need contacts then fail with a clear error).
    mu, sliding_rtol: re-classify sliding from stored forces (|Ft| >= mu |Fn| (1 - rtol)).
    skip_strain: frames with strain below this are skipped (the start-up transient).
    """

    contact_tol: float | None = None
    mu: float | None = None
    sliding_rtol: float = 1e-5
    skip_strain: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "contact_tol": self.contact_tol,
            "mu": self.mu,
            "sliding_rtol": self.sliding_rtol,
            "skip_strain": self.skip_strain,
        }


def prepare_frame(frame: Frame, options: FrameOptions) -> Frame:
    """The frame with contacts completed as ``options`` ask (a new Frame when anything changes)."""
    contacts = frame.contacts
    if contacts is None and options.contact_tol is not None:
        contacts = contacts_from_geometry(frame, options.contact_tol)
    if contacts is not None and options.mu is not None:
        if not contacts.has_forces:
            raise FrameError(f"{frame.source}: --mu needs contact forces, and this frame's contacts have none")
        state = classify_sliding(contacts.normal_force, contacts.tangential_force, options.mu, options.sliding_rtol)
        contacts = Contacts(contacts.pairs, state, contacts.normal_force, contacts.tangential_force)
    if contacts is frame.contacts:
        return frame
    return dataclasses.replace(frame, contacts=contacts)


@dataclass
class MetricRun:
    """One metric instance and the layers it runs on."""

    name: str
    metric: Metric
    layers: tuple[str, ...]

    def check(self, frame: Frame) -> None:
        """Raise a clear error when the frame lacks what the metric requires."""
        need = self.metric.requires
        where = frame.source or "frame"
        if "contacts" in need and frame.contacts is None:
            raise FrameError(
                f"{where}: metric {self.name!r} needs contacts; this source has none. Give a contacts file "
                "(--contacts) or derive them from geometry (--contact-tol TOL)"
            )
        if "forces" in need and (frame.contacts is None or not frame.contacts.has_forces):
            raise FrameError(f"{where}: metric {self.name!r} needs contact forces; this source has none")
        for d in (2, 3):
            if f"{d}d" in need and frame.dimension != d:
                raise FrameError(f"{where}: metric {self.name!r} needs a {d}D frame; this one is {frame.dimension}D")


def plan(
    registry: Registry,
    metrics: Sequence[str],
    layers: Sequence[str],
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> list[MetricRun]:
    """Metric runs for the named metrics; ``options[metric]`` are passed to the metric class."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(metrics))
    if unknown:
        raise ValueError(f"options given for metric(s) not requested: {', '.join(unknown)}")
    for layer in layers:
        check_layer(layer)
    runs = []
    for name in metrics:
        cls = registry.metric(name)
        metric = cls.create(options.get(name, {}))
        runs.append(MetricRun(name, metric, tuple(layers) if cls.per_layer else ("all",)))
    return runs


@dataclass
class FrameResult:
    """What one frame produced: its identity, observables and metric quantities."""

    index: int
    step: int
    time: float
    strain: float
    observables: dict[str, Any]
    values: dict[tuple[str, str], dict[str, Any]]
    fields: dict[tuple[str, str], dict[str, np.ndarray]] = field(default_factory=dict)


def analyze_frame(
    frame: Frame, index: int, runs: Sequence[MetricRun], options: FrameOptions, keep_fields: bool = False
) -> FrameResult:
    """Every metric on every layer of one (prepared) frame."""
    frame = prepare_frame(frame, options)
    values: dict[tuple[str, str], dict[str, Any]] = {}
    fields: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    for run in runs:
        run.check(frame)
        for layer in run.layers:
            out = run.metric.compute(frame, layer)
            values[(run.name, layer)] = {k: v for k, v in out.items() if k not in run.metric.fields}
            if keep_fields:
                fields[(run.name, layer)] = {k: v for k, v in out.items() if k in run.metric.fields}
    observables = {k: v for k, v in frame.observables.items() if np.ndim(v) <= 2 and np.size(v) <= 9}
    return FrameResult(index, frame.step, frame.time, frame.strain, observables, values, fields)


def _analyze_chunk(
    trajectory: Trajectory, indices: Sequence[int], runs: Sequence[MetricRun], options: FrameOptions
) -> list[FrameResult | None]:
    """Worker task: analyse frames ``indices``; None marks a frame skipped by skip_strain."""
    out: list[FrameResult | None] = []
    for index, frame in zip(indices, trajectory.frames(indices)):
        if options.skip_strain is not None:
            if math.isnan(frame.strain):
                raise FrameError(f"{frame.source}: --skip-strain needs strains, and this frame has none")
            if frame.strain < options.skip_strain:
                out.append(None)
                continue
        out.append(analyze_frame(frame, index, runs, options))
    return out


@dataclass
class AnalysisResult:
    """Per-frame results and their reduction."""

    runs: list[MetricRun]
    frames: list[FrameResult]
    skipped: int
    options: FrameOptions

    def summary(self) -> dict[str, Any]:
        """The JSON-ready summary: means and block-averaged standard errors per metric/layer/quantity."""
        metrics: dict[str, dict[str, Any]] = {}
        for run in self.runs:
            metrics[run.name] = {
                layer: run.metric.reduce([f.values[(run.name, layer)] for f in self.frames]) for layer in run.layers
            }
        observable_names = sorted({k for f in self.frames for k in f.observables})
        observables = {
            name: summarize(np.array([f.observables.get(name, np.nan) for f in self.frames], dtype=float))
            for name in observable_names
            if _same_shape(f.observables.get(name) for f in self.frames)
        }
        strains = [f.strain for f in self.frames]
        return {
            "n_frames": len(self.frames),
            "frames_skipped": self.skipped,
            "strain_range": [float(np.nanmin(strains)), float(np.nanmax(strains))] if strains else None,
            "parameters": {
                **self.options.as_dict(),
                "layers": sorted({layer for r in self.runs for layer in r.layers}, key=list(LAYERS).index),
                "metrics": {r.name: r.metric.parameters() for r in self.runs},
            },
            "units": {r.name: dict(r.metric.units) for r in self.runs},
            "observables": observables,
            "metrics": metrics,
        }


def _same_shape(values: Iterable[Any]) -> bool:
    return len({np.shape(v) for v in values if v is not None}) == 1


def analyze(
    trajectory: Trajectory,
    runs: Sequence[MetricRun],
    indices: Sequence[int] | None = None,
    options: FrameOptions | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> AnalysisResult:
    """Analyse ``indices`` (default: all frames) of ``trajectory``.

    ``jobs > 1`` uses a process pool (trajectories are picklable); ``scheduler`` ("local" or
    a dask scheduler address) uses dask.distributed instead. ``progress(n)`` is called as
    frames finish.
    """
    options = options or FrameOptions()
    indices = list(range(len(trajectory))) if indices is None else list(indices)
    chunks = _chunks(indices, jobs if scheduler is None else max(jobs, 4))
    results: list[FrameResult | None] = []
    if scheduler is not None:
        results = _run_dask(trajectory, chunks, runs, options, scheduler, jobs, progress)
    elif jobs <= 1 or len(chunks) <= 1:
        for chunk in chunks:
            results.extend(_analyze_chunk(trajectory, chunk, runs, options))
            if progress:
                progress(len(chunk))
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(_analyze_chunk, trajectory, chunk, runs, options) for chunk in chunks]
            for fut, chunk in zip(futures, chunks):
                results.extend(fut.result())
                if progress:
                    progress(len(chunk))
    done = [r for r in results if r is not None]
    return AnalysisResult(list(runs), done, len(results) - len(done), options)


def _chunks(indices: list[int], workers: int) -> list[list[int]]:
    if not indices:
        return []
    size = max(1, math.ceil(len(indices) / (4 * max(1, workers))))
    return [indices[k : k + size] for k in range(0, len(indices), size)]


def _run_dask(
    trajectory: Trajectory,
    chunks: list[list[int]],
    runs: Sequence[MetricRun],
    options: FrameOptions,
    scheduler: str,
    jobs: int,
    progress: Callable[[int], None] | None,
) -> list[FrameResult | None]:
    from .distributed import dask_client

    with dask_client(scheduler, workers=jobs) as client:
        futures = client.map(_analyze_chunk, [trajectory] * len(chunks), chunks, runs=list(runs), options=options,
                             pure=False)
        results: list[FrameResult | None] = []
        for fut, chunk in zip(futures, chunks):
            results.extend(fut.result())
            if progress:
                progress(len(chunk))
        return results
