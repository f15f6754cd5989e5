"""Online connectivity monitor: λ₂ of the communication graph from simulated ranges.

At every monitor sample the executor hands the robot positions read from the
simulation to :meth:`ConnectivityMonitor.sample`, which measures every
pairwise range (optionally with Gaussian noise ``communication.range_noise``
and per-link dropout ``communication.dropout``, a lost packet holding the
link for ``communication.link_timeout``; links blocked by obstacles
(MuJoCo ray casts, ``communication.line_of_sight``) or dropped by a
``link_drop`` fault carry nothing), builds the weighted communication graph
of the robots still alive (DESIGN.md weights), computes λ₂ and, on demand,
the Fiedler vector, and tracks connectivity transitions (logged as
``connectivity_lost`` / ``connectivity_restored`` events).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dsyevr

from planner.connectivity import components, link_weights
from planner.problem import CommunicationSpec

#: λ₂ at or below this counts as disconnected (round-off of a zero eigenvalue).
CONNECTED_ABOVE = 1e-9


class ConnectivityMonitor:
    """λ₂ and Fiedler vector of the team's communication graph, sample by sample.

    Attributes:
        comm: communication model.
        names: robot names.
        lambda2: last λ₂.
        connected: whether the last sample was connected.
        last_components: components (names) at the last transition.
    """

    connected_above = CONNECTED_ABOVE

    def __init__(self, comm: CommunicationSpec, names: tuple[str, ...], seed: int = 0) -> None:
        self.comm = comm
        self.names = names
        self.rng = np.random.default_rng(seed)
        exact = comm.range_noise == 0.0 and comm.dropout == 0.0
        self._fast = exact and comm.weight == "binary"
        self._last_adj: np.ndarray | None = None
        self.last_d2 = np.zeros((len(names), len(names)))
        self.last_weights = np.zeros((len(names), len(names)))
        #: time of the last sample at which the measured graph changed
        self.graph_changed_at = 0.0
        self._iu = np.triu_indices(len(names), 1)
        self.lambda2 = float("nan")
        self._r2 = float(comm.range) ** 2
        self._lap = np.zeros((len(names), len(names)))
        self._fiedler: np.ndarray | None = None
        self.connected: bool | None = None
        self._changed: str | None = None
        self.last_components: list[list[str]] = []
        self._diag = np.arange(len(names))
        # per link: when its packet was last heard and the weight it had then (dropout)
        self._heard_at = np.full((len(names), len(names)), -np.inf)
        self._heard_w = np.zeros((len(names), len(names)))

    def measured_weights(
        self, d2: np.ndarray, blocked: np.ndarray | None = None, t: float = 0.0
    ) -> np.ndarray:
        """(N, N) weights at time ``t`` from squared true ranges ``d2``.

        Measured ranges get the noise; a link whose packet is lost (``dropout``) keeps
        the weight it had when last heard for ``link_timeout``, then carries nothing;
        blocked links (line of sight, link faults) carry nothing at once.
        """
        n = len(d2)
        dist = np.sqrt(d2)
        if self.comm.range_noise > 0:
            noise = np.zeros((n, n))
            noise[self._iu] = self.rng.normal(0.0, self.comm.range_noise, len(self._iu[0]))
            dist = np.abs(dist + noise + noise.T)
        w = link_weights(dist, self.comm.range, self.comm.weight, self.comm.smooth_from)
        lost = np.zeros((n, n), dtype=bool)
        if self.comm.dropout > 0:
            lost[self._iu] = self.rng.random(len(self._iu[0])) < self.comm.dropout
            lost |= lost.T
            heard = ~lost
            self._heard_at[heard] = t
            self._heard_w[heard] = w[heard]
            held = lost & (t - self._heard_at <= self.comm.link_timeout + 1e-9)
            w = np.where(held, self._heard_w, w)
            lost &= ~held
        if blocked is not None:
            lost |= blocked
        w = np.where(lost, 0.0, w)
        w[self._diag, self._diag] = 0.0
        return w

    def in_range(self, positions: np.ndarray) -> np.ndarray:
        """(..., N, N) links within range (true ranges, diagonal True) of stacked positions."""
        diff = positions[..., :, None, :] - positions[..., None, :, :]
        return np.einsum("...ijk,...ijk->...ij", diff, diff) <= self._r2

    @property
    def fiedler(self) -> np.ndarray:
        """Unit Fiedler vector (N,) of the last sample (computed on demand)."""
        if self._fiedler is None:
            self._fiedler = np.linalg.eigh(self._lap)[1][:, 1] if len(self.names) >= 2 else None
        return self._fiedler if self._fiedler is not None else np.zeros(len(self.names))

    def sample(
        self,
        t: float,
        positions: np.ndarray,
        alive: np.ndarray | None = None,
        blocked: np.ndarray | None = None,
    ) -> float:
        """λ₂ of the graph of the ``alive`` robots at ``positions`` (N, 2); updates the state.

        Args:
            t: time [s].
            positions: (N, 2) robot centres [m].
            alive: (N,) robots still in the team (default all).
            blocked: (N, N) links that carry nothing (line of sight, link faults).
        """
        n = len(self.names)
        if n < 2:  # λ₂ is undefined for a single robot
            self.lambda2 = float("nan")
            return self.lambda2
        diff = positions[:, None, :] - positions[None, :, :]
        self.last_d2 = d2 = np.einsum("ijk,ijk->ij", diff, diff)
        if self._fast and blocked is None and (alive is None or alive.all()):
            # binary weights from exact ranges: λ₂ depends on the adjacency only, and the
            # adjacency rarely changes between samples, so the eigenvalue is reused
            adj = d2 <= self._r2
            if self._last_adj is not None and not np.not_equal(adj, self._last_adj).any():
                self._changed = None
                return self.lambda2
            self._last_adj = adj
            # binary weights of exact ranges: the adjacency itself (d² ≤ R² is d ≤ R)
            w = adj.astype(float)
            np.fill_diagonal(w, 0.0)
            self.graph_changed_at = t
        else:
            self._last_adj = None
            w = self.measured_weights(d2, blocked, t)
            if not np.array_equal(w, self.last_weights):
                self.graph_changed_at = t
        self.last_weights = w
        names: list[str] | tuple[str, ...] = self.names
        if alive is not None and not alive.all():
            keep = np.flatnonzero(alive)
            if len(keep) < 2:
                self.lambda2 = float("nan")
                return self.lambda2
            w = w[np.ix_(keep, keep)]
            names = [self.names[i] for i in keep]
        lap = -w
        np.fill_diagonal(lap, w.sum(axis=1))
        # only the second-smallest eigenvalue: LAPACK's dsyevr with an index range
        vals, _, _, _, info = dsyevr(lap, compute_v=0, range="I", il=2, iu=2)
        lam = max(float(vals[0] if info == 0 else np.linalg.eigvalsh(lap)[1]), 0.0)
        self._lap, self._fiedler = lap, None
        return self._update(lam, w, names)

    def _update(self, lam: float, w: np.ndarray, names: list[str] | tuple[str, ...]) -> float:
        self.lambda2 = lam
        now = lam > CONNECTED_ABOVE
        if self.connected is not None and now != self.connected:
            self._changed = "connectivity_restored" if now else "connectivity_lost"
            self.last_components = components(w > 0, tuple(names))
        self.connected = now
        return lam

    def transition(self) -> str | None:
        """The transition seen by the last sample, once ("connectivity_lost"/"..._restored")."""
        out, self._changed = self._changed, None
        return out


class ReferenceBands:
    """Per row of a reference table: the reference adjacency and its margin.

    For the reference positions of row k, ``margin2[k]`` is the square of the
    smallest distance by which any pair's reference distance stays inside its
    band: (sep, R] when the pair is in range R, (max(sep, R), ∞) when not
    (``sep`` the separation-slack threshold of the pair). If every robot is
    within ε of its reference and 2ε is below that margin, every measured
    distance lies in the same band (triangle inequality), so the measured
    adjacency is the reference adjacency ``keys[k]`` (packed bits of the upper
    triangle) and no pair is below its separation threshold — without
    computing a single pairwise distance. Rows are computed lazily in chunks.

    Args:
        pos: (K, N, 2) reference positions.
        range_: communication range R [m].
        sep: (N, N) separation-slack thresholds [m] (upper triangle used).
    """

    CHUNK = 256
    #: absorbs round-off in the distances (a margin below it counts as none)
    EPS = 1e-9

    def __init__(self, pos: np.ndarray, range_: float, sep: np.ndarray) -> None:
        self.pos = pos
        n = pos.shape[1]
        self._iu = np.triu_indices(n, 1)
        self._r = float(range_)
        self._r2 = self._r**2
        self._sep = sep[self._iu]
        self._far = np.maximum(self._sep, self._r)
        self.margin2 = np.full(len(pos), -1.0)
        self.keys: list[bytes | None] = [None] * len(pos)

    def row(self, k: int, stride: int = 1) -> tuple[float, bytes]:
        """(margin², adjacency key) of row k; computes rows k, k + stride, ... when new."""
        key = self.keys[k]
        if key is None:
            key = self._fill(k, stride)
        return float(self.margin2[k]), key

    def key_of(self, adj: np.ndarray) -> bytes:
        """The key of a measured (N, N) adjacency."""
        return np.packbits(adj[self._iu]).tobytes()

    def _fill(self, k: int, stride: int) -> bytes:
        rows = np.arange(k, min(len(self.pos), k + stride * self.CHUNK), stride)
        p = self.pos[rows]
        i, j = self._iu
        x, y = p[..., 0], p[..., 1]
        dx = np.take(x, i, axis=1) - np.take(x, j, axis=1)  # (B, P)
        dy = np.take(y, i, axis=1) - np.take(y, j, axis=1)
        d2 = dx * dx + dy * dy
        d = np.sqrt(d2)
        linked = d2 <= self._r2
        slack = np.where(linked, np.minimum(d - self._sep, self._r - d), d - self._far)
        s = (slack.min(axis=1) if slack.shape[1] else np.full(len(p), np.inf)) - self.EPS
        self.margin2[rows] = np.where(s > 0, s * s, -1.0)
        packed = np.packbits(linked, axis=1)
        keys = self.keys
        for row, bits in zip(rows.tolist(), packed, strict=True):
            keys[row] = bits.tobytes()
        key = self.keys[k]
        assert key is not None
        return key
