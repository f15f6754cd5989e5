"""Locate bundled scenarios and models, both in a source checkout and after ``pip install .``."""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent


def _first_existing(*candidates: Path) -> Path:
    for c in candidates:
        if c.is_dir():
            return c
    return candidates[0]


def scenarios_dir() -> Path:
    """Folder of the bundled scenario YAML files."""
    return _first_existing(_HERE / "scenarios", _HERE.parent / "scenarios")


def models_dir() -> Path:
    """Folder of the bundled MJCF robot models."""
    return _first_existing(_HERE / "models", _HERE.parent / "models")


def bundled_scenarios() -> dict[str, Path]:
    """Bundled scenario names (file stem with ``_`` → ``-``) and their files."""
    d = scenarios_dir()
    return {p.stem.replace("_", "-"): p for p in sorted(d.glob("*.yaml"))}
