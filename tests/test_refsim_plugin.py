"""The refsim plugin: simulate -> H5MD, t = 0 JSON, checkpoint/resume, and sim: sources."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cfntool.cli import cli
from cfntool_plugins.h5md import H5MDTrajectory
from cfntool_plugins.refsim import SimSpec, checkpoint_path, open_sim, parse_sim_spec, run_to_h5md

VALIDATION = Path(__file__).resolve().parent / "fixtures" / "validation"
CASE_A = VALIDATION / "D2N100VF0.70Bidi1.4_0.5Square_py1_.dat"


@pytest.fixture(autouse=True)
def _commands_attached():
    from cfntool.cli import _load_command_modules

    if "simulate" not in cli.commands:
        _load_command_modules()


def test_strain_zero_prints_lfdem_t0_values():
    oracle = json.loads((VALIDATION / "lfdem_t0.json").read_text())["cases"]["a"]["runs"]["s1"]["t0"]
    result = CliRunner().invoke(cli, ["simulate", "--config", str(CASE_A), "--stress", "1", "--preset", "lfdem",
                                      "--strain", "0"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert set(out) >= {"shear_rate", "stress", "viscosity"}
    assert out["shear_rate"] == pytest.approx(oracle["shear_rate"], rel=2e-5)
    assert out["viscosity"] == pytest.approx(oracle["viscosity"], rel=2e-5)
    assert out["stress"]["xy"] == pytest.approx(1.0, rel=1e-12)


def small_spec(**kw):
    base = dict(phi=0.72, stress=10.0, n=100, strain=0.04, output_strain=0.01, seed=3, preset="paper")
    base.update(kw)
    return SimSpec(**base)


def test_run_writes_frames_with_observables_and_contacts(tmp_path):
    out = run_to_h5md(small_spec(), tmp_path / "run.h5md")
    traj = H5MDTrajectory(out)
    assert len(traj) == 5
    assert [round(f.strain, 9) for f in traj] == [0.0, 0.01, 0.02, 0.03, 0.04]
    last = traj[-1]
    assert last.box.shear_offset == pytest.approx((0.04 * last.box.lengths[1]) % last.box.lengths[0])
    assert last.observables["stress"][0, 1] == pytest.approx(10.0, rel=1e-9)  # stress control holds sigma_xy
    assert last.observables["viscosity"] == pytest.approx(10.0 / last.observables["shear_rate"])
    assert traj.metadata["units"]["stress"].startswith("eta0 gdot0") and traj.metadata["mu"] == 1.0
    # the parameters in force, the defaults that depend on the dimension and scheme resolved
    used = traj.metadata["params"]
    assert (used["dt_sliding"], used["restick"], used["solver_tol"], used["precond_drop"]) == ("none", True, 3e-3, 0.1)
    assert used["integrator"] == "implicit_springs" and used["repulsive_length"] == 0.02  # the paper preset
    assert last.contacts is not None and last.contacts.has_forces
    assert not checkpoint_path(out).exists()


@pytest.mark.parametrize("dim,frames", [(2, 6), (3, 7)])
def test_interrupted_run_resumes_bit_for_bit(tmp_path, dim, frames):
    spec = (small_spec(strain=0.05) if dim == 2 else
            SimSpec(phi=0.55, stress=10.0, n=100, strain=0.06, output_strain=0.01, seed=4, dim=3))
    reference = H5MDTrajectory(run_to_h5md(spec, tmp_path / "ref.h5md"))

    class Killed(Exception):
        pass

    calls = []

    def kill_after_three(done, info):
        calls.append(done)
        if len(calls) == 3:
            raise Killed

    out = tmp_path / "run.h5md"
    with pytest.raises(Killed):
        run_to_h5md(spec, out, checkpoint_seconds=0.0, progress=kill_after_three)
    assert not out.exists() and checkpoint_path(out).exists()
    run_to_h5md(spec, out)
    resumed = H5MDTrajectory(out)
    assert len(resumed) == len(reference) == frames
    for a, b in zip(reference, resumed, strict=True):
        assert np.array_equal(a.positions, b.positions) and a.contacts == b.contacts
        assert a.observables["viscosity"] == b.observables["viscosity"]


def test_sim_source_spec_and_cache(tmp_path, monkeypatch):
    spec = parse_sim_spec("sim:phi=0.72,stress=10,strain=0.02,n=100,seed=3,repulsive_length=0.05")
    assert spec.n == 100 and spec.overrides == {"repulsive_length": 0.05}
    assert spec.params().repulsive_length == 0.05
    monkeypatch.setenv("CFNTOOL_CACHE_DIR", str(tmp_path))
    traj = open_sim("sim:phi=0.72,stress=10,strain=0.02,n=100,seed=3")
    assert len(traj) == 3 and traj.path.startswith("sim:")
    assert len(list((tmp_path / "sim").glob("*.h5md"))) == 1
    with pytest.raises(ValueError, match="exactly one of stress"):
        parse_sim_spec("sim:phi=0.7,strain=1")


def test_cli_analyze_a_sim_source(tmp_path, monkeypatch):
    monkeypatch.setenv("CFNTOOL_CACHE_DIR", str(tmp_path / "cache"))
    result = CliRunner().invoke(cli, ["analyze", "sim:phi=0.72,stress=10,strain=0.02,n=100,seed=3", "--metric",
                                      "edges", "--out", str(tmp_path / "res"), "--quiet"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "res" / "summary.json").read_text())
    assert summary["source"]["format"] == "refsim" and summary["n_frames"] == 3
    assert summary["observables"]["viscosity"]["mean"] > 1.0


def test_a_jammed_run_keeps_its_frames(tmp_path):
    """Shear jamming is a result: the frames before the jam form a complete file that says so."""
    from reference_sim import JammedError

    # a window of 200 steps that must each advance the strain by 1: the run stalls at step 200
    spec = small_spec(strain=1.0, overrides={"stall_steps": 200, "stall_strain_per_step": 1.0})
    out = tmp_path / "jam.h5md"
    with pytest.raises(JammedError, match="stalled"):
        run_to_h5md(spec, out)
    traj = H5MDTrajectory(out)
    assert len(traj) >= 1 and "stalled" in traj.metadata["jammed"]
    assert not checkpoint_path(out).exists()


def test_simulate_reports_a_jam(tmp_path):
    result = CliRunner().invoke(cli, ["simulate", "--phi", "0.72", "--n", "100", "--stress", "10", "--strain", "1",
                                      "--set", "stall_steps=200", "--set", "stall_strain_per_step=1", "--out",
                                      str(tmp_path / "j.h5md"), "--quiet"])
    assert result.exit_code == 1 and "stalled" in result.output and "frames up to the jam" in result.output
