"""Cage geometry (eqs 3, 15, 16): the caging radius and the team sizes that can close on it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.control.params import ControllerParams, require_nonnegative, require_positive

Array = NDArray[np.float64]


def cage_radius(d_max: float, robot_radius: float, offset: float, eps: float) -> float:
    """Eq 3: r_cage = D_max/2 + (r + l) + eps."""
    require_positive(d_max=d_max, robot_radius=robot_radius)
    require_nonnegative(offset=offset, eps=eps)
    return d_max / 2 + (robot_radius + offset) + eps


def n_min_eq15(r_cage: float, robot_radius: float, d_min: float) -> int:
    """Eq 15: n_min = ceil(2π r_cage / (2r + D_min))."""
    require_positive(r_cage=r_cage, robot_radius=robot_radius, d_min=d_min)
    return math.ceil(2 * math.pi * r_cage / (2 * robot_radius + d_min) - 1e-12)


def n_min_chord(r_cage: float, robot_radius: float, d_min: float) -> int:
    """[A7] Smallest n with 2 r_cage sin(π/n) − 2r < D_min (the exact gap of n on the circle)."""
    require_positive(r_cage=r_cage, robot_radius=robot_radius, d_min=d_min)
    n = 2
    while 2 * r_cage * math.sin(math.pi / n) - 2 * robot_radius >= d_min:
        n += 1
    return n


def n_ring_quorum(r_cage: float, d_min: float, params: ControllerParams) -> int:
    """Smallest n ≥ 3 whose evenly spaced robots on the circle pass the quorum neighbour test
    ([A8] with the [A4] element radius) with their neighbours: fewer leave a gap the object
    passes through."""
    require_positive(r_cage=r_cage, d_min=d_min)
    contact = params.quorum_contact
    n = 3
    while 2 * r_cage * math.sin(math.pi / n) - contact >= d_min:
        n += 1
    return n


def n_min_sensing(r_cage: float, sensing_radius: float) -> int:
    """Smallest n whose evenly spaced robots on the circle each sense the next one: the chord
    2 r_cage sin(π/n) within the sensing radius (quorum passes only between robots that hear
    each other)."""
    require_positive(r_cage=r_cage, sensing_radius=sensing_radius)
    n = 3
    while 2 * r_cage * math.sin(math.pi / n) > sensing_radius:
        n += 1
    return n


def n_max(r_cage: float, robot_radius: float) -> int:
    """Eq 16: n_max = floor(π r_cage / r)."""
    require_positive(r_cage=r_cage, robot_radius=robot_radius)
    return math.floor(math.pi * r_cage / robot_radius + 1e-12)


@dataclass(frozen=True)
class Cage:
    """The caging circle a task defines: radius and robot counts (eqs 3, 15, 16)."""

    d_min: float
    d_max: float
    eps: float
    radius: float
    n_min: int  # the quorum's threshold: eq 15 (or [A7]'s chord), and at least n_close
    n_max: int
    # The fewest robots that can close this cage at all: evenly spaced on the circle, their gaps
    # below D_min (the exact chord) and each within sensing range of the next; at least 3.
    n_close: int = 3

    @classmethod
    def for_object(
        cls,
        d_min: float,
        d_max: float,
        eps: float,
        params: ControllerParams,
        enclosing_radius: float | None = None,
    ) -> Cage:
        """The cage for an object's (D_min, D_max, eps), as the supervisor broadcasts them."""
        half = d_max / 2
        if params.cage_radius_rule == "enclosing" and enclosing_radius is not None:
            require_positive(enclosing_radius=enclosing_radius)
            half = max(half, enclosing_radius)
        radius = cage_radius(2 * half, params.robot_radius, params.offset, eps)
        require_positive(d_min=d_min)
        rule = n_min_eq15 if params.n_min_rule == "eq15" else n_min_chord
        sensing = n_min_sensing(radius, params.sensing_radius)
        return cls(
            d_min=d_min,
            d_max=d_max,
            eps=eps,
            radius=radius,
            n_min=max(rule(radius, params.robot_radius, d_min), sensing),
            n_max=n_max(radius, params.robot_radius),
            n_close=max(n_ring_quorum(radius, d_min, params), sensing),
        )
