"""Two-sphere resistances against Jeffrey-Onishi leading terms, force balance, symmetries, invariances."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.reference_sim.dense_resistance import blocks, matrix

DELTA = 1e-3


def two_discs(a1, a2, gap, angle=0.3, box=40.0):
    from reference_sim import Configuration

    r = (a1 + a2) * (1.0 + gap / 2.0)
    c = np.array([box / 2, box / 2])
    n = np.array([math.cos(angle), math.sin(angle)])
    return Configuration(np.array([c - 0.5 * r * n, c + 0.5 * r * n]), np.array([a1, a2]), box, box), n


def sim_of(cfg, **kw):
    from reference_sim import Params, Simulation

    return Simulation(cfg, Params.preset("lfdem", **kw))


@pytest.mark.parametrize("a1,a2", [(1.0, 1.0), (1.0, 1.4), (1.4, 1.0)])
@pytest.mark.parametrize("gap", [0.002, 0.05, 0.3])
def test_two_sphere_squeeze_and_shear_resistance(a1, a2, gap):
    """XA ~ 1/(h + delta), YA/YB/YC ~ log(1/(h + delta)), written here from Jeffrey & Onishi (1984)."""
    cfg, n = two_discs(a1, a2, gap)
    sim = sim_of(cfg)
    big = matrix(sim)
    lam = a2 / a1
    c = 1.0 / (gap + DELTA)
    L = math.log(c)
    xa11 = a1 * 2 * lam**2 / (1 + lam) ** 3 * c
    ya11 = a1 * (4 / 15) * lam * (2 + lam + 2 * lam**2) / (1 + lam) ** 3 * L
    yb11 = (2 / 3) * a1**2 * (-(1 / 5) * lam * (4 + lam) / (1 + lam) ** 2) * L
    yc11 = (4 / 3) * a1**3 * (2 / 5) * lam / (1 + lam) * L
    yc12 = (a1 + a2) ** 3 / 6 * (4 / 5) * lam**2 / (1 + lam) ** 4 * L
    t = np.array([-n[1], n[0]])
    # squeeze: translation along n of particle 1
    assert n @ big[0:2, 0:2] @ n == pytest.approx(a1 + xa11, rel=1e-12)
    assert n @ big[0:2, 3:5] @ n == pytest.approx(-xa11, rel=1e-12)
    assert n @ big[3:5, 3:5] @ n == pytest.approx(a2 + xa11, rel=1e-12)  # XA22 = XA11
    # shear: translation along t
    assert t @ big[0:2, 0:2] @ t == pytest.approx(a1 + ya11, rel=1e-12)
    assert t @ big[0:2, 3:5] @ t == pytest.approx(-ya11, rel=1e-12)
    assert n @ big[0:2, 0:2] @ t == pytest.approx(0.0, abs=1e-12)
    # rotation-translation coupling: torque on 1 from its own tangential motion is YB11 (n x t = 1)
    assert big[2, 0:2] @ t == pytest.approx(-yb11, rel=1e-12)
    assert big[2, 2] == pytest.approx((4 / 3) * a1**3 + yc11, rel=1e-12)
    assert big[2, 5] == pytest.approx(yc12, rel=1e-12)
    assert np.allclose(big, big.T, atol=1e-12)
    assert np.linalg.eigvalsh(big).min() > 0


def test_two_sphere_relative_approach_speed():
    """Equal and opposite loads F along n on two unit discs: approach speed 2F/(1 + 2 XA11) exactly."""
    cfg, n = two_discs(1.0, 1.0, 0.01)
    sim = sim_of(cfg)
    big = matrix(sim)
    f = np.zeros(6)
    f[0:2] = n
    f[3:5] = -n
    u = np.linalg.solve(big, f)
    xa = 0.25 / (0.01 + DELTA)
    assert (u[0:2] - u[3:5]) @ n == pytest.approx(2.0 / (1.0 + 2 * xa), rel=1e-12)


def _solve_coefficients(sim) -> np.ndarray:
    """The pair coefficients the next step solves with: ``pc``, plus theta dt K under implicit springs."""
    from reference_sim import integrator as itg
    from reference_sim.forces import implicit_springs

    dt = float(sim.sv[itg.V_DTA])
    if sim.params.integrator == "euler" or dt == 0.0:
        return sim.pc
    out = np.empty_like(sim.pc)
    implicit_springs(sim.radii, sim.pi, sim.pj, sim.state, sim.mode, sim.pc, sim.kn, sim.kt,
                     sim.params.spring_theta * dt, sim.xi, out)
    return out


def _residual_after_step(sim):
    """Relative residuals ||R q - F|| / ||F|| of one step's solve, R and F assembled independently here at the
    configuration the step starts from. Per right-hand side (rate control; stress control with rate_solve 'split',
    as always under Euler), or under stress control with 'predicted', where the solve is for the velocity at the
    predicted rate g~ (integrator.solve_lanes), that of the velocity q = g qp + qi at the step's rate g against
    ||g~ F_P + F_I||."""
    from reference_sim import integrator as itg
    from reference_sim.forces import loads

    n = sim.n
    pc = _solve_coefficients(sim)
    diag, off = blocks(sim, pc)
    fl = np.zeros((4, 3 * n))
    loads(sim.radii, sim.pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg, pc, sim.mode, sim.frep,
          sim.fspring, fl)
    pi, pj = sim.pi.copy(), sim.pj.copy()
    sim._advance(10.0, max_steps=1)
    fp, fi = fl[0] + fl[1], fl[2] + fl[3]
    g, g_pred = float(sim.sv[itg.V_GAMMA]), float(sim.sv[itg.V_GPRED])
    if sim.params.control == "rate":
        cases = [(sim.qp, sim.params.target * fp + fi, sim.params.target * fp + fi)]
    elif sim.params.rate_solve_in_force == "split":
        cases = [(sim.qp, fp, fp), (sim.qi, fi, fi)]
    else:
        cases = [(g * sim.qp + sim.qi, g * fp + fi, g_pred * fp + fi)]
    res = []
    for qs, bs, scale in cases:
        x = qs.reshape(n, 3)
        y = np.einsum("kab,kb->ka", diag, x)
        np.add.at(y, pi, np.einsum("pab,pb->pa", off, x[pj]))
        np.add.at(y, pj, np.einsum("pba,pb->pa", off, x[pi]))
        res.append(np.linalg.norm(y.ravel() - bs) / np.linalg.norm(scale))
    return np.array(res), int(sim.iv[itg.I_LASTIT])


@pytest.mark.parametrize("integrator,rate_solve", [("implicit_springs", "predicted"), ("implicit_springs", "split"),
                                                   ("euler", "predicted")])
@pytest.mark.parametrize("control,target", [("rate", 1.0), ("stress", 10.0)])
def test_force_balance_residual_within_solver_tolerance(control, target, integrator, rate_solve):
    from reference_sim import random_configuration

    sim = sim_of(random_configuration(150, 0.78, seed=4), control=control, target=target, solver_tol=1e-7,
                 integrator=integrator, rate_solve=rate_solve)
    sim.advance_to(0.03)  # some contacts
    # the predicted-rate solve: lane 0's tolerance plus the unit-rate lane's share, each at most tol ||g~ F_P + F_I||
    bound = 2e-7 if control == "stress" and sim.params.rate_solve_in_force == "predicted" else 1e-7
    for _ in range(5):
        res, _ = _residual_after_step(sim)
        assert np.all(res <= bound * (1 + 1e-6))


def test_rate_jump_resolves_the_unit_rate_lane():
    """A jump of the target stress moves the shear rate far from its prediction: the unit-rate lane, good enough
    for the small corrections of the steps before, is solved again (a second solve in the step), and the
    velocity's residual stays within the bound."""
    from reference_sim import random_configuration

    sim = sim_of(random_configuration(150, 0.78, seed=4), control="stress", target=10.0, solver_tol=1e-7)
    sim.advance_to(0.03)
    _residual_after_step(sim)
    solves = sim.stats["solves"]
    _residual_after_step(sim)
    assert sim.stats["solves"] == solves + 1  # a steady step: one solve
    sim.params = sim.params.replace(target=30.0)
    solves = sim.stats["solves"]
    res, _ = _residual_after_step(sim)
    assert sim.stats["solves"] == solves + 2
    assert res[0] <= 2e-7 * (1 + 1e-6)


