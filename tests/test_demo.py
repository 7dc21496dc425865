"""`cfntool demo --quick`: the whole pipeline writes every promised output."""

import json

from click.testing import CliRunner

from cfntool.demo import demo


def test_demo_quick_writes_everything(tmp_path):
    result = CliRunner().invoke(demo, ["--quick", "--quiet", "--out", str(tmp_path)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    for name in ("trajectory.h5md", "summary.json", "frames.csv", "timeseries.png", "snapshot.png",
                 "vtk/trajectory.vtkhdf"):
        assert (tmp_path / name).stat().st_size > 1000, name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["metrics"]) == {"edges", "geodesic", "voids"}
    assert summary["parameters"]["mu"] == 1.0 and summary["n_frames"] == 9
