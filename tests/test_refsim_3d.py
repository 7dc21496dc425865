"""The refsim plugin in 3D: the t = 0 JSON against LF-DEM's 3D oracle, --dim 3 runs into H5MD (3D boxes,
3x3 stresses), resume, the analysis of such a run, and the dimension checks."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cfntool import UsageError
from cfntool.cli import cli
from cfntool_plugins.h5md import H5MDTrajectory
from cfntool_plugins.refsim import SimSpec
from tests.reference_sim.test_oracle import printed_tolerance

VALIDATION = Path(__file__).resolve().parent / "fixtures" / "validation"
CASE_A3 = VALIDATION / "D3N100VF0.5Bidi1.4_0.5Cubic_1_.dat"


@pytest.fixture(autouse=True)
def _commands_attached():
    from cfntool.cli import _load_command_modules

    if "simulate" not in cli.commands:
        _load_command_modules()


def json_value(out: dict, key: str) -> float:
    """The value of a lfdem_t0_3d.json t0 key in `cfntool simulate --strain 0`'s JSON."""
    if key.startswith(("hydro_stress_", "repulsion_stress_")):
        group, _, comp = key.split("_")
        return out["stress_groups"][group][comp]
    if key.startswith("stress_"):
        return out["stress"][key[len("stress_"):]]
    if key.startswith("viscosity_"):
        return out["viscosity_groups"][key[len("viscosity_"):]]
    return out[key]


@pytest.mark.parametrize("run", ["s1", "s10", "r1", "r0.1"])
def test_strain_zero_prints_lfdem_3d_t0_values(run):
    """`cfntool simulate --config FILE --preset lfdem --stress S --strain 0` on the 3D oracle's configuration."""
    oracle = json.loads((VALIDATION / "lfdem_t0_3d.json").read_text())["cases"]["a3"]["runs"][run]
    option = "--stress" if oracle["control"] == "stress" else "--rate"
    result = CliRunner().invoke(cli, ["simulate", "--config", str(CASE_A3), option, str(oracle["value"]), "--preset",
                                      "lfdem", "--strain", "0"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert set(out["stress"]) == {"xx", "xy", "yy", "xz", "yz", "zz"}
    for key, expected in oracle["t0"].items():
        assert abs(json_value(out, key) - expected) <= printed_tolerance(expected), key


def test_dim3_run_writes_3d_frames_and_analyses(tmp_path):
    out = tmp_path / "run.h5md"
    result = CliRunner().invoke(cli, ["simulate", "--dim", "3", "--phi", "0.55", "--n", "100", "--stress", "10",
                                      "--strain", "0.12", "--output-strain", "0.04", "--seed", "4", "--out", str(out),
                                      "--quiet"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    traj = H5MDTrajectory(out)
    assert len(traj) == 4
    last = traj[-1]
    assert last.dimension == 3 and last.positions.shape == (100, 3)
    lx, ly, lz = last.box.lengths
    assert lx == ly == lz and last.box.shear_offset == pytest.approx((0.12 * ly) % lx)
    stress = last.observables["stress"]
    assert stress.shape == (3, 3) and np.allclose(stress, stress.T) and stress[0, 1] == pytest.approx(10.0)
    assert stress[0, 2] != 0.0 and stress[1, 2] != 0.0
    assert last.contacts is not None and len(last.contacts) > 0 and last.contacts.has_forces
    assert last.properties["angular_velocity"].shape == (100, 3)
    res = tmp_path / "res"
    result = CliRunner().invoke(cli, ["analyze", str(out), "--metric", "edges,geodesic,voids", "--out", str(res),
                                      "--quiet"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    summary = json.loads((res / "summary.json").read_text())
    assert summary["n_frames"] == 4
    frames = (res / "frames.csv").read_text().splitlines()
    header = frames[0].split(",")
    assert {"voids.nonsliding.void_fraction", "geodesic.frictional.index"} <= set(header)
    vtk = tmp_path / "vtk"
    result = CliRunner().invoke(cli, ["vtk", str(out), "--out", str(vtk)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert (vtk / "run.pvd").exists()


def test_dimension_checks():
    assert SimSpec(phi=0.55, stress=1.0).dimension == 2
    assert SimSpec(config=str(CASE_A3), stress=1.0).dimension == 3
    assert SimSpec(config=str(CASE_A3), stress=1.0).params().integrator == "implicit_springs"  # as in 2D
    # the spec key of a 2D run does not change with the dim field's existence
    assert "dim" not in SimSpec(phi=0.7, stress=1.0).as_dict()
    with pytest.raises(UsageError, match="disagrees with the 3D configuration"):
        SimSpec(config=str(CASE_A3), stress=1.0, dim=2)
    with pytest.raises(UsageError, match=r"\(0, 0.64\).*3D"):
        SimSpec(phi=0.7, stress=1.0, dim=3)
    with pytest.raises(UsageError, match="all sides must exceed"):
        SimSpec(phi=0.5, stress=1.0, n=20, dim=3)
    with pytest.raises(UsageError, match="--dim must be 2 or 3"):
        SimSpec(phi=0.5, stress=1.0, dim=4)
