"""Object descriptions: the torus (a ring), the L shape, shapes of our own (a box, a T, a beam, a
concave crescent, a long thin rod, a wedge with a sharp corner) and any simple polygon.

Everything the caging controller needs from an object is *computed* from its outline, never typed
in: D_min (the smallest gap it passes through, i.e. the minimum width of its convex hull), D_max
(its diameter) and its minimum enclosing circle, whose centre is the object's reference point.
Coordinates are metres in the object's own frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ObjectShape:
    """A rigid planar object: an outer outline (and an optional hole, for the ring)."""

    name: str
    outline: Array  # (k, 2) vertices, counter-clockwise, metres, object frame
    hole: Array | None = None  # (k, 2) inner outline for a ring, else None
    mass: float = 2.0  # kg
    friction: float = 0.5  # Coulomb coefficient against the floor
    d_min: float = field(init=False)
    d_max: float = field(init=False)
    centre: Array = field(init=False)  # minimum-enclosing-circle centre (reference point)
    enclosing_radius: float = field(init=False)

    def __post_init__(self) -> None:
        outline = np.asarray(self.outline, dtype=float)
        if outline.ndim != 2 or outline.shape[1] != 2 or len(outline) < 3:
            raise ValueError(
                f"object {self.name!r}: outline must be (k>=3, 2), got {outline.shape}"
            )
        if not np.all(np.isfinite(outline)):
            raise ValueError(f"object {self.name!r}: outline has non-finite vertices")
        poly = shapely.Polygon(outline)
        if not poly.is_valid or poly.area <= 0.0:
            raise ValueError(
                f"object {self.name!r}: outline is not a simple polygon "
                f"({shapely.is_valid_reason(poly)})"
            )
        if not self.mass > 0.0 or not math.isfinite(self.mass):
            raise ValueError(f"object {self.name!r}: mass must be > 0, got {self.mass}")
        if not self.friction >= 0.0 or not math.isfinite(self.friction):
            raise ValueError(f"object {self.name!r}: friction must be >= 0, got {self.friction}")
        if poly.exterior.is_ccw is False:
            outline = outline[::-1].copy()
        object.__setattr__(self, "outline", outline)
        hull = np.asarray(poly.convex_hull.exterior.coords)[:-1]
        object.__setattr__(self, "d_min", minimum_width(hull))
        object.__setattr__(self, "d_max", diameter(hull))
        centre, radius = enclosing_circle(outline)
        object.__setattr__(self, "centre", centre)
        object.__setattr__(self, "enclosing_radius", radius)

    @property
    def area(self) -> float:
        area = shapely.Polygon(self.outline).area
        if self.hole is not None:
            area -= shapely.Polygon(self.hole).area
        return float(area)


def minimum_width(hull: Array) -> float:
    """Minimum width of a convex polygon (rotating calipers): the narrowest slot it fits through."""
    best = math.inf
    k = len(hull)
    for a in range(k):
        p, q = hull[a], hull[(a + 1) % k]
        edge = q - p
        length = math.hypot(*edge)
        if length == 0.0:
            continue
        nx, ny = -edge[1] / length, edge[0] / length
        rel = hull - p
        # Written out, not `@`: BLAS's fused multiply-adds differ by CPU.
        best = min(best, float(np.max(np.abs(rel[:, 0] * nx + rel[:, 1] * ny))))
    return best


def diameter(points: Array) -> float:
    """Largest distance between any two points."""
    diff = points[:, None, :] - points[None, :, :]
    return float(np.sqrt(np.max(np.sum(diff * diff, axis=-1))))


def enclosing_circle(points: Array) -> tuple[Array, float]:
    """Minimum enclosing circle (centre, radius) of a point set."""
    circle = shapely.minimum_bounding_circle(shapely.MultiPoint(points))
    centre = np.asarray(circle.centroid.coords[0], dtype=float)
    radius = float(np.max(np.hypot(*(points - centre).T)))
    return centre, radius


def torus(
    outer_diameter: float = 0.60,
    width: float = 0.10,
    segments: int = 48,
    mass: float = 2.0,
    friction: float = 0.5,
) -> ObjectShape:
    """The inner tube: a ring of the given outer diameter and wall width (polygonal, `segments`)."""
    if not outer_diameter > 0.0:
        raise ValueError(f"torus: outer_diameter must be > 0, got {outer_diameter}")
    if not 0.0 < width < outer_diameter / 2:
        raise ValueError(f"torus: width must be in (0, outer_diameter/2), got {width}")
    if segments < 8:
        raise ValueError(f"torus: segments must be >= 8, got {segments}")
    a = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    # Circumscribe the circle so the polygon's minimum width equals the nominal diameter.
    r_out = outer_diameter / 2 / math.cos(math.pi / segments)
    ring = np.c_[np.cos(a), np.sin(a)]
    return ObjectShape(
        "torus",
        ring * r_out,
        hole=ring * (outer_diameter / 2 - width),
        mass=mass,
        friction=friction,
    )


def l_shape(
    long_leg: float = 1.04,
    short_leg: float = 0.60,
    arm_width: float = 0.20,
    mass: float = 3.0,
    friction: float = 0.5,
) -> ObjectShape:
    """The paper's L: legs `long_leg` × `short_leg` (outer lengths), arms `arm_width` wide."""
    if not 0.0 < arm_width < min(long_leg, short_leg):
        raise ValueError(f"l_shape: arm_width must be in (0, min leg), got {arm_width}")
    w = arm_width
    outline = np.array(
        [[0, 0], [long_leg, 0], [long_leg, w], [w, w], [w, short_leg], [0, short_leg]], dtype=float
    )
    return ObjectShape("L", outline, mass=mass, friction=friction)


