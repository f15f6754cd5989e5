"""Atomic file writing for run records (contract 3 of DESIGN.md).

Every file is written to a temporary file in the same folder and renamed over
the target, so a reader (or an interrupted run) never sees a half-written file.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def _tmp_for(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(name)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    path = Path(path)
    tmp = _tmp_for(path)
    try:
        tmp.write_text(text)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def jsonable(obj: Any) -> Any:
    """Plain-JSON version of ``obj`` (numpy scalars/arrays, non-finite floats → None)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def write_json_atomic(path: str | Path, doc: Any, indent: int | None = 1) -> Path:
    """Write ``doc`` as JSON to ``path`` atomically (non-finite numbers become null)."""
    return write_text_atomic(path, json.dumps(jsonable(doc), indent=indent) + "\n")


def write_npz_atomic(path: str | Path, **arrays: np.ndarray) -> Path:
    """Write arrays to a ``.npz`` file atomically."""
    path = Path(path)
    tmp = _tmp_for(path)
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


class EventLog:
    """Append-only ``events.jsonl`` (one JSON object per line, flushed per event).

    Events are also kept in memory (``events``) for the summary.
    """

    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path is not None else None
        self.events: list[dict[str, Any]] = []
        self._fh = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "w")

    def log(self, t: float, kind: str, **details: Any) -> dict[str, Any]:
        """Record an event at simulated time ``t``."""
        ev = {"t": round(float(t), 6), "kind": kind, **jsonable(details)}
        self.events.append(ev)
        if self._fh is not None:
            self._fh.write(json.dumps(ev) + "\n")
            self._fh.flush()
        return ev

    def count(self, kind: str) -> int:
        """Number of events of one kind."""
        return sum(1 for e in self.events if e["kind"] == kind)

    def close(self) -> None:
        """Close the file."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
