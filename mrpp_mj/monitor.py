"""Online connectivity monitor: λ₂ of the communication graph from simulated ranges.

At every monitor sample the executor hands the measured robot positions to
:meth:`ConnectivityMonitor.sample`, which builds the weighted communication
graph (DESIGN.md weights), computes λ₂ and the Fiedler vector and tracks
connectivity transitions (logged as ``connectivity_lost`` /
``connectivity_restored`` events).
"""

from __future__ import annotations

import numpy as np

from planner.connectivity import communication_weights, components, laplacian
from planner.problem import CommunicationSpec

#: λ₂ at or below this counts as disconnected (round-off of a zero eigenvalue).
CONNECTED_ABOVE = 1e-9


class ConnectivityMonitor:
    """λ₂ and Fiedler vector of the team's communication graph, sample by sample.

    Attributes:
        comm: communication model.
        names: robot names.
        lambda2: last λ₂.
        fiedler: last unit Fiedler vector (N,).
        connected: whether the last sample was connected.
        last_components: components (names) at the last transition.
    """

    connected_above = CONNECTED_ABOVE

    def __init__(self, comm: CommunicationSpec, names: tuple[str, ...]) -> None:
        self.comm = comm
        self.names = names
        self.lambda2 = float("nan")
        self.fiedler = np.zeros(len(names))
        self.connected: bool | None = None
        self._changed: str | None = None
        self.last_components: list[list[str]] = []
        self._diag = np.arange(len(names))

    def weights(self, positions: np.ndarray) -> np.ndarray:
        """(N, N) link weights from (N, 2) positions."""
        return communication_weights(positions, self.comm)

    def sample(self, t: float, positions: np.ndarray) -> float:
        """λ₂ of the graph at measured ``positions`` (N, 2); updates the state."""
        n = len(self.names)
        if n < 2:
            self.lambda2 = 0.0
            return 0.0
        w = self.weights(positions)
        vals, vecs = np.linalg.eigh(laplacian(w))
        lam = max(float(vals[1]), 0.0)
        self.lambda2 = lam
        self.fiedler = vecs[:, 1]
        now = lam > CONNECTED_ABOVE
        if self.connected is not None and now != self.connected:
            self._changed = "connectivity_restored" if now else "connectivity_lost"
            self.last_components = components(w > 0, self.names)
        self.connected = now
        return lam

    def transition(self) -> str | None:
        """The transition seen by the last sample, once ("connectivity_lost"/"..._restored")."""
        out, self._changed = self._changed, None
        return out
