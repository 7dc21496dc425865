"""The implicit contact springs in 3D: the stiffness against the pair update's own spring loads, the monolayer
against the 2D scheme, the step rule, convergence onto Euler at a small step, checkpoints, and t = 0."""

from __future__ import annotations

import types

import numpy as np
import pytest

from tests.reference_sim.dense_resistance_3d import matrix_3d
from tests.reference_sim.test_analytic_3d import two_spheres, unit
from tests.reference_sim.test_integrators import _steps, check_dt_rule
from tests.reference_sim.test_simulation_3d import CASE_E, monolayer


def params(**kw):
    from reference_sim import Params

    return Params.preset("paper", **{"control": "stress", "target": 10.0, **kw})


def _contact_loads(sim, pos):
    """The contact-spring loads (6N,) of the pair state ``sim`` holds, at positions ``pos``."""
    from reference_sim.forces import G_CONT
    from reference_sim.forces_3d import loads_3d

    fl = np.zeros((4, 6 * sim.n))
    loads_3d(sim.radii, sim.pi, sim.pj, sim.nvec, sim.rr, sim.pc, sim.mode, sim.frep, sim.fspring, fl)
    return fl[G_CONT]


def _loaded_pair(a1, a2, sliding):
    """Two spheres in contact (reduced gap -2e-5) whose tangential spring lies inside (static) or beyond
    (sliding, then on the bound mu N / (kt abar)) the Coulomb cone, along a general tangent; returns the
    simulation, n and the step workspace with implicit_springs' coefficients at theta dt = ``dt``."""
    from reference_sim import Simulation3D
    from reference_sim.forces import STATE_SLIDING, STATE_STATIC, implicit_springs
    from reference_sim.resistance import N_WORK

    n = unit(0.7, 1.1)
    t = np.cross(n, [0.3, -0.5, 0.8])
    t /= np.linalg.norm(t)
    abar = 0.5 * (a1 + a2)
    sim = Simulation3D(two_spheres(a1, a2, -2e-5, n), params(control="rate", target=1.0))
    sim.xi[0] = (2.0 * (sim.kn / sim.kt) * 2e-5 * abar if sliding else 1e-6) * t  # twice the bound, or well inside
    sim._update_pairs_static()
    assert sim.state[0] == (STATE_SLIDING if sliding else STATE_STATIC)
    pce = np.empty((sim.pc.shape[0], N_WORK))
    implicit_springs(sim.radii, sim.pi, sim.pj, sim.state, sim.mode, sim.pc, sim.kn, sim.kt, 1.0, sim.xi, pce)
    return sim, n, pce


