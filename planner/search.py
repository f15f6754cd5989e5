"""Shortest paths on visibility graphs: Dijkstra (the paper's choice) and A*.

A* with the straight-line heuristic is admissible and consistent on a
Euclidean visibility graph (the triangle inequality holds for every edge), so
it returns the same optimal length as Dijkstra. The paper's claim that A* may
be sub-optimal on a visibility graph is wrong; ``tests/test_search.py`` shows
equal lengths on random maps.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from planner.visibility import VisibilityGraph, segments_blocked_by_groups, visibility_matrix

SearchMethod = Literal["dijkstra", "astar"]


@dataclass(frozen=True)
class GraphPath:
    """A path on a graph.

    Attributes:
        vertices: vertex indices from source to target.
        length: total Euclidean length [m].
    """

    vertices: tuple[int, ...]
    length: float


def distances_to(graph: VisibilityGraph, target: int) -> np.ndarray:
    """Shortest-path length from every vertex to ``target`` (n,) [m]; inf if unreachable."""
    return np.asarray(csgraph.dijkstra(graph.adjacency, directed=False, indices=target))


def dijkstra(graph: VisibilityGraph, source: int, target: int) -> GraphPath | None:
    """Dijkstra's algorithm (scipy's C implementation); ``None`` if unreachable."""
    dist, pred = csgraph.dijkstra(
        graph.adjacency, directed=False, indices=source, return_predecessors=True
    )
    if not np.isfinite(dist[target]):
        return None
    path = [target]
    while path[-1] != source:
        path.append(int(pred[path[-1]]))
    return GraphPath(tuple(reversed(path)), float(dist[target]))


def astar(graph: VisibilityGraph, source: int, target: int) -> GraphPath | None:
    """A* with the Euclidean heuristic; ``None`` if unreachable."""
    pts = graph.points
    h = np.linalg.norm(pts - pts[target], axis=1)
    g = np.full(graph.n_vertices, np.inf)
    parent = np.full(graph.n_vertices, -1)
    g[source] = 0.0
    heap: list[tuple[float, float, int]] = [(float(h[source]), 0.0, source)]
    closed = np.zeros(graph.n_vertices, dtype=bool)
    indptr, indices, data = graph.adjacency.indptr, graph.adjacency.indices, graph.adjacency.data
    while heap:
        _, gu, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == target:
            break
        closed[u] = True
        nbr = indices[indptr[u] : indptr[u + 1]]
        cand = gu + data[indptr[u] : indptr[u + 1]]
        better = cand < g[nbr]
        for v, gv in zip(nbr[better].tolist(), cand[better].tolist(), strict=True):
            g[v] = gv
            parent[v] = u
            heapq.heappush(heap, (gv + float(h[v]), gv, v))
    if not np.isfinite(g[target]):
        return None
    path = [target]
    while path[-1] != source:
        path.append(int(parent[path[-1]]))
    return GraphPath(tuple(reversed(path)), float(g[target]))


def shortest_path(
    graph: VisibilityGraph, source: int, target: int, method: SearchMethod = "dijkstra"
) -> GraphPath | None:
    """Shortest path between two vertices with the chosen method."""
    if method == "dijkstra":
        return dijkstra(graph, source, target)
    if method == "astar":
        return astar(graph, source, target)
    raise ValueError(f"unknown search method {method!r}; choose 'dijkstra' or 'astar'")


def point_to_point(
    graph: VisibilityGraph, start: np.ndarray, goal: np.ndarray
) -> tuple[np.ndarray, float] | None:
    """Shortest path between two free points that need not be graph vertices.

    The points are joined to the vertices they see; one Dijkstra run from a
    virtual goal vertex then gives the answer.

    Args:
        graph: visibility graph.
        start: (2,) [m].
        goal: (2,) [m].

    Returns:
        (waypoints (k, 2) [m], length [m]), or ``None`` if the goal is unreachable.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    vis = graph.visible_from(np.stack([start, goal]))
    if segment_visible(graph, start, goal):
        return np.stack([start, goal]), float(np.linalg.norm(goal - start))
    sv = np.flatnonzero(vis[0])
    gv = np.flatnonzero(vis[1])
    if len(gv) == 0 or len(sv) == 0:
        return None
    n = graph.n_vertices
    d_goal = np.linalg.norm(graph.points[gv] - goal, axis=1)
    legs = sp.csr_matrix(
        (
            np.concatenate([d_goal, d_goal]),
            (np.concatenate([gv, np.full(len(gv), n)]), np.concatenate([np.full(len(gv), n), gv])),
        ),
        shape=(n + 1, n + 1),
    )
    aug = sp.bmat([[graph.adjacency, None], [None, sp.csr_matrix((1, 1))]], format="csr") + legs
    dist, pred = csgraph.dijkstra(aug, directed=False, indices=n, return_predecessors=True)
    total = np.linalg.norm(graph.points[sv] - start, axis=1) + dist[sv]
    best = int(np.argmin(total))
    if not np.isfinite(total[best]):
        return None
    v = int(sv[best])
    path = [start, graph.points[v]]
    while pred[v] != n:
        v = int(pred[v])
        path.append(graph.points[v])
    path.append(goal)
    return np.asarray(path), float(total[best])


def segment_visible(graph: VisibilityGraph, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the segment a→b crosses no inflated obstacle interior."""
    ok = bool(visibility_matrix(a[None], b[None], graph.cspace.pieces)[0, 0])
    if ok and graph.cspace.merged_groups:
        ok = not bool(segments_blocked_by_groups(a[None], b[None], graph.cspace.merged_groups)[0])
    return ok