def test_pair_forces_sum_to_zero_every_group():
    from reference_sim import random_configuration
    from reference_sim.forces import loads

    sim = sim_of(random_configuration(150, 0.79, seed=2), control="stress", target=20.0)
    sim.advance_to(0.05)
    assert sim._contact_counts()["total"] > 5
    fl = np.zeros((4, 3 * sim.n))
    loads(sim.radii, sim.pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg, sim.pc, sim.mode, sim.frep,
          sim.fspring, fl)
    for g in range(4):
        f = fl[g].reshape(-1, 3)
        scale = np.abs(f[:, :2]).max() + 1e-300
        assert np.abs(f[:, :2].sum(axis=0)).max() <= 1e-12 * scale * sim.n


def test_relabelling_the_pair_changes_nothing():
    """Swapping which particle is 1 (n reversed) gives the same stress and the swapped velocities."""
    from reference_sim import Configuration

    cfg, _ = two_discs(1.0, 1.4, 0.02, angle=0.7)
    rev = Configuration(cfg.positions[::-1].copy(), cfg.radii[::-1].copy(), cfg.lx, cfg.ly)
    a = sim_of(cfg, control="rate", target=1.0).evaluate()
    b = sim_of(rev, control="rate", target=1.0).evaluate()
    for k in ("stress", "stress_hydro", "stress_repulsion"):
        assert np.allclose(a[k], b[k], rtol=1e-12, atol=1e-15)
    assert np.allclose(a["velocities"][::-1], b["velocities"], rtol=1e-10, atol=1e-12)
    assert np.allclose(a["angular_velocities"][::-1], b["angular_velocities"], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("shift", [(3.7, 0.0), (0.0, 11.3), (5.1, -9.4)])
def test_lees_edwards_translation_invariance(shift):
    """Translating every particle (wrapping through the sheared boundary) leaves stresses unchanged."""
    from reference_sim import Configuration, random_configuration

    base = random_configuration(120, 0.76, seed=8)
    base.shear_offset = 4.2
    pos = base.positions + np.array(shift)
    # Lees-Edwards wrap: leaving through the top re-enters at the bottom shifted by -D, and vice versa
    up = pos[:, 1] >= base.ly
    down = pos[:, 1] < 0
    pos[up, 1] -= base.ly
    pos[up, 0] -= base.shear_offset
    pos[down, 1] += base.ly
    pos[down, 0] += base.shear_offset
    pos[:, 0] %= base.lx
    moved = Configuration(pos, base.radii, base.lx, base.ly, base.shear_offset)
    for control, target in (("rate", 1.0), ("stress", 5.0)):
        a = sim_of(base, control=control, target=target).evaluate()
        b = sim_of(moved, control=control, target=target).evaluate()
        assert a["interacting_pairs"] == b["interacting_pairs"]
        assert b["shear_rate"] == pytest.approx(a["shear_rate"], rel=1e-9)
        for k in ("stress", "stress_hydro", "stress_repulsion"):
            assert np.allclose(a[k], b[k], rtol=1e-9, atol=1e-12)


def test_box_image_shift_of_the_offset_is_invisible():
    """D and D + lx describe the same images."""
    from reference_sim import Configuration, random_configuration

    base = random_configuration(120, 0.76, seed=9)
    a = sim_of(Configuration(base.positions, base.radii, base.lx, base.ly, 2.5)).evaluate()
    b = sim_of(Configuration(base.positions, base.radii, base.lx, base.ly, 2.5 + 3 * base.lx)).evaluate()
    assert np.allclose(a["stress"], b["stress"], rtol=1e-12)


def test_step_xy_stress_matches_the_group_sums():
    """The one-pass xy sums that fix the rate under stress control equal the group functions' xy parts."""
    from reference_sim import random_configuration
    from reference_sim.stress import contact_stress, gu_stress, me_stress, repulsion_stress, xy_stress

    sim = sim_of(random_configuration(150, 0.79, seed=2), control="stress", target=20.0)
    sim.advance_to(0.05)
    assert sim._contact_counts()["total"] > 5
    a = (sim.pi, sim.pj, sim.nvec, sim.pc, sim.mode)
    c = (sim.pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg, sim.pc, sim.mode, sim.fspring)
    sp, si = np.zeros(3), np.zeros(3)
    gu_stress(*a, sim.qp, sp)
    me_stress(sim.pi, sim.nvec, sim.pc, sim.mode, 1.0, sp)
    contact_stress(*c, False, sim.qp, 1.0, sp)
    gu_stress(*a, sim.qi, si)
    repulsion_stress(sim.pi, sim.nvec, sim.rr, sim.mode, sim.frep, si)
    contact_stress(*c, True, sim.qi, 0.0, si)
    s_p, s_i = xy_stress(sim.pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg, sim.pc, sim.mode, sim.frep,
                         sim.fspring, sim.qp, sim.qi)
    assert s_p == pytest.approx(sp[1], rel=1e-12)
    assert s_i == pytest.approx(si[1], rel=1e-12)


def _contact_loads(sim, pos):
    """The contact-spring loads (3N,) of the pair state ``sim`` holds, at positions ``pos``."""
    from reference_sim.forces import G_CONT, loads

    fl = np.zeros((4, 3 * sim.n))
    loads(sim.radii, pos, sim.ly, sim.pi, sim.pj, sim.nvec, sim.rr, sim.kimg, sim.pc, sim.mode, sim.frep,
          sim.fspring, fl)
    return fl[G_CONT]


@pytest.mark.parametrize("a1,a2", [(1.0, 1.0), (1.0, 1.4)])
@pytest.mark.parametrize("sliding", [False, True])
def test_implicit_springs_are_the_spring_jacobian(a1, a2, sliding):
    """dt K from implicit_springs equals minus the change of the spring loads when the pair update (update_pairs,
    the model's own stretch increment, geometry and Coulomb law) moves the discs by q dt: finite differences."""
    from reference_sim.forces import STATE_SLIDING, implicit_springs, relative_surface_velocity, update_pairs

    cfg, n = two_discs(a1, a2, -2e-5)  # reduced gap -2e-5: overlap 2e-5 abar
    sim = sim_of(cfg)
    t = np.array([-n[1], n[0]])
    abar = 0.5 * (a1 + a2)
    sim.xi[0] = 1e-6 * t  # a loaded tangential spring, well inside (static) or beyond (sliding) the Coulomb cone
    if sliding:
        sim.xi[0] = 2.0 * (sim.kn / sim.kt) * 2e-5 * abar * t  # twice the Coulomb bound mu N / (kt abar)
    sim._update_pairs_static()
    assert sim.state[0] == (STATE_SLIDING if sliding else 2)
    q = np.random.default_rng(3).standard_normal(6)
    dt = 1e-9
    pce = np.empty_like(sim.pc)
    implicit_springs(sim.radii, sim.pi, sim.pj, sim.state, sim.mode, sim.pc, sim.kn, sim.kt, 1.0, sim.xi, pce)
    k_dt = (matrix(sim, pce) - matrix(sim)) * dt  # K at dt = 1 (entries ~ kn), scaled
    f0 = _contact_loads(sim, sim.pos)
    vel = q.reshape(2, 3)[:, :2].copy()
    omega = q.reshape(2, 3)[:, 2].copy()
    relative_surface_velocity(sim.pos, sim.radii, sim.ly, 0.0, sim.pi, sim.pj, sim.nvec, sim.kimg, sim.state, vel,
                              omega, sim.wrel)
    pos = sim.pos + vel * dt
    p = sim.params
    update_pairs(pos, sim.radii, sim.lx, sim.ly, 0.0, sim.pi, sim.pj, sim.sc, sim.nvec, sim.rr, sim.hh, sim.kimg,
                 sim.state, sim.xi, sim.wrel, dt, p.lub_max_gap, p.lub_reduce_parameter, p.repulsive_length, sim.kn,
                 sim.kt, p.mu, p.mu_d, p.contact_relaxation_time, sim.pc, sim.mode, sim.frep, sim.fspring,
                 False)
    df = _contact_loads(sim, pos) - f0
    kq = k_dt @ q
    if sliding:
        # only the normal spring: the tangential force stays at the Coulomb bound mu N, whose growth with N
        # (along t) K leaves out; along n the change is the normal spring's
        assert abs(t @ k_dt[0:2, 0:2] @ t) <= 1e-12 * np.abs(k_dt).max()
        assert np.all(k_dt[2] == 0.0) and np.all(k_dt[5] == 0.0)
        assert abs(n @ (df[0:2] + kq[0:2])) <= 1e-3 * abs(n @ kq[0:2])
    else:
        # the geometric stiffness (rotation of n under the load N, N / (kn r) ~ 1e-5) is left out
        assert np.linalg.norm(df + kq) <= 1e-3 * np.linalg.norm(kq)
    assert np.allclose(k_dt, k_dt.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(k_dt) >= -1e-15)  # positive semi-definite
