"""Compiled loops for the conflict queries' hot paths (numba).

The planner's conflict queries pair pieces of candidate edges with the
segments of robots planned before, a few million pairs for a 50-robot team:
:func:`separation_forbidden` and :func:`tether_pieces` do that for a batch of
edges in one pass each; :func:`arc_windows`, :func:`grouped_gaps` and
:func:`grouped_merge` serve the rest of the search. As numpy array
expressions every pair cost dozens of passes over temporary arrays; these
loops do the same arithmetic once per pair, in the same order (no fast-math),
so the results are the same floating-point numbers as those expressions. The
expressions themselves (the planner's code before these loops) are kept in
``tests/reference.py``, checked against dense sampling and compared with
these loops number for number.

The modules, each using only those before it:

- :mod:`~planner.kernels.columns`: the column tuples the loops take;
- :mod:`~planner.kernels.ranges`: where segments meet discs and capsules,
  and the times robots are in arc ranges (:func:`arc_windows`);
- :mod:`~planner.kernels.grouping`: a stable merge sort, and gaps and merges
  of intervals per group;
- :mod:`~planner.kernels.pairs`: the pieces of an edge's motion and the
  traffic segments each may meet;
- :mod:`~planner.kernels.separation`: the separation pass;
- :mod:`~planner.kernels.tether`: the tether and line-of-sight passes;
- :mod:`~planner.kernels.batch`: a batch of edges through all of them
  (:func:`batch_forbidden`, which the search loop of
  :mod:`planner.search_loop` calls).

Compiled on first use and cached on disk (``cache=True``): :func:`warm_up`.
Numba checks a cached function against its own source file only, not against
the functions it calls: the search loop's cache kept an old
:func:`batch_forbidden` after an edit of ``batch.py`` alone (stop 39, found
when a plan failed the checker). So the caches of these modules are
dropped whenever any of their sources changes (:func:`_drop_stale_caches`).
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np

from planner.kernels.batch import batch_forbidden, edge_batch, standing_windows
from planner.kernels.columns import INF, Profiles, Segments, Tables
from planner.kernels.grouping import group_cuts, grouped_gaps, grouped_merge
from planner.kernels.ranges import arc_windows, capsule_chord, disc_chord, point_ranges
from planner.kernels.separation import separation_forbidden
from planner.kernels.tether import sight_pieces, tether_pieces

__all__ = [
    "INF",
    "Profiles",
    "Segments",
    "Tables",
    "arc_windows",
    "batch_forbidden",
    "capsule_chord",
    "disc_chord",
    "edge_batch",
    "group_cuts",
    "grouped_gaps",
    "grouped_merge",
    "point_ranges",
    "separation_forbidden",
    "sight_pieces",
    "standing_windows",
    "tether_pieces",
    "warm_up",
]


def _drop_stale_caches(here: Path | None = None) -> None:
    """Delete numba's cache files of the compiled modules when their sources changed.

    One stamp, the hash of every module with compiled functions (these and
    :mod:`planner.search_loop`), kept with the cache files; where the
    package's directories are not writable (an installed copy) nothing is
    done: numba then caches elsewhere, and a new version is a new install.
    ``here``: this package's directory (for tests).
    """
    here = here or Path(__file__).resolve().parent
    sources = [*sorted(here.glob("*.py")), here.parent / "search_loop.py"]
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources if p.exists())).hexdigest()
    caches = [here / "__pycache__", here.parent / "__pycache__"]
    stamp = caches[0] / "kernels.stamp"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        for d in caches:
            for f in [*d.glob("*.nbi"), *d.glob("*.nbc")]:
                f.unlink(missing_ok=True)
        caches[0].mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass


_drop_stale_caches()


def warm_up() -> float:
    """Compile every loop the search uses, or load it from numba's on-disk cache.

    Runs each on a one-row input of the types the search passes. The first call
    after an installation compiles (60-75 s on the development VM, the search
    loop of :mod:`planner.search_loop` included); then it loads the cache
    (well under a second). Of that, numba's own inlining (``inline="always"``)
    of helpers on scalars only cost about a tenth: LLVM inlines those anyway;
    helpers taking arrays stay inlined by numba, since a compiled call
    reference-counts its arrays.

    Returns:
        the time it took [s].
    """
    t0 = time.perf_counter()
    f1, f2, i1 = np.zeros(1), np.zeros((1, 2)), np.zeros(1, dtype=np.int64)
    f7 = np.zeros((1, 7))
    prof = (f7, f7, f7, f7, f7, f1, f1)
    segs = (f2, f2, f2, f1, f1, i1, np.zeros((1, 4)), f1)
    tables = (f1, f1, f1, i1, np.ones(1, dtype=np.int64))
    separation_forbidden(f2, f2, f1, prof, 0.1, f1, f2, f1, 0.0, 0.0, segs, tables, f1, f1)
    # the search's neighbours are int64 (the graph's CSR indices converted)
    nbr = i1
    idx = edge_batch(np.ones(1), 0.0, 0, f1, f1, nbr, 12)
    group_cuts(i1, 1)
    o3 = np.zeros((1, 3, 2))
    sight_obs = (o3, i1, o3, f2, np.zeros((1, 4)), f1)
    separation = (0.1, f1, f2, f1, 0.0, 0.0, segs, tables, f1)
    edges = (f2, 0, nbr, f1, idx, prof)
    for tethered, sight in ((False, False), (True, False), (True, True)):
        batch_forbidden(
            edges, separation, True, tethered, 1.0, 0.3, f1, segs, np.zeros((2, 1)), sight,
            sight_obs, np.zeros((1, 6)), sight_obs, INF, f1,
        )  # fmt: skip
    standing_windows(i1, f1, f1, f2, f2, f1, np.zeros(1, dtype=np.bool_), np.zeros((1, 6)), f1, 0.0)
    tether_pieces(
        f2, f2, f1, prof, np.ones(1), f1, np.zeros(1, dtype=bool), 0.0, segs, tables, f1,
        np.zeros((2, 1)), True,
    )  # fmt: skip
    arc_windows(f1, f1, f1, i1, np.ones(1, dtype=np.int64), i1, f1, f1, f1)
    grouped_gaps(i1, f2, 1, 0.0, INF)
    grouped_merge(i1, f2)
    point_ranges(f2, f2, f2, f1, np.zeros((1, 4)), f1)
    sight_pieces(f2, f2, f2, f1, f1, f1, o3, i1, o3, f2, np.zeros((1, 4)), f1)
    from planner import search_loop  # it imports this module

    search_loop.warm_up()
    return time.perf_counter() - t0
