"""Means and standard errors of correlated time series by block averaging.

Frames of a trajectory are correlated, so the naive standard error is too small. Following
Flyvbjerg & Petersen (J. Chem. Phys. 91, 461, 1989) the series is repeatedly halved into
blocks of B = 2^l frames; the standard error of the block means rises with l until blocks
are longer than the correlation time, then plateaus. The level is chosen by the criterion of
Lee, Needs & Towler (Phys. Rev. B 84, 245117, 2011): the smallest B with
B^3 > 2 N (SE_l / SE_0)^4. Series too short to meet it get the largest estimate among levels
with at least ``MIN_BLOCKS`` blocks (the conservative choice). The result is never below
the naive standard error.
"""

from __future__ import annotations

import numpy as np

MIN_BLOCKS = 4


def _levels(x: np.ndarray) -> list[np.ndarray]:
    """Standard error of the mean at every blocking level with >= MIN_BLOCKS blocks."""
    out = []
    while x.shape[0] >= MIN_BLOCKS:
        m = x.shape[0]
        out.append(np.std(x, axis=0, ddof=1) / np.sqrt(m))
        x = 0.5 * (x[0 : m - m % 2 : 2] + x[1 : m - m % 2 : 2])
    return out


def block_stderr(values: np.ndarray) -> np.ndarray:
    """Standard error of the mean of ``values`` along axis 0 (NaN with fewer than 2 samples)."""
    x = np.asarray(values, dtype=np.float64)
    n = x.shape[0]
    if n < 2:
        return np.full(x.shape[1:], np.nan)
    levels = _levels(x)
    if not levels:
        return np.std(x, axis=0, ddof=1) / np.sqrt(n)
    se = np.stack(levels)  # (levels, ...)
    base = np.where(se[0] > 0, se[0], 1.0)
    sizes = (2.0 ** np.arange(len(levels))).reshape((-1,) + (1,) * (se.ndim - 1))
    ok = sizes**3 > 2.0 * n * (se / base) ** 4
    first = np.where(ok.any(axis=0), ok.argmax(axis=0), -1)
    fallback = se.max(axis=0)
    chosen = np.take_along_axis(se, np.maximum(first, 0)[None, ...], axis=0)[0]
    # correlations only make the error larger: never report less than the naive estimate
    return np.maximum(np.where(first >= 0, chosen, fallback), se[0])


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
