"""Algebraic connectivity λ₂ of weighted communication graphs.

λ₂ is the second-smallest eigenvalue of the weighted Laplacian L = D - W. It
is 0 exactly when the graph is disconnected, never negative, and adding an
edge (or raising a weight) never lowers it. Small graphs use a dense
symmetric eigen-solver; large sparse graphs use LOBPCG on the Laplacian with
the constant vector deflated.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from scipy.sparse.linalg import lobpcg

from planner.problem import CommunicationSpec
from planner.sight import links_blocked

DENSE_LIMIT = 400


def link_weights(
    distances: np.ndarray,
    comm_range: float,
    weight: Literal["binary", "smooth"] = "binary",
    smooth_from: float = 0.8,
) -> np.ndarray:
    """Edge weights from centre distances (DESIGN.md).

    ``binary``: 1 where ``d <= R``. ``smooth``: 1 up to ``smooth_from * R``,
    then a cosine ramp to 0 at ``R`` (continuously differentiable).

    Args:
        distances: any shape [m].
        comm_range: communication range R [m].
        weight: weight kind.
        smooth_from: start of the ramp as a fraction of R.

    Returns:
        Weights, same shape, in [0, 1].
    """
    d = np.asarray(distances, dtype=float)
    if weight == "binary":
        return (d <= comm_range).astype(float)
    if weight == "smooth":
        d0 = smooth_from * comm_range
        x = np.clip((d - d0) / max(comm_range - d0, 1e-12), 0.0, 1.0)
        return np.where(d >= comm_range, 0.0, 0.5 * (1.0 + np.cos(np.pi * x)))
    raise ValueError(f"unknown weight {weight!r}; choose 'binary' or 'smooth'")


def communication_weights(
    positions: np.ndarray,
    comm: CommunicationSpec,
    blocked: np.ndarray | None = None,
    obstacles: Sequence[np.ndarray] | None = None,
) -> np.ndarray:
    """Weighted adjacency of the communication graph.

    Args:
        positions: (..., N, 2) robot centres [m].
        comm: communication model.
        blocked: optional (..., N, N) boolean, True where a link carries nothing.
        obstacles: the world's obstacles; with ``comm.line_of_sight`` links
            crossing one carry nothing.

    Returns:
        (..., N, N) symmetric weights with a zero diagonal.
    """
    p = np.asarray(positions, dtype=float)
    d = np.linalg.norm(p[..., :, None, :] - p[..., None, :, :], axis=-1)
    w = link_weights(d, comm.range, comm.weight, comm.smooth_from)
    if obstacles is not None and comm.line_of_sight:
        hidden = links_blocked(p, obstacles)
        blocked = hidden if blocked is None else blocked | hidden
    if blocked is not None:
        w = np.where(blocked, 0.0, w)
    n = p.shape[-2]
    w[..., np.arange(n), np.arange(n)] = 0.0
    return w


def communication_links(
    positions: np.ndarray, comm: CommunicationSpec, obstacles: Sequence[np.ndarray]
) -> np.ndarray:
    """(..., N, N) links: within range and, with ``comm.line_of_sight``, in sight."""
    p = np.asarray(positions, dtype=float)
    linked = np.linalg.norm(p[..., :, None, :] - p[..., None, :, :], axis=-1) <= comm.range
    if comm.line_of_sight:
        linked &= ~links_blocked(p, obstacles)
    return linked


def laplacian(weights: np.ndarray) -> np.ndarray:
    """Weighted Laplacian L = D - W of (..., N, N) symmetric weights."""
    w = np.asarray(weights, dtype=float)
    lap = -w.copy()
    n = w.shape[-1]
    lap[..., np.arange(n), np.arange(n)] = w.sum(axis=-1) - w[..., np.arange(n), np.arange(n)]
    return lap


def algebraic_connectivity(weights: np.ndarray | sp.spmatrix) -> float:
    """λ₂ of one weighted graph given by its (N, N) adjacency.

    Returns 0.0 for graphs with fewer than two vertices' worth of structure
    (N < 2 gives 0 by convention) and for disconnected graphs.
    """
    return float(fiedler(weights)[0])


def fiedler(weights: np.ndarray | sp.spmatrix) -> tuple[float, np.ndarray]:
    """λ₂ and a unit Fiedler vector of one weighted graph.

    Args:
        weights: (N, N) symmetric non-negative adjacency, dense or sparse.

    Returns:
        (λ₂, (N,) eigenvector). Disconnected graphs give λ₂ = 0 exactly and
        a vector separating two components.
    """
    n = weights.shape[0]
    if n < 2:
        return 0.0, np.zeros(n)
    sparse_in = sp.issparse(weights)
    w_sparse = sp.csr_matrix(weights) if sparse_in else sp.csr_matrix(np.asarray(weights))
    n_comp, labels = csgraph.connected_components(w_sparse > 0, directed=False)
    if n_comp > 1:
        v = np.where(labels == labels[0], 1.0, -1.0)
        v -= v.mean()
        return 0.0, v / np.linalg.norm(v)
    if n <= DENSE_LIMIT or not sparse_in:
        lap = laplacian(w_sparse.toarray())
        vals, vecs = scipy.linalg.eigh(lap, subset_by_index=[1, 1])
        return max(float(vals[0]), 0.0), vecs[:, 0]
    lap_s = csgraph.laplacian(w_sparse).astype(float)
    rng = np.random.default_rng(0)
    x = rng.standard_normal((n, 1))
    ones = np.ones((n, 1)) / np.sqrt(n)
    vals, vecs = lobpcg(lap_s, x, Y=ones, largest=False, tol=1e-10, maxiter=2000)
    return max(float(vals[0]), 0.0), vecs[:, 0]


def lambda2_series(weights: np.ndarray) -> np.ndarray:
    """λ₂ of a stack of small graphs (T, N, N) → (T,), vectorised (dense eigvalsh)."""
    w = np.asarray(weights, dtype=float)
    if w.shape[-1] < 2:
        return np.zeros(w.shape[:-2])
    if w.ndim == 3 and len(w) > 1:
        # consecutive samples of a motion often share their graph: solve each run once
        new = np.concatenate([[True], np.any(w[1:] != w[:-1], axis=(1, 2))])
        if not new.all():
            first = np.flatnonzero(new)
            return lambda2_series(w[first])[np.cumsum(new) - 1]
    vals = np.linalg.eigvalsh(laplacian(w))
    lam = np.maximum(vals[..., 1], 0.0)
    # eigvalsh leaves ~1e-15 noise on disconnected graphs: make λ₂ = 0 exact there
    connected = connected_stack(w > 0)
    return np.where(connected, lam, 0.0)


def connected_stack(adj: np.ndarray) -> np.ndarray:
    """Connectivity of each (N, N) boolean adjacency in a stack, by repeated squaring."""
    n = adj.shape[-1]
    reach = adj | np.eye(n, dtype=bool)
    r = reach.astype(np.float64)
    steps = 1
    while steps < n:
        r = np.minimum(r @ r, 1.0)
        steps *= 2
    return np.all(r[..., 0, :] > 0, axis=-1)


def components(adjacency: np.ndarray, names: list[str] | tuple[str, ...]) -> list[list[str]]:
    """Connected components of a boolean (N, N) adjacency, as lists of names."""
    n_comp, labels = csgraph.connected_components(
        sp.csr_matrix(np.asarray(adjacency, dtype=bool)), directed=False
    )
    return [[names[i] for i in np.flatnonzero(labels == c)] for c in range(n_comp)]
