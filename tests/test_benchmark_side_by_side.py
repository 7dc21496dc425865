"""benchmarks/lfdem_side_by_side.py: --pool (several trajectories' records combined into the ratio of the means), the
sliding fraction before LF-DEM's outputs from an instrumented LF-DEM's log, and the messages for output it cannot
average."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "lfdem_side_by_side.py"


@pytest.fixture(scope="module")
def side_by_side():
    spec = importlib.util.spec_from_file_location("lfdem_side_by_side", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def record(config, lfdem_cpu, cfntool_cpu):
    run = {"steps_per_strain": 1000.0, "viscosity": (100.0, 5.0)}
    return {"config": config, "date": "2026-12-18", "runs": {"10": {**run, "cpu_per_strain": lfdem_cpu}},
            "cfntool": {"10": {**run, "cpu_per_strain": cfntool_cpu}}}


def test_pool_gives_the_ratio_of_the_mean_cpu_with_its_error(side_by_side):
    """By hand: LF-DEM 200 and 300, cfntool 4 and 5 CPU s per strain: means 250 +- 50 and 4.5 +- 0.5, ratio
    55.6x with relative error sqrt(0.2^2 + (1/9)^2) = 0.229, so +- 12.7; the trajectories' own ratios 50x and 60x."""
    lines = side_by_side.pool_lines([("a", record("c1.dat", 200.0, 4.0)), ("b", record("c2.dat", 300.0, 5.0))])
    assert "| a (c1.dat, 2026-12-18) | 10 | 1 000 / 200.0 | 1 000 / 4.00 | 100±5 / 100±5 | 50.0x |" in lines
    assert lines[-1] == "| 10 | 2 | 250±50 | 4.5±0.5 | 55.6x ± 12.7 | 50.0-60.0x |"


def test_pool_of_one_trajectory_has_no_error(side_by_side):
    lines = side_by_side.pool_lines([("a", record("c1.dat", 200.0, 4.0))])
    assert lines[-1] == "| 10 | 1 | 200 | 4 | 50.0x | 50.0-50.0x |"


def test_before_output_sliding_is_matched_to_the_frames_by_strain(side_by_side, tmp_path):
    """Lines in any order among LF-DEM's own stderr; strains printed to 10 digits match the frames' 0.01 steps;
    no contacts gives NaN (batch_stats leaves it out); no log, None."""
    assert side_by_side.before_output_sliding(tmp_path, np.array([0.01])) is None
    (tmp_path / "before_output.log").write_text("retrim\nBEFORE_OUTPUT 0.02 40 10\nBEFORE_OUTPUT 0.0100000000 8 2\n"
                                                "BEFORE_OUTPUT 0.03 0 0\n")
    got = side_by_side.before_output_sliding(tmp_path, np.array([0.01, 0.02, 0.03]))
    assert got[:2].tolist() == [0.25, 0.25]
    assert np.isnan(got[2])


@pytest.mark.parametrize("text, message", [
    ("BEFORE_OUTPUT 0.01 8\n", r"before_output.log:1: expected"),
    ("BEFORE_OUTPUT 0.01 8 2\n", r"no BEFORE_OUTPUT line at strain 0.02 \(1 frames")])
def test_before_output_log_errors_name_the_line_or_the_frame(side_by_side, tmp_path, text, message):
    (tmp_path / "before_output.log").write_text(text)
    with pytest.raises(SystemExit, match=message):
        side_by_side.before_output_sliding(tmp_path, np.array([0.01, 0.02]))


def test_summarise_says_where_the_output_ends_when_the_window_is_empty(side_by_side):
    """A run still short of --from-strain (read while LF-DEM writes), or one with no complete frame: a message, not
    numpy's reduction error."""
    table = side_by_side.frame_table([], lambda f: (0, 0))
    assert table["strain"].shape == (0,)
    with pytest.raises(ValueError, match="no frame at strain >= 1 to average: no complete frame"):
        side_by_side.summarise(table, 1.0)
    table = {"strain": np.array([0.01, 0.02]), "viscosity": np.array([1.0, 2.0])}
    with pytest.raises(ValueError, match="its last frame is at strain 0.02"):
        side_by_side.summarise(table, 1.0)
    assert side_by_side.summarise(table, 0.02)["window"] == [0.02, 0.02]


@pytest.mark.parametrize("names, message", [((), "found none"), (("par_a.dat", "par_b.dat"), "par_a.dat, par_b.dat")])
def test_particle_output_must_be_one_file(side_by_side, tmp_path, names, message):
    for name in names:
        (tmp_path / name).write_text("")
    with pytest.raises(SystemExit, match=message):
        side_by_side.particle_output(tmp_path)