@pytest.mark.parametrize("a1,a2", [(1.0, 1.0), (1.0, 1.4)])
@pytest.mark.parametrize("sliding", [False, True])
def test_implicit_springs_are_the_3d_spring_jacobian(a1, a2, sliding):
    """dt K (the 12 x 12 matrix with implicit_springs' coefficients minus the plain one) equals minus the change of
    the spring loads when the 3D pair update (update_pairs_3d: stretch increment, geometry, Coulomb law) moves the
    spheres by q dt, q random in all 12 velocities and spins: finite differences, along a general direction. A
    sliding contact's force stays on the bound, so K has no tangential stiffness along its direction s but the
    static one across it (s turns with the slip); the bound's growth with N is left out."""
    from reference_sim.forces_3d import relative_surface_velocity_3d, update_pairs_3d

    sim, n, pce = _loaded_pair(a1, a2, sliding)
    s = sim.xi[0] / np.linalg.norm(sim.xi[0])
    dt = 1e-9
    k_dt = (matrix_3d(types.SimpleNamespace(**{**vars(sim), "pc": pce, "n": sim.n})) - matrix_3d(sim)) * dt
    q = np.random.default_rng(3).standard_normal(12)
    f0 = _contact_loads(sim, sim.pos)
    vel = q.reshape(2, 6)[:, :3].copy()
    omega = q.reshape(2, 6)[:, 3:].copy()
    relative_surface_velocity_3d(sim.radii, sim.ly, 0.0, sim.pi, sim.pj, sim.nvec, sim.kimg, sim.state, vel, omega,
                                 sim.wrel)
    pos = sim.pos + vel * dt
    p = sim.params
    update_pairs_3d(pos, sim.radii, sim.lx, sim.ly, sim.lz, 0.0, sim.pi, sim.pj, sim.sc, sim.nvec, sim.rr, sim.hh,
                    sim.kimg, sim.state, sim.xi, sim.wrel, dt, p.lub_max_gap, p.lub_reduce_parameter,
                    p.repulsive_length, sim.kn, sim.kt, p.mu, p.mu_d, p.contact_relaxation_time, sim.pc, sim.mode,
                    sim.frep, sim.fspring, False)
    df = _contact_loads(sim, pos) - f0
    kq = k_dt @ q
    if sliding:
        along = s @ df[0:3]  # the bound's growth with N, along s: left out of K
        assert abs(s @ kq[0:3]) <= 1e-12 * np.abs(kq).max() and abs(along) > 0.1 * np.abs(kq[0:3]).max()
        growth = np.concatenate([along * s, a1 * np.cross(n, along * s), -along * s, a2 * np.cross(n, along * s)])
        assert np.linalg.norm(df - growth + kq) <= 1e-3 * np.linalg.norm(kq)
        assert abs(np.cross(n, s) @ kq[0:3]) > 0.1 * np.abs(kq[0:3]).max()  # the stiffness across s
    else:
        # the geometric stiffness (rotation of n under the load N, N / (kn r) ~ 1e-5) is left out
        assert np.linalg.norm(df + kq) <= 1e-3 * np.linalg.norm(kq)
    assert np.abs(kq[3:6]).max() > 1e-3 * np.abs(kq).max()  # the torques take part
    assert np.allclose(k_dt, k_dt.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(k_dt) >= -1e-15)  # positive semi-definite


@pytest.mark.parametrize("sliding", [False, True])
def test_implicit_springs_loads_and_stresses_see_the_assembled_stiffness(sliding):
    """The step's affine dashpot load and contact stresslet with implicit_springs' coefficients differ from the
    plain ones by exactly what the assembled K gives: the load by -K v_aff (v_aff the affine motion, U = y e_x and
    Omega = -e_z/2 at unit rate), the stresslet by sym(d, F_i) with F_i = -[K (q + gamma v_aff)]_i for random
    non-affine velocities q, at gamma 0 and 1. For a sliding contact this checks the rank-one term taken back
    along s in the assembly, the loads and the stresses alike."""
    from reference_sim.forces import G_DASH
    from reference_sim.forces_3d import loads_3d
    from reference_sim.stress_3d import contact_stress_3d

    sim, n, pce = _loaded_pair(1.0, 1.4, sliding)
    k = matrix_3d(types.SimpleNamespace(**{**vars(sim), "pc": pce, "n": sim.n})) - matrix_3d(sim)
    v_aff = np.zeros(12)
    v_aff[[0, 6]] = sim.pos[:, 1]
    v_aff[[5, 11]] = -0.5

    def dash_load(pc):
        out = np.zeros((4, 12))
        loads_3d(sim.radii, sim.pi, sim.pj, sim.nvec, sim.rr, pc, sim.mode, sim.frep, sim.fspring, out)
        return out[G_DASH]

    assert np.allclose(dash_load(pce) - dash_load(sim.pc), -k @ v_aff, rtol=0, atol=1e-12 * np.abs(k).max())
    q = np.random.default_rng(1).standard_normal(12)
    d = sim.rr[0] * sim.nvec[0]
    for gamma in (0.0, 1.0):
        parts = []
        for pc in (pce, sim.pc):
            out = np.zeros(6)
            contact_stress_3d(sim.pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg, pc, sim.mode,
                              sim.fspring, False, q, gamma, out)
            parts.append(out)
        f = -(k @ (q + gamma * v_aff))[0:3]
        sym = 0.5 * (np.outer(d, f) + np.outer(f, d))
        expected = sym[[0, 0, 1, 0, 1, 2], [0, 1, 1, 2, 2, 2]]  # xx, xy, yy, xz, yz, zz
        assert np.allclose(parts[0] - parts[1], expected, rtol=1e-10, atol=1e-12 * np.abs(k).max())


