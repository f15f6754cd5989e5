"""Decentralised estimate of λ₂: distributed power iteration with average consensus.

Each robot i keeps one number x_i (its entry of the Fiedler-vector estimate)
and talks only to its communication neighbours. One power iteration is

1. y = x − α L x: one exchange of x with the neighbours (L the weighted
   Laplacian; α = 1 / (2 d_max), valid because λ_max ≤ 2 d_max for weights
   ≤ 1; d_max, the largest degree, is agreed by max-consensus, N − 1 rounds);
2. the mean of y is removed, estimated by ``rounds`` steps of Metropolis
   average consensus (each one exchange with the neighbours);
3. the means of y² and of y·(L y) are estimated the same way (one more
   exchange for L y); robot i's estimate is their ratio, the Rayleigh
   quotient λ̂_i = avg(y L y) / avg(y²), and x = y / √avg(y²).

(The growth factor ‖y‖ / ‖x‖ = 1 − αλ₂ would also give λ₂, but it divides
consensus errors by α; the Rayleigh quotient does not amplify them.)

Since (I − αL) has eigenvalue 1 − αλ₂ on the Fiedler vector and smaller
ones on the rest of the space orthogonal to the constant vector, x converges
to the Fiedler vector and √(mean y²) to 1 − αλ₂ (Yang et al., "Decentralized
estimation and control of graph connectivity for mobile sensor networks",
Automatica 46(2), 2010, use the continuous-time analogue). The iteration is
warm-started from sample to sample, so it tracks a slowly changing graph.

Limits, by construction: a robot only ever sees its own component, so on a
disconnected graph every robot estimates λ₂ of *its component*, not 0; and
with a finite number of consensus rounds the estimates differ from robot to
robot. The executor records them beside the exact λ₂ so the error is visible.
"""

from __future__ import annotations

import numpy as np


def metropolis(weights: np.ndarray) -> np.ndarray:
    """Metropolis–Hastings consensus matrix of a graph (doubly stochastic, local)."""
    adj = weights > 0
    deg = adj.sum(axis=1)
    m = np.where(adj, 1.0 / (1.0 + np.maximum(deg[:, None], deg[None, :])), 0.0)
    np.fill_diagonal(m, 0.0)
    np.fill_diagonal(m, 1.0 - m.sum(axis=1))
    return m


class DistributedLambda2:
    """Per-robot λ₂ estimates from neighbour-to-neighbour exchanges only.

    Attributes:
        n: team size.
        iterations: power iterations per :meth:`update`.
        rounds: consensus rounds per average.
        alpha: power-iteration step (1 / n).
        estimate: (n,) last estimates λ̂_i.
        exchanges: neighbour exchanges per robot so far.
    """

    def __init__(self, n: int, iterations: int = 5, rounds: int | None = None, seed: int = 0):
        self.n = n
        self.iterations = iterations
        self.rounds = rounds if rounds is not None else max(4 * n, 16)
        rng = np.random.default_rng(seed)
        x = rng.normal(size=n)
        x -= x.mean()
        # a team of one has no λ₂ to estimate (its x is 0): its estimate stays 0
        self.x = x / np.sqrt(np.mean(x * x)) if n > 1 else np.zeros(n)
        self.estimate = np.zeros(n)
        self.exchanges = 0
        self._graph: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def update(self, weights: np.ndarray) -> np.ndarray:
        """Run the iterations on the current graph (N, N weights); return the estimates."""
        w = np.asarray(weights, dtype=float)
        if self.n < 2:
            return self.estimate
        if self._graph is not None and np.array_equal(w, self._graph[0]):
            ops, avg = self._graph[1], self._graph[2]  # the same graph: the same local operators
        else:
            deg = (w > 0).sum(axis=1)
            alpha = 1.0 / (2.0 * max(int(deg.max()), 1))  # after max-consensus on the degree
            lap = -w
            np.fill_diagonal(lap, w.sum(axis=1))
            # consensus over `rounds` exchanges: applying M that often is M^rounds
            avg = np.linalg.matrix_power(metropolis(w), self.rounds)
            step = np.eye(self.n) - alpha * lap  # one exchange: y = x - α L x
            centre: np.ndarray = step - avg @ step  # ... then the consensus mean removed
            # y and L y from one product (L y is one more exchange of y)
            ops = np.concatenate([centre, lap @ centre])
            self._graph = (w.copy(), ops, avg)
        x = self.x
        est = self.estimate
        n = self.n
        for _ in range(self.iterations):
            z = (ops @ x).reshape(2, n)  # rows: y, L y
            y = z[0]
            # rows y², y·(L y); both averages share their consensus rounds (avg is symmetric)
            means = (z * y) @ avg
            sq = np.maximum(means[0], 1e-300)
            est = means[1] / sq
            x = y / np.sqrt(sq)
        self.x = x
        self.exchanges += (self.n - 1) + self.iterations * (2 + 3 * self.rounds)
        self.estimate = np.maximum(est, 0.0)
        return self.estimate
