"""Run metrics computed from the recorded arrays (pure numpy; used by the executor)."""

from __future__ import annotations

import numpy as np

#: The decentralised estimate counts as settled this long after the graph last changed [s].
SETTLED_GRAPH = 2.0


def decentralised_error(
    exact: np.ndarray, age: np.ndarray, est: np.ndarray
) -> dict[str, float | int | None]:
    """Relative error of the decentralised λ₂ estimates (all robots, all samples).

    Reported over every sample with a connected graph, and over the *settled*
    samples: the graph unchanged for :data:`SETTLED_GRAPH` seconds before.
    """
    out: dict[str, float | int | None] = {"samples": len(exact)}
    for label, sel in (
        ("", exact > 1e-9),
        ("settled_", (exact > 1e-9) & (age >= SETTLED_GRAPH)),
    ):
        rel = (np.abs(est[sel] - exact[sel, None]) / exact[sel, None]) if len(exact) else est
        rel = rel[np.isfinite(rel)] if len(exact) else np.zeros(0)
        out[f"{label}count"] = int(sel.sum()) if len(exact) else 0
        out[f"{label}median_rel_error"] = float(np.median(rel)) if len(rel) else None
        out[f"{label}p90_rel_error"] = float(np.percentile(rel, 90)) if len(rel) else None
        out[f"{label}max_rel_error"] = float(rel.max()) if len(rel) else None
    return out


def nanmin(x: np.ndarray) -> float | None:
    """Minimum over the defined (finite) values, None if there is none."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.min()) if len(x) else None


def reconnect_times(
    mon_t: np.ndarray, disconnected: np.ndarray, fault_times: list[float]
) -> list[float | None]:
    """Per fault: time from the fault until the team is connected again (None: never)."""
    out: list[float | None] = []
    for ft in fault_times:
        after = mon_t >= ft - 1e-9
        if not after.any():
            out.append(None)
            continue
        seq_t, seq_d = mon_t[after], disconnected[after]
        if not seq_d.any():
            out.append(0.0)
            continue
        first_bad = int(np.argmax(seq_d))
        back = np.flatnonzero(~seq_d[first_bad:])
        out.append(float(seq_t[first_bad + back[0]] - ft) if len(back) else None)
    return out


def arrival_times(t: np.ndarray, pos: np.ndarray, goals: np.ndarray, tol: float) -> np.ndarray:
    """(N,) first time after which each robot stays within ``tol`` of its goal (inf: never)."""
    if len(t) == 0:
        return np.full(len(goals), np.inf)
    out = np.linalg.norm(pos - goals[None], axis=-1) > tol  # (T, N)
    last_out = np.where(out.any(axis=0), len(t) - 1 - np.argmax(out[::-1], axis=0), -1)
    res = np.full(len(goals), np.inf)
    ok = last_out < len(t) - 1
    res[ok] = t[last_out[ok] + 1]
    return res


def min_separation_slack(pos: np.ndarray, radius: np.ndarray, clearance: float) -> float | None:
    """Minimum over time and pairs of centre distance − (r_i + r_j + clearance) [m]."""
    n = pos.shape[1] if pos.ndim == 3 else 0
    if n < 2 or len(pos) == 0:
        return None
    iu, ju = np.triu_indices(n, 1)
    need = radius[iu] + radius[ju] + clearance
    best = np.inf
    for c in range(0, len(pos), 2000):
        p = pos[c : c + 2000]
        dist = np.linalg.norm(p[:, iu] - p[:, ju], axis=-1)
        best = min(best, float((dist - need).min()))
    return best
