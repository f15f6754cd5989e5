"""Vectorised sets of closed time intervals, stored as sorted (n, 2) arrays [s]."""

from __future__ import annotations

import math

import numpy as np

from planner import kernels, search_loop


def merge(iv: np.ndarray) -> np.ndarray:
    """Union of intervals as a sorted, disjoint (m, 2) array (touching ones merge)."""
    iv = np.asarray(iv, dtype=float).reshape(-1, 2)
    iv = iv[iv[:, 1] >= iv[:, 0]]
    if len(iv) <= 1:
        return iv.copy()
    iv = iv[np.argsort(iv[:, 0], kind="stable")]
    run_hi = np.maximum.accumulate(iv[:, 1])
    new_block = np.concatenate([[True], iv[1:, 0] > run_hi[:-1]])
    starts = iv[new_block, 0]
    block_id = np.cumsum(new_block) - 1
    ends = np.full(len(starts), -np.inf)
    np.maximum.at(ends, block_id, iv[:, 1])
    return np.stack([starts, ends], axis=1)


def complement(iv: np.ndarray, lo: float = 0.0, hi: float = np.inf) -> np.ndarray:
    """[lo, hi] minus the interiors of the (merged) intervals ``iv``."""
    m = merge(iv)
    if len(m) == 0:
        return np.array([[lo, hi]])
    starts = np.concatenate([[lo], m[:, 1]])
    ends = np.concatenate([m[:, 0], [hi]])
    out = np.stack([np.maximum(starts, lo), np.minimum(ends, hi)], axis=1)
    keep = out[:, 1] > out[:, 0]
    # a single instant between two blocks is kept only at the borders of [lo, hi]
    return out[keep]


def grouped_gaps(
    group: np.ndarray, iv: np.ndarray, n_groups: int, lo: float = 0.0, hi: float = np.inf
) -> tuple[np.ndarray, np.ndarray]:
    """Per group, the parts of [lo, hi] not covered by that group's intervals.

    Args:
        group: (n,) group index of each interval.
        iv: (n, 2) intervals.
        n_groups: number of groups (groups without intervals are one whole gap).
        lo: start of the horizon.
        hi: end of the horizon.

    Returns:
        (group index (g,), gaps (g, 2)).
    """
    group = np.ascontiguousarray(group, dtype=np.int64)
    iv = np.ascontiguousarray(iv, dtype=float).reshape(-1, 2)
    return kernels.grouped_gaps(group, iv, int(n_groups), float(lo), float(hi))


def earliest_free(forbidden: np.ndarray, lo: float, hi: float) -> float | None:
    """Earliest t in [lo, hi] outside the open interiors of merged ``forbidden``.

    Returns:
        The time, or ``None`` when [lo, hi] is covered.
    """
    f = np.asarray(forbidden, dtype=float).reshape(-1, 2)
    return earliest_free_in(
        np.ascontiguousarray(f[:, 0]), np.ascontiguousarray(f[:, 1]), 0, len(f), lo, hi
    )


def earliest_free_in(
    starts: np.ndarray, ends: np.ndarray, a: int, b: int, lo: float, hi: float
) -> float | None:
    """:func:`earliest_free` of the merged intervals ``starts[a:b]``, ``ends[a:b]``.

    One binary search (the compiled search's own step,
    :func:`planner.search_loop.earliest_free`).
    """
    t = search_loop.earliest_free(starts, ends, a, b, float(lo), float(hi))
    return None if math.isnan(t) else t


def grouped_merge(group: np.ndarray, iv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`merge` within each group, all groups at once.

    Returns:
        (group index (m,), merged intervals (m, 2)), sorted by group then start.
    """
    group = np.ascontiguousarray(group, dtype=np.int64)
    iv = np.ascontiguousarray(iv, dtype=float).reshape(-1, 2)
    return kernels.grouped_merge(group, iv)


def split_groups(group: np.ndarray, iv: np.ndarray, n_groups: int) -> list[np.ndarray]:
    """Intervals sorted by ``group`` split into one (k, 2) array per group 0..n_groups-1."""
    cut = np.searchsorted(group, np.arange(n_groups + 1))
    return [iv[cut[i] : cut[i + 1]] for i in range(n_groups)]