@pytest.mark.parametrize("restick", [False, True])
def test_monolayer_is_the_2d_implicit_springs_step_for_step(validation_dir, restick):
    """Spheres in one plane under the default scheme reproduce the 2D implicit-springs run step for step (oracle
    case e, rate control, 32 contacts by strain 0.05): the same step lengths over strain 0.02-0.05 (and the
    implicit rule's dt_a), positions and stresses; PCG at 1e-10, so that the comparison is of the schemes, not of
    the solves. Re-sticking (the 3D default, off by default in 2D) set alike in both."""
    from reference_sim import Simulation, Simulation3D, read_lfdem_config
    from reference_sim import integrator as itg

    cfg = read_lfdem_config(validation_dir / CASE_E)
    p = params(control="rate", target=1.0, repulsive_length=0.05, solver_tol=1e-10, restick=restick)
    assert p.integrator == "implicit_springs" and p.spring_theta < 1.0
    flat, deep = Simulation(cfg, p), Simulation3D(monolayer(cfg), p)
    for sim in (flat, deep):
        sim.advance_to(0.02)
    dts = {}
    for name, sim in (("2d", flat), ("3d", deep)):
        t, steps = [], []
        while sim.strain < 0.05:
            t0 = sim.time
            steps.append(float(sim.sv[itg.V_DTA]))
            status = sim._advance(0.05, max_steps=1)
            if status == itg.ST_REBUILD:
                sim._rebuild()
            t.append(sim.time - t0)
        dts[name] = (np.array(t), np.array(steps))
    assert flat.step == deep.step and dts["2d"][0].size > 50
    for a, b in zip(dts["2d"], dts["3d"], strict=True):
        assert np.allclose(a, b, rtol=1e-6, atol=0.0)
    assert np.allclose(deep.pos[:, :2], flat.pos, rtol=0, atol=1e-7)
    assert np.all(deep.pos[:, 2] == 5.0)
    e2, e3 = flat.evaluate(), deep.evaluate()
    assert e3["contacts"] == e2["contacts"] and e2["contacts"]["total"] > 25
    s3 = (e3["stress"][[0, 1, 2]] - [0.0, 1.0, 0.0]) * 10.0 + [0.0, 1.0, 0.0]  # per volume -> per area
    assert np.allclose(s3, e2["stress"], rtol=1e-6)


def _contact_rich(integrator: str, **kw):
    """N = 100 spheres at phi 0.6, sigma = 10, sheared to strain 0.06 (44 static contacts)."""
    from reference_sim import Simulation3D, random_configuration_3d

    sim = Simulation3D(random_configuration_3d(100, 0.6, seed=2), params(integrator=integrator, **kw))
    sim.advance_to(0.06)
    assert sim.evaluate()["contacts"]["static"] > 40
    return sim


def test_euler_steps_alternate_and_implicit_springs_do_not():
    """As in 2D: under Euler the static contacts' stretch flips every step and dt follows (long and short steps in
    turn, median change 60 %); with implicit springs the steps are smooth (0.5 %) and about 3x longer."""
    change = {}
    for scheme in ("euler", "implicit_springs"):
        dts, _ = _steps(_contact_rich(scheme), 40)
        change[scheme] = (np.median(np.abs(np.diff(dts)) / dts[:-1]), np.median(dts))
    assert change["euler"][0] > 0.3 and change["implicit_springs"][0] < 0.02
    assert change["implicit_springs"][1] > 2.5 * change["euler"][1]


def test_implicit_steps_never_exceed_the_step_their_matrix_assumed():
    """dt <= the dt of the matrix, which grows by at most dt_growth a step (and the rule is not vacuous: some
    steps are limited by it, some by the sliding and particle speeds)."""
    dts, assumed = _steps(_contact_rich("implicit_springs", dt_growth=1.2), 60)
    assert np.all(assumed > 0.0)
    assert np.all(dts <= assumed * (1.0 + 1e-12))
    assert np.all(assumed[1:] <= 1.2 * assumed[:-1] * (1.0 + 1e-12))
    assert 0 < np.sum(np.isclose(dts, assumed, rtol=1e-9, atol=0.0)) < dts.size


