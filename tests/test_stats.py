"""Block-averaged standard errors: exact for independent samples, honest for correlated ones."""

import numpy as np

from cfntool.stats import block_stderr, summarize


def test_independent_samples_match_naive_error():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 1, 4096)
    naive = x.std(ddof=1) / np.sqrt(x.size)
    assert naive <= block_stderr(x) < 1.5 * naive


def test_correlated_series_error_grows_towards_the_truth():
    """AR(1) with rho = 0.9: the true standard error is sqrt((1+rho)/(1-rho)) ~ 4.4x the naive one."""
    rng = np.random.default_rng(2)
    rho, n = 0.9, 2**15
    noise = rng.normal(0, 1, n)
    x = np.empty(n)
    x[0] = noise[0]
    for k in range(1, n):
        x[k] = rho * x[k - 1] + noise[k]
    naive = x.std(ddof=1) / np.sqrt(n)
    ratio = block_stderr(x) / naive
    assert 3.3 < ratio < 5.5


def test_summarize_arrays_and_undefined_frames():
    s = summarize(np.array([[1.0, 2.0], [3.0, np.nan], [5.0, 6.0]]))
    assert s["mean"] == [3.0, 4.0] and s["n"] == 2
    assert summarize(np.array([2.0]))["stderr"] != summarize(np.array([2.0]))["stderr"]  # NaN with one sample
    assert summarize(np.zeros((0,)))["n"] == 0


def test_never_below_the_naive_error():
    """A lone spike dropped by the halving (odd length) must not give a zero error."""
    x = np.array([0, 0, 0, 0, 0, 0, 0, 0, 0.04])
    naive = x.std(ddof=1) / 3.0
    assert block_stderr(x) >= naive > 0
