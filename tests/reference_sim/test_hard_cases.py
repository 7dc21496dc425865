"""Numerically hard situations: each must run or stop with a clear SimulationError, never crash or hang."""

from __future__ import annotations

import math

import numpy as np
import pytest


def params(**kw):
    from reference_sim import Params

    return Params.preset("lfdem", **kw)


def pair_config(gap, a1=1.0, a2=1.0, box=40.0, angle=0.4):
    from reference_sim import Configuration

    r = (a1 + a2) * (1.0 + gap / 2.0)
    c = np.array([box / 2, box / 2])
    n = np.array([math.cos(angle), math.sin(angle)])
    return Configuration(np.array([c - 0.5 * r * n, c + 0.5 * r * n]), np.array([a1, a2]), box, box)


@pytest.mark.parametrize("gap", [1e-3, 1e-9, 1e-15, 0.0, -1e-9, -1e-3])
def test_gap_to_zero_stays_spd_and_finite(gap):
    from reference_sim import Simulation
    from reference_sim.solver import BlockCholesky

    sim = Simulation(pair_config(gap), params(control="rate", target=1.0))
    ch = BlockCholesky(sim.n, sim.pi, sim.pj)
    from reference_sim.resistance import assemble

    assemble(sim.radii, 1.0, sim.pi, sim.pj, sim.nvec, sim.pc, sim.mode, ch.iperm, ch.slot, ch.trans, ch.diag, ch.off)
    assert ch.factor()
    assert np.isfinite(ch.diag).all() and np.isfinite(ch.off).all() and np.isfinite(ch.dinv).all()
    ev = sim.evaluate()
    assert np.isfinite(ev["stress"]).all() and np.isfinite(ev["velocities"]).all()
    snaps = list(sim.run(strain=0.01, output_strain=0.01))
    assert np.isfinite(snaps[-1].stress).all()


def test_overlapping_start_configuration_relaxes():
    """Compress an overlap-free packing by 1.5 %: it starts with overlaps up to about 0.03 a, which the
    springs and the repulsion remove without error."""
    from reference_sim import Configuration, Simulation, random_configuration

    base = random_configuration(100, 0.74, seed=3)
    s = 0.985
    cfg = Configuration(base.positions * s, base.radii, base.lx * s, base.ly * s)
    sim = Simulation(cfg, params(control="rate", target=0.1))
    first = sim.evaluate()
    assert first["contacts"]["total"] >= 3
    assert 0.005 < first["max_overlap"] < 0.1
    last = None
    for last in sim.run(strain=0.01, output_strain=0.005):
        assert np.isfinite(last.stress).all()
    assert last.max_overlap < first["max_overlap"]


def test_stiff_contacts():
    from reference_sim import Simulation, random_configuration

    sim = Simulation(random_configuration(100, 0.78, seed=5), params(control="stress", target=50.0, kn=1e6))
    last = None
    for last in sim.run(strain=0.03, output_strain=0.01):
        assert np.isfinite(last.stress).all()
    assert last.contact_counts["total"] > 0
    assert last.max_overlap < 1e-3  # 1e6 springs: tiny overlaps


def test_particle_without_neighbours():
    """A lone disc only feels the one-body drag: zero non-affine motion, spin -gamma/2."""
    from reference_sim import Configuration, Simulation

    cfg = Configuration(np.array([[5.0, 5.0], [20.0, 15.0]]), np.array([1.0, 1.4]), 30.0, 30.0)
    sim = Simulation(cfg, params(control="rate", target=2.0))
    ev = sim.evaluate()
    assert ev["interacting_pairs"] == 0
    assert np.allclose(ev["velocities"], [[2.0 * 5.0, 0.0], [2.0 * 15.0, 0.0]])
    assert np.allclose(ev["angular_velocities"], -1.0)
    assert ev["viscosity"] == pytest.approx(1.0)  # the solvent only
    snaps = list(sim.run(strain=0.01, output_strain=0.01))
    assert snaps[-1].positions[0, 0] == pytest.approx(5.0 + 0.01 * 5.0, rel=1e-12)
    # a lone particle under stress control: the rate is target / 1 (solvent only)
    sim2 = Simulation(cfg, params(control="stress", target=3.0))
    assert sim2.evaluate()["shear_rate"] == pytest.approx(3.0)


