"""Block-Cholesky + two-lane PCG against a dense solve of the same resistance matrix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.reference_sim.dense_resistance import matrix

ORACLE_CONFIG = Path(__file__).parents[1] / "fixtures" / "validation" / "D2N500VF0.76Bidi1.4_0.5Square_1_.dat"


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


def _dense_factor(c):
    """The preconditioner's L (permuted order) as a dense matrix."""
    n = c.n
    out = np.zeros((3 * n, 3 * n))
    for j in range(n):
        out[3 * j:3 * j + 3, 3 * j:3 * j + 3] = np.linalg.inv(c.dinv[j])
        for q in range(c.pcolptr[j], c.pcolptr[j + 1]):
            k = c.prow[q]
            out[3 * k:3 * k + 3, 3 * j:3 * j + 3] = c.pval[q]
    return out


def _fresh_copy(c):
    f = c.fresh()
    f.diag[:] = c.diag
    f.off[:] = c.off
    return f


def test_incomplete_factor_without_dropping_is_the_exact_factor(system):
    sim, c, big = system
    exact, inc = _fresh_copy(c), _fresh_copy(c)
    assert exact.factor(0.0) and inc.factor(0.0, incomplete=True)
    assert exact.pcolptr[-1] == c.nnz_blocks
    # the incomplete one skips the blocks that are exactly zero (fill from candidate pairs out of range)
    assert 0 < inc.pcolptr[-1] <= c.nnz_blocks
    le, li = _dense_factor(exact), _dense_factor(inc)
    assert np.abs(li - le).max() <= 1e-10 * np.abs(le).max()
    b = np.random.default_rng(4).normal(size=(2, 3 * sim.n))
    x = np.zeros((sim.n, 6))
    assert inc.solve(_lanes(c, b), x, 2, 1e-10, 20) == 1


@pytest.mark.parametrize("tau", [3e-3, 0.1, 0.3])
def test_incomplete_factor_is_as_good_a_preconditioner_as_the_thinned_exact_one(system, tau):
    """Dropping as it goes keeps about the blocks that thinning the exact factor keeps, and PCG needs about as
    many iterations with either; it meets the tolerance in every lane against the dense solve."""
    sim, c, big = system
    thinned, inc = _fresh_copy(c), _fresh_copy(c)
    assert thinned.factor(tau) and inc.factor(tau, incomplete=True)
    assert 0 < inc.pcolptr[-1] < c.nnz_blocks
    assert abs(inc.pcolptr[-1] - thinned.pcolptr[-1]) <= 0.1 * thinned.pcolptr[-1]
    b = np.random.default_rng(5).normal(size=(2, 3 * sim.n))
    its = {}
    for name, f in (("thinned", thinned), ("incomplete", inc)):
        x = np.zeros((sim.n, 6))
        its[name] = f.solve(_lanes(c, b), x, 2, 1e-8, 200)
        q = _unlanes(c, x)
        for s in range(2):
            assert np.linalg.norm(big @ q[s] - b[s]) <= 1e-8 * np.linalg.norm(b[s])
    assert its["incomplete"] <= its["thinned"] + 2


def _nearly_singular_system():
    """A 6-node SPD block matrix (random blocks, shifted to 1e-2 above singular) whose incomplete factor at
    tau = 0.5 meets a pivot that is not positive definite (found by search)."""
    from reference_sim.solver import BlockCholesky

    pairs = [(0, 1), (1, 2), (1, 3), (1, 4), (2, 3), (2, 4), (2, 5)]
    rng = np.random.default_rng(3)
    n = 6
    c = BlockCholesky(n, np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))
    big = np.zeros((3 * n, 3 * n))
    blocks = []
    for i, j in pairs:
        m = rng.normal(size=(3, 3))
        blocks.append(m)
        big[3 * i:3 * i + 3, 3 * j:3 * j + 3] = m
        big[3 * j:3 * j + 3, 3 * i:3 * i + 3] = m.T
    big += (1e-2 - np.linalg.eigvalsh(big).min()) * np.eye(3 * n)
    for k in range(n):
        c.diag[c.iperm[k]] = big[3 * k:3 * k + 3, 3 * k:3 * k + 3]
    for p, m in enumerate(blocks):
        c.off[c.slot[p]] = m.T if c.trans[p] else m
    return c, big


def test_incomplete_breakdown_falls_back_on_the_exact_factor():
    from reference_sim.solver import factorize

    c, big = _nearly_singular_system()
    broken = _fresh_copy(c)
    args = (broken.n, broken.t0, broken.diag, broken.off, broken.rowptr, broken.col, broken.parent, broken.colptr,
            broken.lrow, broken.lval, broken.dinv, 0.5, broken.pcolptr, broken.prow, broken.pval)
    assert factorize(*args, True) == -1  # the incomplete factor alone breaks down
    assert factorize(*args, False) > 0  # the matrix is positive definite
    exact, fallback = _fresh_copy(c), _fresh_copy(c)
    assert exact.factor(0.5) and fallback.factor(0.5, incomplete=True)
    assert np.array_equal(fallback.pval, exact.pval) and np.array_equal(fallback.dinv, exact.dinv)
    b = np.random.default_rng(6).normal(size=(2, 3 * c.n))
    x = np.zeros((c.n, 6))
    assert fallback.solve(_lanes(c, b), x, 2, 1e-10, 100) > 0
    q = _unlanes(c, x)
    assert np.linalg.norm(big @ q[0] - b[0]) <= 1e-10 * np.linalg.norm(b[0])


def test_preconditioner_defaults():
    from reference_sim import Params

    assert Params().preconditioner == "incomplete" and Params().precond_drop_in_force == 0.1
    assert Params(integrator="euler").precond_drop_in_force == 3e-3  # PCG tolerance 1e-6: a denser factor
    assert Params(integrator="euler", solver_tol=1e-3).precond_drop_in_force == 0.1
    assert Params(preconditioner="thinned").precond_drop_in_force == 3e-3
    assert Params(precond_drop=0.02).precond_drop_in_force == 0.02


@pytest.mark.parametrize("dim", [2, 3, "oracle"])
def test_minimum_degree_order_is_superlus_order_of_the_graph_laplacian(dim):
    """The order built from the CSC pattern directly (and taken from an incomplete factor) is SuperLU's MMD order
    of the full LU of the dense graph Laplacian + I of the solver's block graph (3D: two nodes per sphere), and a
    permutation; also on the N = 500 oracle configuration."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    from reference_sim import Params, random_configuration, random_configuration_3d, read_lfdem_config
    from reference_sim.dimension import new_simulation
    from reference_sim.solver import minimum_degree_order

    cfg = (random_configuration(60, 0.76, seed=5) if dim == 2 else random_configuration_3d(40, 0.5, seed=5)
           if dim == 3 else read_lfdem_config(ORACLE_CONFIG))
    sim = new_simulation(cfg, Params.preset("lfdem"))
    nodes, pi, pj = sim._solver_graph()
    adjacency = np.zeros((nodes, nodes))
    adjacency[pi, pj] = adjacency[pj, pi] = 1.0
    dense = np.diag(adjacency.sum(axis=1) + 1.0) - adjacency
    lu = spl.splu(sp.csc_matrix(dense), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
    order = minimum_degree_order(nodes, pi, pj)
    assert np.array_equal(np.sort(order), np.arange(nodes))
    assert np.array_equal(order, np.argsort(lu.perm_c))
