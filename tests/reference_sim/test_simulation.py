"""Simulation API: snapshots, checkpoints (bit-for-bit resume), stiffness modes, cheap import."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest


def make(control="stress", target=20.0, n=100, phi=0.78, seed=2, **kw):
    from reference_sim import Params, Simulation, random_configuration

    return Simulation(random_configuration(n, phi, seed=seed), Params.preset("paper", control=control,
                                                                            target=target, **kw))


def test_snapshot_fields_and_units():
    sim = make()
    snaps = list(sim.run(strain=0.05, output_strain=0.01))
    assert [round(s.strain, 12) for s in snaps] == [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]
    s = snaps[-1]
    assert s.positions.shape == (100, 2) and s.velocities.shape == (100, 2)
    assert np.all((s.positions >= 0) & (s.positions < [s.lx, s.ly]))
    assert 0.0 <= s.shear_offset < s.lx
    assert s.stress[1] == pytest.approx(20.0, rel=1e-9)  # stress control hits the target exactly
    assert s.viscosity == pytest.approx(s.stress[1] / s.shear_rate)
    assert sum(s.viscosity_groups.values()) == pytest.approx(s.viscosity, rel=1e-12)
    assert np.allclose(sum(s.stress_groups.values()), s.stress)
    m = s.contact_pairs.shape[0]
    assert m == s.contact_counts["total"] > 0
    assert np.all(s.contact_pairs[:, 0] < s.contact_pairs[:, 1])
    assert s.normal_force.shape == (m,) and s.tangential_force.shape == (m, 2)
    assert set(np.unique(s.contact_state)) <= {2, 3}
    ft = np.hypot(s.tangential_force[:, 0], s.tangential_force[:, 1])
    assert np.all(ft <= 1.0 * s.normal_force * (1 + 1e-9))  # Coulomb with mu = 1
    assert s.pressure == pytest.approx(-(s.stress[0] + s.stress[2]) / 3)
    assert s.n_steps > 0 and s.step == sum(x.n_steps for x in snaps)


@pytest.mark.parametrize("start", [1.7000000000000002, 1.6999999999999997])
def test_output_schedule_has_no_rounding_frames(start):
    """From a start a few ulps off a multiple (as a resumed run has), the frames are the multiples and the end:
    1.7 + 0.02 = 1.7200000000000002 once gave a frame at 1.72 and another 2e-16 later."""
    sim = make(control="rate", target=1.0, n=20, phi=0.5)
    sim.advance_to(start)
    strains = [s.strain for s in sim.run(strain=0.02, output_strain=0.002)]
    assert len(strains) == 11
    assert np.diff(strains) == pytest.approx(np.full(10, 0.002), rel=1e-6)
    assert strains[-1] == start + 0.02


def test_rate_control_keeps_rate():
    sim = make(control="rate", target=0.5)
    for s in sim.run(strain=0.02, output_strain=0.01):
        assert s.shear_rate == 0.5


def test_checkpoint_resume_is_bit_for_bit(tmp_path):
    sim = make()
    ref = []
    for s in sim.run(strain=0.06, output_strain=0.01):
        if abs(s.strain - 0.03) < 1e-12:
            sim.save_checkpoint(tmp_path / "ck.npz")
        ref.append(s)
    from reference_sim import Simulation

    back = Simulation.load_checkpoint(tmp_path / "ck.npz")
    assert back.strain == pytest.approx(0.03, abs=1e-15)
    resumed = list(back.run(strain=0.03, output_strain=0.01))
    assert len(resumed) == 4
    for a, b in zip(ref[3:], resumed, strict=True):
        assert a.strain == b.strain and a.step == b.step and a.time == b.time
        assert np.array_equal(a.positions, b.positions)
        assert np.array_equal(a.stress, b.stress)
        assert np.array_equal(a.tangential_force, b.tangential_force)
        assert np.array_equal(a.contact_state, b.contact_state)
    assert not list(tmp_path.glob("*.tmp"))  # the atomic write left no temp file


@pytest.mark.parametrize("drop", ["interacting", "far"])
def test_rebuild_that_loses_an_interacting_pair_is_an_error(drop):
    """A new neighbour list without a pair that interacts (lubrication or contact) stops the run with the cause
    (the skin bookkeeping failed); one without only a non-interacting candidate carries on, the other pairs'
    state kept."""
    from reference_sim import SimulationError

    sim = make()
    sim.advance_to(0.01)
    victim = int(np.flatnonzero(sim.mode != 0 if drop == "interacting" else sim.mode == 0)[0])
    lost = (int(sim.pi[victim]), int(sim.pj[victim]))
    before = {(int(i), int(j)): int(m) for i, j, m in zip(sim.pi, sim.pj, sim.mode)}
    find = sim._find_pairs

    def without_victim(*args):
        pi, pj = find(*args)
        keep = ~((pi == lost[0]) & (pj == lost[1]))
        return pi[keep], pj[keep]

    sim._find_pairs = without_victim
    if drop == "interacting":
        with pytest.raises(SimulationError, match="lost an interacting pair"):
            sim._rebuild()
        return
    sim._rebuild()
    assert lost not in set(zip(sim.pi.tolist(), sim.pj.tolist()))
    assert all(before[(int(i), int(j))] == int(m) for i, j, m in zip(sim.pi, sim.pj, sim.mode))


def test_stiffness_modes():
    from reference_sim import Params

    p = Params.preset("paper", control="stress", target=30.0, kn_mode="proportional", kn_per_stress=500.0)
    assert p.kn_initial == 15000.0
    with pytest.raises(ValueError, match="proportional"):
        Params(control="rate", kn_mode="proportional")
    sim = make(target=50.0, kn=300.0, kn_mode="adaptive", overlap_normal_target=0.01)
    kns = [s.kn for s in sim.run(strain=0.08, output_strain=0.01)]
    assert kns[0] == 300.0 and kns[-1] > 300.0  # soft springs overlapped beyond 0.01 a: kn was raised
    # one adaptation per output: unchanged, a gentle decrease (x 0.95, not below kn_min) or a
    # raise after an overshoot by 1.1 seen/target > 1.1, at most x 4
    steps = np.array(kns[1:]) / np.array(kns[:-1])
    kept = np.isclose(steps, 1.0, rtol=1e-12, atol=0)
    lowered = np.isclose(steps, 0.95, rtol=1e-12, atol=0) | np.isclose(np.array(kns[1:]), 100.0)
    raised = (steps > 1.1) & (steps <= 4.0)
    assert np.all(kept | lowered | raised), steps
    assert raised.any()


def test_presets():
    from reference_sim import Params

    assert Params.preset("lfdem").repulsive_length == 0.05
    paper = Params.preset("paper", phi=0.76, control="stress", target=10.0)
    assert paper.repulsive_length == 0.02 and paper.mu == 1.0 and paper.kn == 1e4 and paper.phi == 0.76
    with pytest.raises(ValueError):
        Params.preset("nope")


def test_import_is_cheap_and_independent():
    code = ("import sys, reference_sim; assert 'numba' not in sys.modules, 'numba imported eagerly'; "
            "assert not any(m.startswith(('cfntool', 'h5py')) for m in sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)
