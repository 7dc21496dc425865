"""Simulation3D with LF-DEM's explicit Euler scheme (the default, implicit springs: test_integrators_3d.py): the
monolayer limit against the 2D model, a short sheared run with frictional contacts, checkpoints, Lees-Edwards
invariance, load balance and the guards. The long run is under ``-m slow``."""

from __future__ import annotations

import numpy as np
import pytest

CASE_E = "D2N500VF0.76Bidi1.4_0.5Square_1_.dat"


def params(**kw):
    from reference_sim import Params

    return Params.preset("paper", **{"control": "stress", "target": 10.0, "integrator": "euler", **kw})


@pytest.fixture(scope="module")
def sheared():
    """N = 100 spheres at phi 0.55, sigma 10, sheared to strain 0.12 (frictional contacts form from about 0.04)."""
    from reference_sim import Simulation3D, random_configuration_3d

    sim = Simulation3D(random_configuration_3d(100, 0.55, seed=4), params())
    return sim, list(sim.run(strain=0.12, output_strain=0.03))


def monolayer(cfg2d, lz=10.0):
    from reference_sim import Configuration3D

    return Configuration3D(np.column_stack([cfg2d.positions, np.full(cfg2d.n, 0.5 * lz)]), cfg2d.radii, cfg2d.lx,
                           cfg2d.ly, lz, cfg2d.shear_offset)


def as_2d(stress3, lz, gamma):
    """A monolayer's 3D printed stress (per volume, solvent included) as the 2D model's (per area)."""
    s = (np.asarray(stress3)[[0, 1, 2]] - [0.0, gamma, 0.0]) * lz
    return s + [0.0, gamma, 0.0]


def test_monolayer_is_the_2d_model_step_for_step(validation_dir):
    """Spheres in one plane: every unknown out of the plane decouples, so the 3D model must reproduce the
    (LF-DEM-verified) 2D one, here through 145 Euler steps of oracle case e under rate control, during which
    31 frictional contacts form. The stress is per volume in 3D and per area in 2D."""
    from reference_sim import Simulation, Simulation3D, read_lfdem_config

    cfg = read_lfdem_config(validation_dir / CASE_E)
    p = params(control="rate", target=1.0, repulsive_length=0.05)
    flat, deep = Simulation(cfg, p), Simulation3D(monolayer(cfg), p)
    for strain in (0.0, 0.05):
        flat.advance_to(strain)
        deep.advance_to(strain)
        e2, e3 = flat.evaluate(), deep.evaluate()
        for key in ("stress_hydro", "stress_repulsion", "stress_contact", "stress"):
            gamma = 1.0 if key in ("stress_hydro", "stress") else 0.0
            assert np.allclose(as_2d(e3[key], 10.0, gamma), e2[key], rtol=1e-6, atol=1e-7), key
            assert np.all(e3[key][3:] == 0.0)
        assert e3["contacts"] == e2["contacts"]
        assert np.allclose(e3["velocities"][:, :2], e2["velocities"], rtol=1e-5, atol=1e-5)
        assert np.allclose(e3["angular_velocities"][:, 2], e2["angular_velocities"], rtol=1e-5, atol=1e-5)
        assert np.all(e3["angular_velocities"][:, :2] == 0.0) and np.all(e3["velocities"][:, 2] == 0.0)
    assert deep.step == flat.step == 145 and e3["contacts"]["total"] == 31
    assert np.allclose(deep.pos[:, :2], flat.pos, rtol=0, atol=1e-6)


def test_short_sheared_run_is_stable_and_frictional(sheared):
    sim, snaps = sheared
    assert [round(s.strain, 12) for s in snaps] == [0.0, 0.03, 0.06, 0.09, 0.12]
    for s in snaps:
        assert np.all(np.isfinite(s.positions)) and np.all(np.isfinite(s.stress))
        assert np.all((s.positions >= 0) & (s.positions < [s.lx, s.ly, s.lz]))
        assert s.stress[1] == pytest.approx(10.0, rel=1e-9)  # stress control holds sigma_xy exactly
        assert np.allclose(sum(s.stress_groups.values()), s.stress, rtol=1e-12, atol=1e-12)
        assert s.viscosity == pytest.approx(s.stress[1] / s.shear_rate)
        assert s.max_overlap < 0.1
        assert s.pressure == pytest.approx(-(s.stress[0] + s.stress[2] + s.stress[5]) / 3)
        assert s.n2 == pytest.approx(s.stress[2] - s.stress[5])
    last = snaps[-1]
    assert last.contact_counts["total"] > 5 and last.contact_counts["sliding"] > 0
    assert last.velocities.shape == last.angular_velocities.shape == (100, 3)
    assert last.tangential_force.shape == (last.contact_counts["total"], 3)
    ft = np.linalg.norm(last.tangential_force, axis=1)
    assert np.all(ft <= last.normal_force * (1 + 1e-9))  # Coulomb with mu = 1
    sliding = last.contact_state == 3
    assert np.allclose(ft[sliding], last.normal_force[sliding], rtol=1e-9)  # sliding: on the bound
    assert last.extra["interacting_pairs"] > 0 and sim.stats["factorizations"] > 0


