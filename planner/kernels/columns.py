"""The column tuples the compiled loops take, and infinity."""

from __future__ import annotations

import math

import numpy as np

INF = math.inf

#: A profile table's columns (t0, p0, v0, a0, jerk, duration, length):
#: :attr:`planner.timing.ProfileTable.columns`.
Profiles = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
#: Traffic segments' columns: :attr:`planner.traffic.Traffic.columns`.
Segments = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]
#: Traffic arc tables (times, shifted arcs, shift, first row, end row per robot).
Tables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
