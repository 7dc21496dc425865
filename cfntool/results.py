"""Write analysis results: summary.json (means and standard errors) and frames.csv (one row per frame)."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import AnalysisResult
from .atomic import write_json, write_text


def frame_table(result: AnalysisResult) -> tuple[list[str], list[list[Any]]]:
    """Header and rows: frame, step, time, strain, observables, then METRIC.LAYER.QUANTITY[k]."""
    frames = result.frames
    obs_names = sorted({k for f in frames for k in f.observables if np.ndim(f.observables[k]) == 0})
    metric_cols: list[tuple[tuple[str, str], str, int | None]] = []
    if frames:
        for key, values in frames[0].values.items():
            for q, v in values.items():
                if np.ndim(v) == 0:
                    metric_cols.append((key, q, None))
                else:
                    width = max(np.size(f.values[key][q]) for f in frames)
                    metric_cols.extend((key, q, k) for k in range(width))
    header = ["frame", "step", "time", "strain", *obs_names]
    header += [f"{m}.{layer}.{q}" + ("" if k is None else f"[{k}]") for (m, layer), q, k in metric_cols]
    rows = []
    for f in frames:
        row: list[Any] = [f.index, f.step, f.time, f.strain, *(f.observables.get(n, "") for n in obs_names)]
        for key, q, k in metric_cols:
            v = f.values[key][q]
            if k is None:
                row.append(v)
            else:
                flat = np.ravel(v)
                row.append(flat[k] if k < flat.size else "")
        rows.append([_cell(x) for x in row])
    return header, rows


def _cell(x: Any) -> Any:
    if isinstance(x, (np.floating, float)):
        return repr(float(x))
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_results(
    result: AnalysisResult,
    out_dir: str | Path,
    extra: dict[str, Any] | None = None,
    parameters: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write DIR/summary.json and DIR/frames.csv atomically; returns the summary.

    ``extra`` adds top-level keys; ``parameters`` updates the recorded parameters (e.g. the mu a
    reader applied).
    """
    out = Path(out_dir)
    summary = result.summary()
    summary["parameters"].update(parameters or {})
    if extra:
        summary = {**summary, **extra}
    header, rows = frame_table(result)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    write_text(out / "frames.csv", buf.getvalue())
    write_json(out / "summary.json", summary)
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """A short human-readable table of the scalar means and standard errors, with units."""
    lines = [f"{summary['n_frames']} frames analysed ({summary.get('frames_skipped', 0)} skipped)"]
    for name, stats in summary.get("observables", {}).items():
        if np.ndim(stats["mean"]) == 0:
            lines.append(f"  {name:<34} {_pm(stats)}")
    for metric, layers in summary["metrics"].items():
        units = summary.get("units", {}).get(metric, {})
        for layer, quantities in layers.items():
            for q, stats in quantities.items():
                if np.ndim(stats["mean"]) == 0:
                    unit = f"  [{units[q]}]" if q in units else ""
                    lines.append(f"  {metric + '.' + layer + '.' + q:<34} {_pm(stats)}{unit}")
    return "\n".join(lines)


def _pm(stats: dict[str, Any]) -> str:
    mean, err = stats["mean"], stats["stderr"]
    return f"{mean:12.6g} +- {err:<10.3g}" if err == err else f"{mean:12.6g}"
