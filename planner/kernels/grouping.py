"""Sorting and grouping time intervals: stable merge sort, gaps and merges per group."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.kernels.columns import INF


@njit(cache=True)
def _merge_sort(order: np.ndarray, lo: int, hi: int, key: np.ndarray) -> None:
    """Sort ``order[lo:hi]`` by ``key[order]``, stably (bottom-up merge sort)."""
    n = hi - lo
    src = np.empty(n, dtype=np.int64)
    for i in range(n):
        src[i] = order[lo + i]
    dst = np.empty(n, dtype=np.int64)
    width = 1
    while width < n:
        left = 0
        while left < n:
            mid = min(left + width, n)
            right = min(left + 2 * width, n)
            i = left
            j = mid
            for k in range(left, right):
                if i < mid and (j >= right or key[src[i]] <= key[src[j]]):
                    dst[k] = src[i]
                    i += 1
                else:
                    dst[k] = src[j]
                    j += 1
            left += 2 * width
        for k in range(n):
            src[k] = dst[k]
        width *= 2
    for i in range(n):
        order[lo + i] = src[i]


@njit(cache=True)
def _group_order(group: np.ndarray, iv: np.ndarray, n_groups: int) -> np.ndarray:
    """Rows sorted by group, then by start, stably.

    The start is compared as the key ``group * span + (start - lo)`` (clipped to
    the finite values' range, as in :mod:`planner.intervals`' sort key): starts
    that key rounds together keep their input order.
    """
    n = len(group)
    lo = INF
    hi = -INF
    for i in range(n):
        for j in range(2):
            x = iv[i, j]
            if math.isfinite(x):
                lo = min(lo, x)
                hi = max(hi, x)
    if lo > hi:
        lo, hi = -1.0, 1.0
    else:
        lo, hi = lo - 1.0, hi + 1.0
    span = hi - lo + 1.0
    key = np.empty(n)
    for i in range(n):
        key[i] = float(group[i]) * span + (min(max(iv[i, 0], lo), hi) - lo)
    # counting sort by group, then insertion sort by key within each group (small)
    start = np.zeros(n_groups + 1, dtype=np.int64)
    for i in range(n):
        start[group[i] + 1] += 1
    for g in range(n_groups):
        start[g + 1] += start[g]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        g = group[i]
        order[fill[g]] = i
        fill[g] += 1
    for g in range(n_groups):
        if start[g + 1] - start[g] > 32:  # a large group: merge sort (stable)
            _merge_sort(order, start[g], start[g + 1], key)
            continue
        for i in range(start[g] + 1, start[g + 1]):
            row = order[i]
            k = key[row]
            j = i - 1
            while j >= start[g] and key[order[j]] > k:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = row
    return order


@njit(cache=True)
def grouped_gaps(
    group: np.ndarray, iv: np.ndarray, n_groups: int, lo: float, hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`planner.intervals.grouped_gaps` (the same gaps in the same order)."""
    n = len(group)
    order = _group_order(group, iv, n_groups)
    # at most: an inner gap per row, a first and a last per group present, one per empty group
    out_g = np.empty(n + 2 * n_groups, dtype=np.int64)
    out = np.empty((n + 2 * n_groups, 2))
    m = 0
    run = -INF
    prev_g = -1
    for i in range(n):  # inner gaps, in sorted order
        row = order[i]
        g = group[row]
        a = iv[row, 0]
        if g == prev_g:
            if a > run:
                out_g[m] = g
                out[m, 0] = run
                out[m, 1] = a
                m += 1
            run = max(run, iv[row, 1])
        else:
            run = iv[row, 1]
            prev_g = g
    first_min = np.full(n_groups, INF)
    last_run = np.full(n_groups, -INF)
    present = np.zeros(n_groups, dtype=np.bool_)
    for i in range(n):
        row = order[i]
        g = group[row]
        present[g] = True
        first_min[g] = min(first_min[g], iv[row, 0])
        last_run[g] = max(last_run[g], iv[row, 1])
    for g in range(n_groups):  # first gaps
        if present[g]:
            out_g[m] = g
            out[m, 0] = lo
            out[m, 1] = first_min[g]
            m += 1
    for g in range(n_groups):  # last gaps
        if present[g]:
            out_g[m] = g
            out[m, 0] = last_run[g]
            out[m, 1] = hi
            m += 1
    for g in range(n_groups):  # groups without intervals: one whole gap
        if not present[g]:
            out_g[m] = g
            out[m, 0] = lo
            out[m, 1] = hi
            m += 1
    keep = 0
    for i in range(m):
        a = max(out[i, 0], lo)
        b = min(out[i, 1], hi)
        if b > a:
            out_g[keep] = out_g[i]
            out[keep, 0] = a
            out[keep, 1] = b
            keep += 1
    return out_g[:keep], out[:keep]


@njit(cache=True)
def grouped_merge(group: np.ndarray, iv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`planner.intervals.grouped_merge` (the same blocks in the same order)."""
    n_groups = 0
    rows = 0
    for i in range(len(group)):
        if iv[i, 1] >= iv[i, 0]:
            rows += 1
            n_groups = max(n_groups, group[i] + 1)
    g_in = np.empty(rows, dtype=np.int64)
    iv_in = np.empty((rows, 2))
    rows = 0
    for i in range(len(group)):
        if iv[i, 1] >= iv[i, 0]:
            g_in[rows] = group[i]
            iv_in[rows, 0] = iv[i, 0]
            iv_in[rows, 1] = iv[i, 1]
            rows += 1
    order = _group_order(g_in, iv_in, n_groups)
    out_g = np.empty(rows, dtype=np.int64)
    out = np.empty((rows, 2))
    m = -1
    run = -INF
    prev_g = -1
    for i in range(rows):
        row = order[i]
        g = g_in[row]
        a, b = iv_in[row, 0], iv_in[row, 1]
        if g != prev_g or a > run:  # a new block
            m += 1
            out_g[m] = g
            out[m, 0] = a
            out[m, 1] = b
            run = b if g != prev_g else max(run, b)
            prev_g = g
        else:
            out[m, 0] = min(out[m, 0], a)
            out[m, 1] = max(out[m, 1], b)
            run = max(run, b)
    return out_g[: m + 1], out[: m + 1]


@njit(cache=True)
def group_cuts(group: np.ndarray, n_groups: int) -> np.ndarray:
    """(n_groups + 1,) where each group starts in rows sorted by ``group`` (and the end)."""
    return np.searchsorted(group, np.arange(n_groups + 1))
