"""Robot model metadata: the MJCF files in ``models/`` and what mrpp-mj reads from them.

Each model file carries ``<custom><numeric name="mrpp_...">`` entries that the
scenario loader and the world builder use (nominal radius, wheel geometry and
the in-place turn limits the planner's timing needs). They are read with the
standard XML parser so that loading a scenario does not import MuJoCo.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from mrpp_mj.resources import models_dir

#: Models shipped in ``models/`` (file stem = model name).
MODELS = ("holonomic", "diff_drive")

#: Fraction of the wheels' top speed the planner may use for travel; the rest
#: is headroom for the tracking controller's corrections and turning.
SPEED_HEADROOM = 0.8


@dataclass(frozen=True)
class ModelInfo:
    """What mrpp-mj needs to know about a robot model.

    Attributes:
        name: model name.
        path: its MJCF file.
        nominal_radius: chassis radius in the file [m].
        numerics: every ``mrpp_*`` custom numeric (name without the prefix).
    """

    name: str
    path: Path
    nominal_radius: float
    numerics: dict[str, float]

    @property
    def turns_in_place(self) -> bool:
        """True for models that must face their direction of travel."""
        return "max_yaw_rate" in self.numerics

    @property
    def min_radius(self) -> float:
        """Smallest radius the model is built at [m] (0 if the file sets none)."""
        return self.numerics.get("min_radius", 0.0)

    @property
    def max_speed(self) -> float:
        """Highest travel speed the planner may ask for [m/s] (inf if unbounded)."""
        if "max_wheel_speed" not in self.numerics:
            return float("inf")
        return SPEED_HEADROOM * self.numerics["max_wheel_speed"] * self.numerics["wheel_radius"]

    @property
    def drive(self) -> tuple[float, float] | None:
        """The drive's acceleration authority [m/s²] and its loss per unit of speed [1/s].

        The model's force limit and its damping, each divided by the mass (the
        same at every size); None for models that declare no such drive.
        """
        if "drive_acceleration" not in self.numerics:
            return None
        return self.numerics["drive_acceleration"], self.numerics.get("drive_loss", 0.0)


def peak_drive_demand(
    max_velocity: float, max_acceleration: float, max_jerk: float, loss: float
) -> float:
    """The most a rest-to-rest move asks of a lossy drive: max over time of ``a + loss·v``.

    A time-optimal jerk-limited move ramps its acceleration up to
    ``a_p = min(max_acceleration, sqrt(max_velocity · max_jerk))``, holds it and
    ramps it down while its speed reaches ``max_velocity``. ``a + loss·v`` grows
    until the ramp-down, over which (time ``τ`` from its start)
    ``f(τ) = a_p − jτ + loss·(v₁ + a_p τ − jτ²/2)``, ``v₁ = max_velocity − a_p²/(2j)``,
    peaks at ``τ* = a_p/j − 1/loss`` (clipped to the ramp). A shorter move that
    never reaches ``max_velocity`` asks less; braking is helped by the loss.

    Returns:
        the peak demand [m/s²] over the moves of every length.
    """
    v, j = max_velocity, max_jerk
    a_p = min(max_acceleration, math.sqrt(v * j))
    v1 = v - a_p * a_p / (2 * j)
    tau = 0.0 if loss <= 0 else min(max(a_p / j - 1 / loss, 0.0), a_p / j)
    return a_p - j * tau + loss * (v1 + a_p * tau - j * tau * tau / 2)


def model_path(name: str) -> Path:
    """The MJCF file of a bundled model."""
    return models_dir() / f"{name}.xml"


@cache
def model_info(name: str) -> ModelInfo:
    """Metadata of a bundled model (read once).

    Raises:
        FileNotFoundError: no such model file.
    """
    path = model_path(name)
    root = ET.parse(path).getroot()
    nums: dict[str, float] = {}
    for el in root.iter("numeric"):
        key = el.get("name", "")
        if key.startswith("mrpp_"):
            nums[key[len("mrpp_") :]] = float(el.get("data", "nan").split()[0])
    return ModelInfo(name, path, nums.get("nominal_radius", 0.25), nums)
