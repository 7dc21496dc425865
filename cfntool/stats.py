"""Means and standard errors of correlated time series by block averaging.

Frames of a trajectory are correlated, so the naive standard error is too small. Following
Flyvbjerg & Petersen (J. Chem. Phys. 91, 461, 1989) the series is repeatedly halved into
blocks of 2^l frames; the standard error of the block means rises with l until blocks are
longer than the correlation time, then plateaus. We report the largest estimate among the
levels that still have at least ``MIN_BLOCKS`` blocks (a conservative plateau reading).
"""

from __future__ import annotations

import numpy as np

MIN_BLOCKS = 8


def block_stderr(values: np.ndarray) -> np.ndarray:
    """Standard error of the mean of ``values`` along axis 0 (NaN with fewer than 2 samples)."""
    x = np.asarray(values, dtype=np.float64)
    n = x.shape[0]
    if n < 2:
        return np.full(x.shape[1:], np.nan)
    best = np.std(x, axis=0, ddof=1) / np.sqrt(n)
    while x.shape[0] // 2 >= MIN_BLOCKS:
        m = x.shape[0] // 2
        x = 0.5 * (x[0 : 2 * m : 2] + x[1 : 2 * m : 2])
        best = np.maximum(best, np.std(x, axis=0, ddof=1) / np.sqrt(m))
    return best


def summarize(values: np.ndarray) -> dict[str, object]:
    """{"mean", "stderr", "n"} of a series of scalars or fixed-length arrays (axis 0 = frames).

    NaN marks a frame where a quantity is undefined (e.g. the sliding fraction of a frame
    without frictional contacts): such samples are left out of that component and ``n``
    counts the samples used (the smallest count over components of an array).
    """
    x = np.asarray(values, dtype=np.float64)
    if x.shape[0] == 0:
        nan = np.full(x.shape[1:], np.nan)
        return {"mean": _plain(nan), "stderr": _plain(nan), "n": 0}
    if np.isfinite(x).all():
        return {"mean": _plain(x.mean(axis=0)), "stderr": _plain(block_stderr(x)), "n": int(x.shape[0])}
    flat = x.reshape(x.shape[0], -1)
    mean, err, count = (np.full(flat.shape[1], np.nan) for _ in range(3))
    for c in range(flat.shape[1]):
        col = flat[:, c][np.isfinite(flat[:, c])]
        count[c] = col.size
        if col.size:
            mean[c], err[c] = col.mean(), block_stderr(col)
    shape = x.shape[1:]
    return {"mean": _plain(mean.reshape(shape)), "stderr": _plain(err.reshape(shape)), "n": int(count.min())}


def _plain(a: np.ndarray) -> float | list:
    return float(a) if np.ndim(a) == 0 else np.asarray(a).tolist()
