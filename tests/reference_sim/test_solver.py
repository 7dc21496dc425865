"""Block-Cholesky + two-lane PCG against a dense solve of the same resistance matrix."""

from __future__ import annotations

import numpy as np
import pytest

from tests.reference_sim.dense_resistance import matrix


@pytest.fixture(scope="module")
def system():
    from reference_sim import Params, Simulation, random_configuration
    from reference_sim.resistance import assemble

    sim = Simulation(random_configuration(120, 0.78, seed=3), Params.preset("lfdem", control="stress", target=20.0))
    sim.advance_to(0.02)  # contacts: dashpot blocks next to lubrication blocks
    big = matrix(sim)
    c = sim.chol.fresh()
    assemble(sim.radii, sim.params.sd_coeff, sim.pi, sim.pj, sim.nvec, sim.pc, sim.mode, c.iperm, c.slot, c.trans,
             c.diag, c.off)
    return sim, c, big


def _lanes(c, b):
    n = c.n
    return np.concatenate([b[0].reshape(n, 3)[c.perm], b[1].reshape(n, 3)[c.perm]], axis=1)


def _unlanes(c, x):
    return np.stack([x[:, :3][c.iperm].ravel(), x[:, 3:][c.iperm].ravel()])


def test_exact_factor_solves_in_one_iteration(system):
    sim, c, big = system
    assert c.factor(0.0)
    b = np.random.default_rng(1).normal(size=(2, 3 * sim.n))
    x = np.zeros((sim.n, 6))
    assert c.solve(_lanes(c, b), x, 2, 1e-12, 20) == 1
    want = np.linalg.solve(big, b.T).T
    assert np.abs(_unlanes(c, x) - want).max() <= 1e-10 * np.abs(want).max()


def test_thinned_preconditioner_meets_the_tolerance_per_lane(system):
    sim, c, big = system
    assert c.factor(1e-2)
    assert c.pcolptr[-1] < c.nnz_blocks  # something was dropped
    rng = np.random.default_rng(2)
    b = rng.normal(size=(2, 3 * sim.n))
    b[1] *= 1e3  # lanes converge independently, each relative to its own norm
    x = np.zeros((sim.n, 6))
    its = c.solve(_lanes(c, b), x, 2, 1e-8, 100)
    assert its > 1
    q = _unlanes(c, x)
    for s in range(2):
        assert np.linalg.norm(big @ q[s] - b[s]) <= 1e-8 * np.linalg.norm(b[s])
    # one lane alone gives lane 0 of the pair (the second lane never feeds into the first)
    x1 = np.zeros((sim.n, 6))
    c.solve(_lanes(c, b), x1, 1, 1e-8, 100)
    q1 = _unlanes(c, x1)
    assert np.linalg.norm(big @ q1[0] - b[0]) <= 1e-8 * np.linalg.norm(b[0])
    assert np.all(x1[:, 3:] == 0.0)


@pytest.mark.parametrize("m", [1, 2, 5, 6, 7, 33])
def test_dense_root_cholesky(m):
    from reference_sim.solver import dense_cholesky

    rng = np.random.default_rng(m)
    b = rng.normal(size=(m, m))
    a = b @ b.T + m * np.eye(m)
    f = a.copy()
    assert dense_cholesky(f, m)
    assert np.allclose(np.tril(f), np.linalg.cholesky(a), rtol=0, atol=1e-12 * np.abs(a).max())
    a[m - 1, m - 1] = -1.0  # not positive definite
    assert not dense_cholesky(a.copy(), m)


def test_root_supernode_is_used(system):
    sim, c, big = system
    assert 1 < c.n - c.t0 < c.n  # a dense root, and sparse columns before it
