import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.connectivity import algebraic_connectivity, fiedler, lambda2_series, link_weights


@st.composite
def graphs(draw):
    n = draw(st.integers(2, 12))
    w = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            if draw(st.booleans()):
                w[i, j] = w[j, i] = draw(st.floats(0.05, 3.0))
    return w


@settings(max_examples=80, deadline=None)
@given(graphs())
def test_lambda2_properties(w):
    lam = algebraic_connectivity(w)
    assert lam >= 0.0
    g = nx.from_numpy_array(w)
    assert (lam > 1e-12) == nx.is_connected(g)
    if nx.is_connected(g):
        ref = nx.algebraic_connectivity(g, weight="weight", tol=1e-12, method="tracemin_lu")
        assert lam == pytest.approx(ref, rel=1e-6, abs=1e-9)
    # adding an edge never lowers λ₂
    n = len(w)
    zeros = np.argwhere(np.triu(w == 0, 1))
    if len(zeros):
        i, j = zeros[0]
        w2 = w.copy()
        w2[i, j] = w2[j, i] = 1.0
        assert algebraic_connectivity(w2) >= lam - 1e-9
    assert lambda2_series(w[None])[0] == pytest.approx(lam, abs=1e-9)
    assert n == w.shape[0]


def test_sparse_large_graph_matches_networkx():
    g = nx.random_geometric_graph(700, 0.09, seed=3)
    comps = max(nx.connected_components(g), key=len)
    g = nx.convert_node_labels_to_integers(g.subgraph(comps))
    w = sp.csr_matrix(nx.to_scipy_sparse_array(g, format="csr"))
    lam, vec = fiedler(w)
    ref = nx.algebraic_connectivity(g, tol=1e-10)
    assert lam == pytest.approx(ref, rel=1e-5)
    assert abs(vec.sum()) < 1e-6 * np.sqrt(len(vec))


def test_weights():
    d = np.array([0.0, 5.0, 6.4, 7.2, 8.0, 8.01])
    assert link_weights(d, 8.0).tolist() == [1, 1, 1, 1, 1, 0]
    s = link_weights(d, 8.0, "smooth", 0.8)
    assert s[0] == 1 and s[2] == 1 and 0 < s[3] < 1 and s[4] == 0 and s[5] == 0