def _dense_high_stress(n, strain):
    """Largest overlap, last frame and the JammedError (or None) of a phi 0.79, sigma = 100 run."""
    from reference_sim import JammedError, Simulation, random_configuration

    sim = Simulation(random_configuration(n, 0.79, seed=11), params(control="stress", target=100.0))
    worst = 0.0
    try:
        for snap in sim.run(strain=strain, output_strain=0.01):
            assert np.isfinite(snap.stress).all() and np.isfinite(snap.velocities).all()
            # no sign test on the rate: when the loaded contact network alone carries more than the
            # target stress, the rate is transiently negative (elastic recoil), as in LF-DEM
            assert np.isfinite(snap.shear_rate)
            worst = max(worst, snap.max_overlap)
    except JammedError as exc:
        return worst, snap, exc
    return worst, snap, None


def test_phi079_sigma100_short():
    worst, snap, jammed = _dense_high_stress(100, 0.06)
    assert jammed is None
    assert worst < 0.05  # kn = 1e4: overlaps stay a few per cent of a
    assert snap.contact_counts["total"] > 5


@pytest.mark.slow
def test_phi079_sigma100_long():
    """N = 500 shear-jams near strain 0.3-0.5 (where exactly depends on round-off: the flow is
    chaotic). The rate crawls around 0, transiently negative, under the fixed stress, as the phi
    0.79, sigma = 30 sweep point does at strain 1.4; the stall detector stops it with a JammedError
    after bounded overlaps and finite frames, never a hang or a blow-up."""
    worst, snap, jammed = _dense_high_stress(500, 0.5)
    assert worst < 0.1
    assert snap.stress[1] == pytest.approx(100.0, rel=1e-6)  # the target is held, whatever the rate
    assert abs(snap.viscosity) > 100
    if jammed is not None:
        assert jammed.reason == "strain increment" and jammed.strain > 0.1
        assert jammed.strain >= snap.strain


def test_low_stress_repulsion_dominated():
    """sigma = 0.01: the repulsive structure carries most of the stress, the rate is tiny (and may be
    transiently negative at the start); the run proceeds without contacts."""
    from reference_sim import Simulation, random_configuration

    sim = Simulation(random_configuration(100, 0.70, seed=3), params(control="stress", target=0.01,
                                                                      repulsive_length=0.02))
    snaps = list(sim.run(strain=0.002, output_strain=0.001))
    last = snaps[-1]
    assert last.strain == pytest.approx(0.002)
    assert 0 < last.shear_rate < 1e-3
    assert last.contact_counts["total"] == 0


def test_jamming_negative_rate_is_reported_not_hanging():
    """A target the contact/repulsion network cannot balance: the rate stays <= 0 and the run stops."""
    from reference_sim import JammedError, Simulation, random_configuration

    sim = Simulation(random_configuration(100, 0.76, seed=1), params(control="stress", target=-1.0,
                                                                      stall_steps=200))
    with pytest.raises(JammedError, match="stalled") as err:
        for _ in sim.run(strain=0.1, output_strain=0.01):
            pass
    assert err.value.step >= 200 and err.value.reason == "strain increment"


def test_jam_rate_stops_immediately():
    from reference_sim import JammedError, Simulation, random_configuration

    sim = Simulation(random_configuration(100, 0.70, seed=3), params(control="stress", target=0.01, jam_rate=0.0))
    with pytest.raises(JammedError, match="jammed: shear rate") as err:
        list(sim.run(strain=0.01))
    assert err.value.step == 0 and "strain 0" in str(err.value)


def test_blow_up_guard_names_step_and_cause():
    from reference_sim import Simulation, SimulationError, random_configuration

    sim = Simulation(random_configuration(100, 0.79, seed=2), params(control="stress", target=100.0,
                                                                      max_overlap=1e-4))
    with pytest.raises(SimulationError, match="overlap") as err:
        list(sim.run(strain=0.5))
    assert err.value.reason == "overlap" and err.value.step > 0


