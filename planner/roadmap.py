"""The paper's roadmap step made concrete: grow a well-connected roadmap.

The paper splits the workspace graph into components and "adds the best edges
by λ₂". Here the roadmap starts from the minimum spanning tree (forest) of the
visibility graph and visibility edges are added one at a time by the
Fiedler-vector rule of Ghosh & Boyd ("Growing well-connected graphs", 2006):
add the candidate edge (i, j) maximising (v_i - v_j)², where v is the Fiedler
vector of the current roadmap's Laplacian — the first-order increase of λ₂.
After every addition λ₂ and each robot's shortest-path length are recorded,
until the full visibility graph is reached.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from planner.connectivity import fiedler
from planner.visibility import VisibilityGraph


@dataclass(frozen=True)
class RoadmapStep:
    """State after one edge addition.

    Attributes:
        n_added: edges added to the spanning tree so far.
        edge: the edge added at this step (``None`` for the tree itself).
        lambda2: λ₂ of the (unweighted) roadmap.
        lengths: per (start, goal) pair, shortest-path length on the roadmap [m].
    """

    n_added: int
    edge: tuple[int, int] | None
    lambda2: float
    lengths: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (unreachable lengths are ``null``)."""
        return {
            "n_added": self.n_added,
            "edge": list(self.edge) if self.edge else None,
            "lambda2": self.lambda2,
            "lengths": [x if np.isfinite(x) else None for x in self.lengths],
        }


def grow_roadmap(
    graph: VisibilityGraph, pairs: list[tuple[int, int]], max_edges: int | None = None
) -> list[RoadmapStep]:
    """Grow the roadmap from the MST of ``graph`` by the Fiedler rule.

    Args:
        graph: the visibility graph (candidate edges).
        pairs: (start, goal) vertex pairs whose path lengths are reported.
        max_edges: stop after this many additions (default: all edges).

    Returns:
        One step for the tree, then one per added edge.
    """
    full = graph.adjacency
    tree = csgraph.minimum_spanning_tree(full)
    tree = ((tree + tree.T) > 0).astype(float)
    weights = sp.csr_matrix(full.multiply(tree))
    in_roadmap = {(int(i), int(j)) for i, j in zip(*sp.triu(weights).nonzero(), strict=True)}
    cand = [(int(i), int(j)) for i, j in graph.edges if (int(i), int(j)) not in in_roadmap]
    cand_arr = np.array(cand, dtype=int).reshape(-1, 2)
    lengths_full = (
        np.asarray(full[cand_arr[:, 0], cand_arr[:, 1]]).ravel() if len(cand) else np.zeros(0)
    )
    adj = (weights > 0).astype(float).toarray()
    w = weights.tolil()
    starts = [p[0] for p in pairs]

    def lengths() -> tuple[float, ...]:
        if not pairs:
            return ()
        d = csgraph.dijkstra(w.tocsr(), directed=False, indices=starts)
        return tuple(float(d[k, g]) for k, (_, g) in enumerate(pairs))

    steps = [RoadmapStep(0, None, fiedler(adj)[0], lengths())]
    remaining = np.ones(len(cand_arr), dtype=bool)
    limit = len(cand_arr) if max_edges is None else min(max_edges, len(cand_arr))
    for k in range(limit):
        _, v = fiedler(adj)
        gain = (v[cand_arr[:, 0]] - v[cand_arr[:, 1]]) ** 2
        gain[~remaining] = -1.0
        best = int(np.argmax(gain))
        i, j = (int(x) for x in cand_arr[best])
        remaining[best] = False
        adj[i, j] = adj[j, i] = 1.0
        w[i, j] = w[j, i] = lengths_full[best]
        steps.append(RoadmapStep(k + 1, (i, j), fiedler(adj)[0], lengths()))
    return steps