def polygon(
    vertices: Array | list[list[float]], mass: float, friction: float, name: str = "polygon"
) -> ObjectShape:
    """Any simple polygon (convex or not), vertices in metres."""
    return ObjectShape(name, np.asarray(vertices, dtype=float), mass=mass, friction=friction)


def box(
    length: float = 0.9, width: float = 0.6, mass: float = 3.0, friction: float = 0.5
) -> ObjectShape:
    """A convex object: a `length` × `width` rectangle (beyond the paper)."""
    if not 0.0 < width <= length:
        raise ValueError(f"box: need 0 < width <= length, got {width}, {length}")
    outline = np.array([[0, 0], [length, 0], [length, width], [0, width]], dtype=float)
    return ObjectShape("box", outline, mass=mass, friction=friction)


def tee(
    bar: float = 1.0,
    bar_width: float = 0.2,
    stem: float = 0.8,
    stem_width: float = 0.2,
    mass: float = 3.0,
    friction: float = 0.5,
) -> ObjectShape:
    """A T: two notches under its bar, and its mass off the reference point (beyond the
    paper)."""
    if not 0.0 < stem_width < bar:
        raise ValueError(f"tee: stem_width must be in (0, bar), got {stem_width}")
    if not (bar_width > 0.0 and stem > 0.0):
        raise ValueError("tee: bar_width and stem must be > 0")
    s, b, top = stem_width / 2, bar / 2, stem + bar_width
    outline = np.array(
        [[-s, 0], [s, 0], [s, stem], [b, stem], [b, top], [-b, top], [-b, stem], [-s, stem]],
        dtype=float,
    )
    return ObjectShape("tee", outline, mass=mass, friction=friction)


def beam(
    length: float = 14.0, width: float = 0.6, mass: float = 20.0, friction: float = 0.5
) -> ObjectShape:
    """A long beam whose cage takes 50 robots and more (beyond the paper)."""
    shape = box(length, width, mass, friction)
    return ObjectShape("beam", shape.outline, mass=mass, friction=friction)


def crescent(
    width: float = 0.9,
    depth: float = 0.7,
    arm: float = 0.18,
    mass: float = 3.0,
    friction: float = 0.5,
) -> ObjectShape:
    """A concave U: a bay `width − 2 arm` wide and `depth − arm` deep, open on one side, in
    which a robot fits (beyond the paper)."""
    if not (0.0 < 2 * arm < width and 0.0 < arm < depth):
        raise ValueError(f"crescent: need 0 < 2 arm < width and arm < depth, got {arm}")
    w, d, a = width, depth, arm
    outline = np.array(
        [[0, 0], [w, 0], [w, d], [w - a, d], [w - a, a], [a, a], [a, d], [0, d]], dtype=float
    )
    return ObjectShape("crescent", outline, mass=mass, friction=friction)


def rod(
    length: float = 1.2, width: float = 0.15, mass: float = 2.0, friction: float = 0.5
) -> ObjectShape:
    """A long thin bar: D_min its width, so the cage's gaps must be narrower than the bar
    (beyond the paper)."""
    shape = box(length, width, mass, friction)
    return ObjectShape("rod", shape.outline, mass=mass, friction=friction)


def wedge(
    length: float = 1.0, apex_deg: float = 20.0, mass: float = 2.0, friction: float = 0.5
) -> ObjectShape:
    """An isosceles triangle with a sharp corner of `apex_deg` degrees (beyond the paper)."""
    if not (length > 0.0 and 0.0 < apex_deg < 90.0):
        raise ValueError(f"wedge: need length > 0 and 0 < apex_deg < 90, got {apex_deg}")
    half = length * math.tan(math.radians(apex_deg) / 2)
    outline = np.array([[0, -half], [length, 0], [0, half]], dtype=float)
    return ObjectShape("wedge", outline, mass=mass, friction=friction)


# The objects a scenario names (any other is a path to an object file).
NAMED: dict[str, Callable[[], ObjectShape]] = {
    "torus": torus,
    "L": l_shape,
    "box": box,
    "tee": tee,
    "beam": beam,
    "crescent": crescent,
    "rod": rod,
    "wedge": wedge,
}
PAPER_OBJECTS = ("torus", "L")
