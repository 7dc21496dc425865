"""Checkpoints written by older versions of reference_sim (tests/fixtures/reference_sim: 2D version 5, 3D version
1, whose state layout differs) load and resume exactly as the code that wrote them did."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "reference_sim"


@pytest.mark.parametrize("name,kind", [("2d_v5", "Simulation"), ("3d_v1", "Simulation3D")])
def test_old_checkpoint_resumes_bit_for_bit(name, kind, tmp_path):
    from reference_sim import load_checkpoint

    sim = load_checkpoint(FIXTURES / f"checkpoint_{name}.npz")
    assert type(sim).__name__ == kind
    assert sim.params.preconditioner == "thinned"  # written before the incomplete factor: resumed as it ran
    assert sim.params.restick is False  # and before re-sticking
    assert sim.params.dt_sliding == "current"  # and with the sliding speed in the dt rule
    snaps = list(sim.run(strain=0.01, output_strain=0.005))
    with np.load(FIXTURES / f"checkpoint_{name}_continued.npz") as ref:
        assert np.array_equal(ref["strain"], [s.strain for s in snaps])
        assert np.array_equal(ref["step"], [s.step for s in snaps])
        assert np.array_equal(ref["time"], [s.time for s in snaps])
        assert np.array_equal(ref["positions"], np.stack([s.positions for s in snaps]))
        assert np.array_equal(ref["stress"], np.stack([s.stress for s in snaps]))
        assert np.array_equal(ref["tangential_force"], np.concatenate([s.tangential_force for s in snaps]))
        assert np.array_equal(ref["stats"], list(sim.stats.values()))
    # saved again, it is the current version and still the same simulation
    sim.save_checkpoint(tmp_path / "again.npz")
    back = load_checkpoint(tmp_path / "again.npz")
    assert back.step == sim.step and np.array_equal(back.sv, sim.sv) and np.array_equal(back.iv, sim.iv)


def test_checkpoint_of_the_other_dimension_or_an_unknown_version_is_refused(tmp_path):
    import json

    from reference_sim import Simulation, Simulation3D

    with pytest.raises(ValueError, match="not a 2D reference_sim checkpoint"):
        Simulation.load_checkpoint(FIXTURES / "checkpoint_3d_v1.npz")
    with pytest.raises(ValueError, match="not a 3D reference_sim checkpoint"):
        Simulation3D.load_checkpoint(FIXTURES / "checkpoint_2d_v5.npz")
    with np.load(FIXTURES / "checkpoint_2d_v5.npz") as f:
        data = {k: f[k] for k in f.files}
    meta = json.loads(str(data["meta"]))
    data["meta"] = np.array(json.dumps({**meta, "version": 4}))
    np.savez(tmp_path / "v4.npz", **data)
    with pytest.raises(ValueError, match="version 4"):
        Simulation.load_checkpoint(tmp_path / "v4.npz")


def test_checkpoint_from_before_spring_theta_resumes_at_theta_1(tmp_path):
    """A checkpoint written before Params.spring_theta existed ran its implicit springs at the step's end
    (theta = 1): it resumes so, not at the later default."""
    import json

    from reference_sim import Params, Simulation

    with np.load(FIXTURES / "checkpoint_2d_v5.npz", allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    meta = json.loads(str(data["meta"]))
    del meta["params"]["spring_theta"]
    data["meta"] = np.array(json.dumps(meta))
    path = tmp_path / "before_theta.npz"
    np.savez(path, **data)
    assert Params().spring_theta != 1.0
    assert Simulation.load_checkpoint(path).params.spring_theta == 1.0


@pytest.mark.parametrize("version,integrator,tol", [(6, "implicit_springs", 1e-3), (7, "implicit_springs", 3e-3),
                                                     (6, "euler", 1e-6)])
def test_checkpoint_resumes_at_the_pcg_tolerance_it_ran_at(version, integrator, tol, tmp_path):
    """An unset solver_tol under 2D implicit springs meant 1e-3 up to version 6 and 3e-3 since: a version-6
    checkpoint resumes at 1e-3, not at the later default; Euler's 1e-6 never changed."""
    import json

    from reference_sim import Params, Simulation, random_configuration

    sim = Simulation(random_configuration(30, 0.8, seed=5), Params.preset("lfdem", control="stress", target=10.0,
                                                                             integrator=integrator))
    sim.advance_to(0.002)
    path = tmp_path / "now.npz"
    sim.save_checkpoint(path)
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    meta = json.loads(str(data["meta"]))
    assert meta["version"] == 7 and meta["params"]["solver_tol"] is None
    data["meta"] = np.array(json.dumps({**meta, "version": version}))
    np.savez(path, **data)
    assert Simulation.load_checkpoint(path).params.pcg_tol_for(2) == tol