def test_many_particles_crossing_the_sheared_boundary():
    """Move the Lees-Edwards boundary through the densest row of particle centres: many particles cross it
    back and forth, and the dynamics is the same as in the unshifted system (a pure translation)."""
    from reference_sim import Configuration, Simulation, random_configuration

    base = random_configuration(100, 0.72, seed=6)
    ys = np.sort(base.positions[:, 1])
    counts = [np.sum(np.abs(ys - y) < 0.3) for y in ys]
    y_star = ys[int(np.argmax(counts))]
    pos = base.positions.copy()
    pos[:, 1] = (pos[:, 1] - y_star) % base.ly  # the uniform flow change gamma*dy is a Galilean shift
    moved = Configuration(pos, base.radii, base.lx, base.ly)
    p = params(control="rate", target=1.0, solver_tol=1e-12)
    a = Simulation(base, p)
    b = Simulation(moved, p)
    crossings = 0
    prev_y = b.pos[:, 1].copy()
    for sa, sb in zip(a.run(strain=0.4, output_strain=0.002), b.run(strain=0.4, output_strain=0.002),
                      strict=True):
        assert sb.viscosity == pytest.approx(sa.viscosity, rel=1e-7)
        assert np.allclose(sb.stress, sa.stress, rtol=1e-7, atol=1e-9)
        assert sb.min_gap == pytest.approx(sa.min_gap, rel=1e-7)
        crossings += int(np.sum(np.abs(sb.positions[:, 1] - prev_y) > 0.5 * base.ly))
        prev_y = sb.positions[:, 1].copy()
    assert crossings >= 3


@pytest.mark.parametrize("disp_max", [0.011, 0.1, 0.5])
def test_huge_step_is_refused_with_the_limit(disp_max):
    """A step of 0.02 a (twice the limit) already gave negative viscosities at phi 0.76 in 2D, 0.1-0.5 a overlaps
    of 0.2 a and ten steps per half strain: such runs are refused, naming the limit, not run into garbage."""
    with pytest.raises(ValueError, match=r"disp_max .* too large.*0\.01 a here"):
        params(control="stress", target=10.0, disp_max=disp_max)
    # the limit follows the Debye length: the paper's lambda_D = 0.02 allows 0.004 a
    with pytest.raises(ValueError, match=r"0\.004 a here"):
        params(control="stress", target=10.0, disp_max=0.005, repulsive_length=0.02)
    # Euler's is half as long
    with pytest.raises(ValueError, match=r"a tenth of the repulsion's decay length \(euler\).*0\.005 a here"):
        params(control="stress", target=10.0, disp_max=0.006, integrator="euler")


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("integrator,disp_max", [("implicit_springs", 0.01), ("euler", 0.005)])
def test_largest_allowed_step_stays_physical(dim, integrator, disp_max):
    """At the largest allowed step (implicit springs 0.01 a, ten times the default; Euler 0.005 a) dense runs
    stay physical: positive viscosity at every output, small overlaps, finite state (measured: overlaps
    0.001-0.004 a, 700-3200 steps). Euler at 0.01 a gave a negative shear rate at an output in 1-2 of 8 seeds."""
    from reference_sim import Simulation, Simulation3D, random_configuration, random_configuration_3d

    make, sim_class, phi = ((random_configuration, Simulation, 0.76) if dim == 2
                            else (random_configuration_3d, Simulation3D, 0.55))
    sim = sim_class(make(n=100, phi=phi, seed=3), params(control="stress", target=10.0, disp_max=disp_max,
                                                           integrator=integrator))
    snaps = list(sim.run(strain=0.3, output_strain=0.05))
    assert all(s.viscosity > 0.0 and math.isfinite(s.viscosity) for s in snaps)
    assert max(s.max_overlap for s in snaps) < 0.01
    assert np.all(np.isfinite(sim.pos))


def test_tiny_step_moves_continuously():
    """disp_max 1e-6 (a thousandth of the default): 300 steps move no particle further than 300 disp_max beyond
    the affine flow, the viscosity changes continuously, and the stall detector does not mistake it for jamming."""
    from reference_sim import Simulation, random_configuration
    from reference_sim import integrator as itg

    sim = Simulation(random_configuration(n=100, phi=0.76, seed=3), params(control="stress", target=10.0))
    sim.advance_to(0.05)
    before = sim.evaluate()["viscosity"]
    sim.params = sim.params.replace(disp_max=1e-6, stall_steps=100)
    disp0 = sim.disp.copy()
    status = sim._advance(1.0, max_steps=300)
    assert status not in (itg.ST_STALLED, itg.ST_JAMMED, itg.ST_NONFINITE, itg.ST_OVERLAP)
    assert sim.step > 0 and sim.strain > 0.05
    moved = np.sqrt(np.sum((sim.disp - disp0) ** 2, axis=1))
    assert moved.max() <= 300 * 1e-6 * (1 + 1e-9)
    assert sim.evaluate()["viscosity"] == pytest.approx(before, rel=1e-2)
