"""The two time-stepping schemes: LF-DEM's explicit Euler and the default with linearly implicit contact springs."""

from __future__ import annotations

import numpy as np
import pytest


def _contact_rich(integrator: str, **kw):
    """N = 150 at phi 0.78, sigma = 10, sheared to strain 0.1 (about 100 contacts, 1.4 per particle)."""
    from reference_sim import Params, Simulation, random_configuration

    sim = Simulation(random_configuration(150, 0.78, seed=4),
                     Params.preset("lfdem", control="stress", target=10.0, integrator=integrator, **kw))
    sim.advance_to(0.1)
    assert sim.evaluate()["contacts"]["total"] > 80
    return sim


def _steps(sim, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Time step lengths of ``count`` single steps, and the step length each one's matrix was built for."""
    from reference_sim import integrator as itg

    dts, assumed = [], []
    for _ in range(count):
        assumed.append(float(sim.sv[itg.V_DTA]))
        t = sim.time
        status = sim._advance(1e9, max_steps=1)
        if status == itg.ST_REBUILD:
            sim._rebuild()
        dts.append(sim.time - t)
    return np.array(dts), np.array(assumed)


def test_euler_steps_alternate_and_implicit_springs_do_not():
    """Under explicit Euler the static contacts' tangential stretch flips every step at the stability limit, and
    the dt rule follows it (long and short steps in turn); with implicit springs the steps are smooth and about 3x
    longer (docs/reference_sim.md, "Time step")."""
    euler, _ = _steps(_contact_rich("euler"), 40)
    implicit, _ = _steps(_contact_rich("implicit_springs"), 40)
    ratio = lambda dt: np.median(np.abs(dt[1:] / dt[:-1] - 1.0))  # noqa: E731
    assert ratio(euler) > 0.1
    assert ratio(implicit) < 0.02
    assert np.median(implicit) > 2.5 * np.median(euler)


def test_implicit_steps_never_exceed_the_step_their_matrix_assumed():
    """dt <= the dt of the matrix (stability of the implicit springs), which grows by at most dt_growth a step."""
    sim = _contact_rich("implicit_springs", dt_growth=1.2)
    dts, assumed = _steps(sim, 60)
    assert np.all(assumed > 0.0)
    assert np.all(dts <= assumed * (1.0 + 1e-12))
    assert np.all(assumed[1:] <= 1.2 * assumed[:-1] * (1.0 + 1e-12))


def test_switching_scheme_mid_run_keeps_stepping():
    """Params may be replaced between runs (as the benchmarks do): Euler after implicit springs and back."""
    sim = _contact_rich("implicit_springs")
    for integrator in ("euler", "implicit_springs"):
        sim.params = sim.params.replace(integrator=integrator)
        strain = sim.strain
        sim.advance_to(strain + 0.002)
        assert sim.strain == strain + 0.002
        assert np.isfinite(sim.evaluate()["viscosity"])


def _rule_speeds(sim, frictional: np.ndarray) -> tuple[float, float, float]:
    """From the arrays after a step: its largest non-affine particle speed (from the PCG solution), its largest
    contact sliding speed |w| over the contacts ``frictional`` when it began (the relative surface velocities of
    its own velocities, before its pair update), and that maximum over the contacts frictional after the update
    (what LF-DEM's next dt takes; a contact that has just formed counts with the w of its last contact)."""
    from reference_sim import integrator as itg
    from reference_sim.forces import STATE_STATIC

    g = float(sim.sv[itg.V_GAMMA])
    per = 3 * (sim.DOF // 3)  # unknowns per particle: (Ux, Uy, Oz) in 2D, (U, Omega) in 3D
    u = np.stack([g * sim.qp[c::per] + sim.qi[c::per] for c in range(sim.DIM)], axis=1)
    w = np.linalg.norm(sim.wrel, axis=1)
    return (float(np.linalg.norm(u, axis=1).max()), float(w[frictional].max(initial=0.0)),
            float(w[sim.state >= STATE_STATIC].max(initial=0.0)))


def check_dt_rule(sim, steps: int) -> tuple[int, int]:
    """dt = disp_max / max(|U_na|, w) (and gamma dt <= disp_max; under implicit springs, at most the step the matrix
    was built for), recomputed from the arrays for ``steps`` single steps. ``current``: w of the step's own
    velocities; ``previous`` (LF-DEM, System::updateInteractions): the previous step's, over the contacts that
    survived its pair update or formed in it, which must change a quarter of the steps; ``none``: the step's own
    over the contacts that were static when it began (in these states a sliding contact is rarely the fastest:
    test_rule_speed). A contact that forms keeps the w of its last contact (LF-DEM's interaction keeps its
    relative_surface_velocity_sqnorm); a pair out of the interaction range has w = 0 (a new interaction). Returns
    how many contacts formed again with a w kept, and after how many steps one of those was the largest w of the
    contacts (the remembered sliding speed of 'previous')."""
    from reference_sim import integrator as itg
    from reference_sim.forces import MODE_NONE, STATE_STATIC

    disp_max = sim.params.disp_max
    rule = sim.params.dt_sliding_for(sim.DIM)
    implicit = sim.params.integrator == "implicit_springs"
    differs = reformed = decided = 0
    _, _, w_prev = _rule_speeds(sim, sim.state >= STATE_STATIC)
    for _ in range(steps):
        t = sim.time
        frictional = sim.state >= STATE_STATIC
        static = sim.state == STATE_STATIC
        w_before = sim.wrel.copy()
        dt_matrix = float(sim.sv[itg.V_DTA])
        status = sim._advance(1e9, max_steps=1)
        umax, w_now, w_kept = _rule_speeds(sim, frictional)
        w_static = float(np.linalg.norm(sim.wrel[static], axis=1).max(initial=0.0))
        w = {"current": w_now, "previous": w_prev, "none": w_static}[rule]
        rate_bound = disp_max / abs(float(sim.sv[itg.V_GAMMA]))
        expected = min(disp_max / max(umax, w), rate_bound)
        differs += abs(min(disp_max / max(umax, w_now), rate_bound) - expected) > 1e-3 * expected
        if implicit and dt_matrix > 0.0:
            expected = min(expected, dt_matrix)
        assert sim.time - t == pytest.approx(expected, rel=1e-12)
        formed = (sim.state >= STATE_STATIC) & ~frictional
        assert np.array_equal(sim.wrel[formed], w_before[formed])
        assert not sim.wrel[sim.mode == MODE_NONE].any()
        reformed += int(np.count_nonzero(np.abs(w_before[formed]).sum(axis=1) > 0.0))
        w_after = np.linalg.norm(sim.wrel, axis=1)
        others = (sim.state >= STATE_STATIC) & ~formed
        decided += bool(w_after[formed].max(initial=0.0) > w_after[others].max(initial=0.0))
        w_prev = w_kept
        if status == itg.ST_REBUILD:
            sim._rebuild()
    assert {"current": differs == 0, "previous": differs > steps // 4, "none": True}[rule], differs
    return reformed, decided


@pytest.mark.parametrize("scheme", [("euler", "current"), ("euler", "previous"), ("implicit_springs", "current"),
                                    ("implicit_springs", None)])
def test_dt_rule_takes_the_sliding_speed_of_the_step_it_is_asked_for(scheme):
    """40 steps of a contact-rich 2D state, each step's dt against the rule (unset under implicit springs: the
    sliding contacts left out)."""
    integrator, dt_sliding = scheme
    check_dt_rule(_contact_rich(integrator, dt_sliding=dt_sliding), 40)


def test_lfdem_dt_rule_counts_a_contact_that_forms_again_with_its_last_sliding_speed():
    """At sigma = 1 contacts break and form again within a few tens of steps (LF-DEM's own run of the N = 500
    oracle configuration: 1.3 formations a step, 99 % of them pairs that had touched before). LF-DEM's next dt
    takes a contact that has just formed at the sliding speed of its last contact, which its interaction keeps
    (Contact::incrementTangentialDisplacement, System::updateInteractions). Leaving it out, LF-DEM itself took 28 %
    fewer steps over strain 0-1.5, and cfntool's z over strain 1-11 was 0.153 instead of 0.211 (LF-DEM 0.200;
    docs/validation.md). Over 150 steps such a speed must often be the largest."""
    from reference_sim import Params, Simulation, random_configuration

    sim = Simulation(random_configuration(150, 0.76, seed=4),
                     Params.preset("lfdem", control="stress", target=1.0, integrator="euler", dt_sliding="previous"))
    sim.advance_to(0.3)
    reformed, decided = check_dt_rule(sim, 150)
    assert reformed > 10
    assert decided > 10


def test_rule_speed_takes_the_sliding_speed_it_is_asked_for():
    """The rule's speed for a sliding contact faster than any particle and any static contact, in each mode."""
    from reference_sim import integrator as itg

    prm = np.zeros(itg.N_PRM)
    sv = np.zeros(itg.N_SV)
    umax, w_static, w_sliding = 2.0, 1.0, 5.0
    for mode, wprev, expected in ((itg.SLIDING_CURRENT, 0.0, 5.0), (itg.SLIDING_NONE, 0.0, 2.0),
                                  (itg.SLIDING_PREVIOUS, 3.0, 3.0), (itg.SLIDING_PREVIOUS, -1.0, 5.0)):
        prm[itg.P_SLIDING], sv[itg.V_WPREV] = mode, wprev
        assert itg.rule_speed(umax, w_static, w_sliding, prm, sv) == expected
    prm[itg.P_SLIDING] = itg.SLIDING_NONE
    assert itg.rule_speed(0.5, w_static, w_sliding, prm, sv) == w_static  # static contacts still count
    assert np.isnan(itg.rule_speed(np.nan, w_static, w_sliding, prm, sv))


def test_dt_sliding_defaults_to_none_for_2d_implicit_springs_only():
    """Unset, the sliding contacts' speed is left out of the rule in 2D under implicit springs (their friction force
    does not depend on it) and kept in 3D and under Euler; a value given is used everywhere."""
    from reference_sim import Params

    assert Params().dt_sliding_for(2) == "none"
    assert Params().dt_sliding_for(3) == "current"
    assert Params(integrator="euler").dt_sliding_for(2) == "current"
    assert Params(dt_sliding="previous").dt_sliding_for(2) == "previous"
    assert Params(dt_sliding="current").dt_sliding_for(2) == "current"


@pytest.mark.parametrize("bad", [{"integrator": "rk4"}, {"dt_growth": 1.0}, {"dt_sliding": "next"},
                                 {"preconditioner": "ilu"}, {"precond_drop": -1.0}, {"restick": "yes"}])
def test_bad_scheme_parameters_are_rejected(bad):
    from reference_sim import Params

    with pytest.raises(ValueError, match=next(iter(bad))):
        Params(**bad)


def test_lfdem_dt_rule_takes_the_current_sliding_speed_once_after_an_output():
    """LF-DEM's output step (dt = 0) recomputes the sliding speed from the velocities at the output
    configuration, so with ``dt_sliding='previous'`` the first step after each output takes its own sliding speed
    and the lag resumes from the next one."""
    from reference_sim import integrator as itg
    from reference_sim.forces import STATE_STATIC

    sim = _contact_rich("euler", dt_sliding="previous")
    list(sim.run(strain=0.001, output_strain=0.001))
    assert sim.sv[itg.V_WPREV] < 0.0
    disp_max = sim.params.disp_max
    t = sim.time
    frictional = sim.state >= STATE_STATIC
    sim._advance(1e9, max_steps=1)
    umax, w_now, _ = _rule_speeds(sim, frictional)
    gamma = abs(float(sim.sv[itg.V_GAMMA]))
    assert sim.time - t == pytest.approx(min(disp_max / max(umax, w_now), disp_max / gamma), rel=1e-12)
    assert sim.sv[itg.V_WPREV] >= 0.0
    check_dt_rule(sim, 10)


def _coulomb_pair(dim: int):
    """Two overlapping particles (reduced gap -2e-5) whose contact slides along a tangent t, its stretch at the
    Coulomb bound; returns the simulation, t and the bound's stretch mu_d N / (kt abar)."""
    from reference_sim.forces import STATE_SLIDING

    if dim == 2:
        from tests.reference_sim.test_analytic import sim_of, two_discs

        cfg, n = two_discs(1.0, 1.4, -2e-5)
        t = np.array([-n[1], n[0]])
    else:
        from tests.reference_sim.test_analytic_3d import sim_of, two_spheres, unit

        n = unit(0.7, 1.1)
        t = np.cross(n, [0.3, -0.5, 0.8])
        t /= np.linalg.norm(t)
        cfg = two_spheres(1.0, 1.4, -2e-5, n)
    sim = sim_of(cfg)
    abar = 0.5 * float(sim.radii.sum())
    bound = sim.params.mu_d * sim.kn * abar * abar * 2e-5 / (sim.kt * abar)
    sim.xi[0] = 2.0 * bound * t
    sim._update_pairs_static()
    assert sim.state[0] == STATE_SLIDING and np.allclose(sim.xi[0], bound * t, rtol=1e-9)
    return sim, t, bound


def _slide(sim, w: np.ndarray, dt: float, restick: bool) -> None:
    """One pair update at fixed positions with relative surface velocity ``w`` over ``dt``."""
    p = sim.params
    sim.wrel[0] = w
    sim._update_pairs(sim.pos, sim.radii, *sim.box, sim.shear_offset, sim.pi, sim.pj, sim.sc, sim.nvec, sim.rr,
                      sim.hh, sim.kimg, sim.state, sim.xi, sim.wrel, dt, p.lub_max_gap, p.lub_reduce_parameter,
                      p.repulsive_length, sim.kn, sim.kt, p.mu, p.mu_d, p.contact_relaxation_time, sim.pc, sim.mode,
                      sim.frep, sim.fspring, restick)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("restick", [False, True])
def test_a_reversing_sliding_contact_resticks_under_implicit_springs(dim, restick):
    """Coulomb's law on the pair update: a sliding contact moved against its stretch by three bounds in one step
    (trial stretch -2 bounds) slides the other way under Euler, LF-DEM's law (restick False), and sticks at the
    bound under implicit springs (True); moved on along its stretch it slides, moved back within the bound it
    sticks, either way."""
    from reference_sim.forces import STATE_SLIDING, STATE_STATIC

    dt = 1e-3
    sim, t, bound = _coulomb_pair(dim)
    _slide(sim, -3.0 * bound / dt * t, dt, restick)
    assert sim.state[0] == (STATE_STATIC if restick else STATE_SLIDING)
    assert np.allclose(sim.xi[0], -bound * t, rtol=1e-9)  # at the bound, reversed, in both laws
    sim, t, bound = _coulomb_pair(dim)
    _slide(sim, 0.5 * bound / dt * t, dt, restick)
    assert sim.state[0] == STATE_SLIDING and np.allclose(sim.xi[0], bound * t, rtol=1e-9)
    sim, t, bound = _coulomb_pair(dim)
    _slide(sim, -0.5 * bound / dt * t, dt, restick)
    assert sim.state[0] == STATE_STATIC and np.allclose(sim.xi[0], 0.5 * bound * t, rtol=1e-9)



def test_restick_defaults_on_except_in_2d_with_the_sliding_speed_in_the_dt_rule():
    """Unset, re-sticking is on for spheres, and for discs while the dt rule leaves the sliding contacts out (the
    2D default); off for discs with the sliding speed in the rule (where it cost accuracy at sigma = 1), and never
    under Euler; set, it applies in both dimensions."""
    from reference_sim import Params, Simulation, Simulation3D, random_configuration, random_configuration_3d
    from reference_sim import integrator as itg

    discs, spheres = random_configuration(20, 0.5, seed=0), random_configuration_3d(40, 0.2, seed=0)
    for kw, flat, deep in [({}, 1.0, 1.0), ({"dt_sliding": "current"}, 0.0, 1.0), ({"restick": True}, 1.0, 1.0),
                           ({"restick": False}, 0.0, 0.0), ({"integrator": "euler", "restick": True}, 0.0, 0.0)]:
        p = Params.preset("lfdem", control="stress", target=1.0, **kw)
        assert Simulation(discs, p)._prm()[0][itg.P_RESTICK] == flat
        assert Simulation3D(spheres, p)._prm()[0][itg.P_RESTICK] == deep
        assert p.restick_for(2) == bool(flat) and p.restick_for(3) == bool(deep)