def test_implicit_springs_converge_onto_converged_euler(tmp_path):
    """From a sheared state (N = 100, phi 0.56, sigma 10, strain 0.1, 37 static contacts), a 0.01-strain window
    with outputs every 0.0025: the default scheme (25 steps) is within 3 % in viscosity of Euler converged in the
    step (disp_max 1e-3/16, PCG 1e-10, 369 steps; measured 1.7 %), and at a quarter of the step within 0.75 %
    (measured 0.43 %, a first-order scheme): it converges onto the same solution. Positions likewise."""
    from reference_sim import Simulation3D, load_checkpoint, random_configuration_3d

    sim = Simulation3D(random_configuration_3d(100, 0.56, seed=2), params())
    sim.advance_to(0.1)
    sim.save_checkpoint(tmp_path / "start.npz")
    runs = {}
    for name, overrides in (("default", {}), ("quarter", {"disp_max": 2.5e-4, "solver_tol": 1e-10}),
                            ("converged", {"integrator": "euler", "disp_max": 1e-3 / 16, "solver_tol": 1e-10})):
        s = load_checkpoint(tmp_path / "start.npz")
        s.params = s.params.replace(**overrides)
        snaps = list(s.run(strain=0.01, output_strain=0.0025))[1:]
        runs[name] = (np.array([x.viscosity for x in snaps]), snaps[-1].positions)
    ref_visc, ref_pos = runs["converged"]
    for name, visc_tol, pos_tol in (("default", 0.03, 1e-3), ("quarter", 0.0075, 1e-4)):
        visc, pos = runs[name]
        assert np.abs(visc / ref_visc - 1.0).max() < visc_tol, name
        assert np.abs(pos - ref_pos).max() < pos_tol, name


def test_checkpoint_resume_is_bit_for_bit_with_implicit_springs(tmp_path):
    """The implicit rule's state (dt_a, qi and qi two steps back for the extrapolated warm start) is saved."""
    from reference_sim import integrator as itg
    from reference_sim import load_checkpoint

    sim = _contact_rich("implicit_springs")
    assert sim.sv[itg.V_DTA] > 0.0
    sim.save_checkpoint(tmp_path / "ck.npz")
    back = load_checkpoint(tmp_path / "ck.npz")
    ahead = list(sim.run(strain=0.01, output_strain=0.005))
    again = list(back.run(strain=0.01, output_strain=0.005))
    for a, b in zip(ahead, again, strict=True):
        assert a.step == b.step and a.time == b.time
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.stress, b.stress)
        assert np.array_equal(a.tangential_force, b.tangential_force)
    assert back.stats == sim.stats


def test_t0_does_not_depend_on_the_scheme(oracle_params, validation_dir):
    """The output at a configuration (evaluate) is the model's: the same to the bit under either scheme, so the
    t = 0 oracle (test_oracle_3d, run with Euler) holds for the default too."""
    import json

    from reference_sim import Simulation3D, read_lfdem_config_3d

    oracle = json.loads((validation_dir / "lfdem_t0_3d.json").read_text())
    case = oracle["cases"]["a3"]
    cfg = read_lfdem_config_3d(validation_dir / case["config_file"])
    base = oracle_params(oracle["parameters"], "stress", 10.0)
    assert base.integrator == "implicit_springs"
    a = Simulation3D(cfg, base).evaluate()
    b = Simulation3D(cfg, base.replace(integrator="euler")).evaluate()
    for key, value in a.items():
        assert np.array_equal(value, b[key]), key
    assert a["stress"][1] == pytest.approx(10.0, rel=1e-12)


@pytest.mark.parametrize("dt_sliding", ["current", "previous"])
def test_dt_rule_takes_the_sliding_speed_of_the_step_it_is_asked_for_3d(dt_sliding):
    """The 3D loop shares the rule (integrator.rule_speed): 30 Euler steps of a sheared N = 100, phi 0.58 state."""
    from reference_sim import Simulation3D, random_configuration_3d

    sim = Simulation3D(random_configuration_3d(100, 0.58, seed=4),
                       params(integrator="euler", dt_sliding=dt_sliding))
    sim.advance_to(0.05)
    check_dt_rule(sim, 30)