def test_checkpoint_resume_is_bit_for_bit(tmp_path, sheared):
    from reference_sim import Simulation3D, load_checkpoint

    sim, _ = sheared
    sim.save_checkpoint(tmp_path / "ck.npz")
    back = load_checkpoint(tmp_path / "ck.npz")
    assert isinstance(back, Simulation3D) and back.strain == sim.strain and back.step == sim.step
    ahead = list(sim.run(strain=0.02, output_strain=0.01))
    again = list(back.run(strain=0.02, output_strain=0.01))
    for a, b in zip(ahead, again, strict=True):
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.stress, b.stress)
        assert np.array_equal(a.tangential_force, b.tangential_force)
        assert np.array_equal(a.contact_state, b.contact_state)
    assert back.stats == sim.stats


def test_lees_edwards_shift_through_the_boundary_changes_nothing(sheared):
    """Moving every sphere up by s, through the sheared boundary (x -= D on the way), and along z is the same
    suspension: the same stresses and rate, to round-off."""
    from reference_sim import Configuration3D, Simulation3D

    sim, _ = sheared
    cfg = sim.configuration()
    pos = cfg.positions + [0.0, 0.45 * cfg.ly, 3.3]
    over = pos[:, 1] >= cfg.ly
    pos[over] -= [cfg.shear_offset, cfg.ly, 0.0]
    moved = Configuration3D(pos, cfg.radii, cfg.lx, cfg.ly, cfg.lz, cfg.shear_offset)
    p = params(control="rate", target=1.0)
    e0 = Simulation3D(cfg, p).evaluate()
    e1 = Simulation3D(moved, p).evaluate()
    for key in ("stress", "stress_hydro", "stress_repulsion", "stress_contact"):
        assert np.allclose(e0[key], e1[key], rtol=1e-8, atol=1e-10), key
    assert 0 < np.sum(over) < cfg.n


def test_pair_loads_balance(sheared):
    """Every load group's forces sum to zero (pair forces are equal and opposite)."""
    from reference_sim.forces_3d import loads_3d

    sim, _ = sheared
    fl = np.zeros((4, 6 * sim.n))
    loads_3d(sim.radii, sim.pi, sim.pj, sim.nvec, sim.rr, sim.pc, sim.mode, sim.frep, sim.fspring, fl)
    forces = fl.reshape(4, sim.n, 6)[:, :, :3]
    assert np.all(np.abs(forces).max(axis=(1, 2)) > 0)  # all four groups act in this state
    assert np.allclose(forces.sum(axis=1), 0.0, atol=1e-9)


def test_guards():
    from reference_sim import Configuration3D, Simulation3D, random_configuration_3d

    cfg = random_configuration_3d(100, 0.5, seed=1)
    with pytest.raises(ValueError, match="2D only"):
        Simulation3D(cfg, params(kn_mode="adaptive"))
    small = Configuration3D(cfg.positions[:4] * 0.4, cfg.radii[:4], 5.0, 5.0, 5.0)
    with pytest.raises(ValueError, match="too small"):
        Simulation3D(small, params())


def test_overlap_guard_names_step_and_cause():
    from reference_sim import Configuration3D, Simulation3D, SimulationError

    pos = np.array([[10.0, 10.0, 10.0], [11.9, 10.0, 10.0], [10.0, 14.0, 10.0]])
    cfg = Configuration3D(pos, np.ones(3), 20.0, 20.0, 20.0)
    sim = Simulation3D(cfg, params(max_overlap=0.05))
    with pytest.raises(SimulationError, match="overlap") as info:
        sim.advance_to(0.1)
    assert info.value.reason == "overlap" and info.value.step >= 0


def test_dense_high_stress_start_is_stable():
    """phi 0.62 (near random close packing) at sigma 100: within strain 0.06 more than 40 contacts form on 100
    spheres, and the overlaps stay below 0.1 a."""
    from reference_sim import Simulation3D, random_configuration_3d

    sim = Simulation3D(random_configuration_3d(100, 0.62, seed=2), params(target=100.0))
    snaps = list(sim.run(strain=0.06, output_strain=0.02))
    for s in snaps:
        assert np.all(np.isfinite(s.stress)) and s.stress[1] == pytest.approx(100.0, rel=1e-9)
        assert s.max_overlap < 0.1
    assert snaps[-1].contact_counts["total"] > 40


def test_stall_and_jam_rate_stop_the_run():
    from reference_sim import JammedError, Simulation3D, random_configuration_3d

    cfg = random_configuration_3d(100, 0.5, seed=1)
    stalled = Simulation3D(cfg, params(stall_steps=50, stall_strain_per_step=1.0))
    with pytest.raises(JammedError, match="stalled") as info:
        stalled.advance_to(1.0)
    assert info.value.step == 50
    with pytest.raises(JammedError, match="jammed") as info:
        Simulation3D(cfg, params(jam_rate=1e9)).advance_to(1.0)
    assert info.value.step == 0
