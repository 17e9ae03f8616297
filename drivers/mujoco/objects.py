"""Objects to grasp: the paper's four, and any cylinder, box or regular prism from a spec."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.vocabulary import OBJECT_FIELDS

Shape = Literal["cylinder", "box", "prism"]
SHAPES: tuple[str, ...] = ("cylinder", "box", "prism")


@dataclass(frozen=True)
class ObjectSpec:
    """A planar object: moves in the finger plane only (x, y, yaw).

    ``diameter`` [m] is the cylinder diameter or the prism's circumscribed diameter;
    ``size_x``/``size_y`` [m] are the box sides; ``mass`` [kg]; ``yaw`` [rad] initial rotation.
    """

    name: str
    shape: Shape
    diameter: float | None = None
    size_x: float | None = None
    size_y: float | None = None
    sides: int | None = None
    mass: float = 0.1
    yaw: float = 0.0
    height: float = 0.04  # [m] extent out of the plane (visual and contact only)

    def __post_init__(self) -> None:
        where = f"objects[{self.name}]"
        if self.shape not in SHAPES:
            raise ConfigError(f"{where}.shape", f"{self.shape!r} is not one of {list(SHAPES)}")
        if self.shape in ("cylinder", "prism"):
            _within(f"{where}.diameter", self.diameter, MIN_SIZE, 0.2, "m")
        if self.shape == "box":
            _within(f"{where}.size_x", self.size_x, MIN_SIZE, 0.2, "m")
            _within(f"{where}.size_y", self.size_y, MIN_SIZE, 0.2, "m")
        if self.shape == "prism" and (
            not isinstance(self.sides, int)
            or isinstance(self.sides, bool)
            or not 3 <= self.sides <= MAX_SIDES
        ):
            raise ConfigError(
                f"{where}.sides", f"must be an integer in [3, {MAX_SIDES}], got {self.sides!r}"
            )
        _within(f"{where}.mass", self.mass, MIN_MASS, 5.0, "kg")
        if not math.isfinite(self.yaw):
            raise ConfigError(f"{where}.yaw_deg", "must be finite")

    def prism_vertices(self) -> list[tuple[float, float, float]]:
        """Vertices [m] of the regular prism (a corner on +x at yaw 0)."""
        r = self.diameter / 2  # type: ignore[operator]
        h = self.height / 2
        ring = [
            (r * math.cos(2 * math.pi * k / self.sides), r * math.sin(2 * math.pi * k / self.sides))
            for k in range(self.sides)  # type: ignore[arg-type]
        ]
        return [(x, y, z) for z in (-h, h) for x, y in ring]


MIN_SIZE = 0.001  # [m] smaller objects are below the fingers' resolution (and MuJoCo's)
MIN_MASS = 0.001  # [kg]
MAX_SIDES = 64


def _within(field: str, value: object, low: float, high: float, unit: str) -> None:
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ConfigError(field, f"must be a number, got {value!r}")
    if not low <= value <= high:
        raise ConfigError(field, f"must be in [{low}, {high}] {unit}, got {value}")


PAPER_OBJECTS: dict[str, ObjectSpec] = {
    "big_cylinder": ObjectSpec("big_cylinder", "cylinder", diameter=0.067, mass=0.15),
    "big_box": ObjectSpec("big_box", "box", size_x=0.057, size_y=0.057, mass=0.15),
    "small_cylinder": ObjectSpec("small_cylinder", "cylinder", diameter=0.047, mass=0.08),
    "small_box": ObjectSpec("small_box", "box", size_x=0.039, size_y=0.039, mass=0.06),
}


def parse_object(data: Any, where: str = "object") -> ObjectSpec:
    """An object from a scenario-file table (a paper object's name alone, or ``shape`` and its
    sizes); errors name ``<where>.<key>``."""
    if not isinstance(data, dict):
        raise ConfigError(where, "must be a table")
    for key in data:
        if key not in OBJECT_FIELDS:
            raise ConfigError(f"{where}.{key}", f"unknown key; valid: {sorted(OBJECT_FIELDS)}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}.name", "missing or not a string")
    if "shape" not in data:
        if name in PAPER_OBJECTS and len(data) == 1:
            return PAPER_OBJECTS[name]
        raise ConfigError(
            f"{where}.shape", f"missing (one of {list(SHAPES)}, or name a paper object: "
            f"{sorted(PAPER_OBJECTS)})",
        )  # fmt: skip
    yaw_deg = data.get("yaw_deg", 0.0)
    if isinstance(yaw_deg, bool) or not isinstance(yaw_deg, int | float):
        raise ConfigError(f"{where}.yaw_deg", f"must be a number, got {yaw_deg!r}")
    kwargs = {k: data[k] for k in ("sides", "diameter", "size_x", "size_y", "mass") if k in data}
    try:
        return ObjectSpec(name=name, shape=data["shape"], yaw=math.radians(yaw_deg), **kwargs)
    except ConfigError as exc:
        sub = exc.field.split(".", 1)[1] if "." in exc.field else exc.field
        raise ConfigError(f"{where}.{sub}", str(exc).split(": ", 1)[1]) from None
