"""The modes of Fig. 3 and their switching rules (§III-E): which behaviour a robot runs, and
why it left TRANSPORT."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class Mode(IntEnum):
    """The behaviours of Fig. 3."""

    APPROACH = 0
    SURROUND = 1
    TRANSPORT = 2


def distance_to_cage(q: Array, c: Array, r_cage: float) -> float:
    """[A12] d_obj = | |q − c| − r_cage |."""
    return abs(math.hypot(q[0] - c[0], q[1] - c[1]) - r_cage)


# Why a robot left TRANSPORT (the condition that held on the tick it switched back to SURROUND):
#   global_closure  the supervisor's overhead closure said open (the paper's hardware runs)
#   no_adjacent     no caging neighbour on one side (i+ or i− missing: a gap in the ring)
#   quorum          both adjacent neighbours there, but the quorum they pass on fell below n_min
REGRESSION_CAUSES = ("global_closure", "no_adjacent", "quorum")


@dataclass(frozen=True)
class ModeState:
    """The current mode plus the debounce of a pending switch."""

    mode: Mode = Mode.APPROACH
    pending: Mode | None = None
    count: int = 0


def desired_mode(
    mode: Mode, near_object: bool, far_from_object: bool, quorum_flag: bool, closure_flag: bool
) -> Mode:
    """Fig. 3's rules without debounce: APPROACH → SURROUND near the object, SURROUND → TRANSPORT on
    Quorum ∧ Closure [A11], TRANSPORT → SURROUND when closure is lost, SURROUND → APPROACH when
    far."""
    if mode == Mode.APPROACH:
        return Mode.SURROUND if near_object else Mode.APPROACH
    if mode == Mode.SURROUND:
        if quorum_flag and closure_flag:
            return Mode.TRANSPORT
        return Mode.APPROACH if far_from_object else Mode.SURROUND
    return Mode.TRANSPORT if (quorum_flag and closure_flag) else Mode.SURROUND


def mode_transition(state: ModeState, wanted: Mode, debounce_ticks: int) -> ModeState:
    """Switch to `wanted` only after it was wanted for `debounce_ticks` consecutive ticks."""
    if wanted == state.mode:
        return state if state.pending is None else ModeState(state.mode)
    count = state.count + 1 if wanted == state.pending else 1
    if count >= debounce_ticks:
        return ModeState(wanted)
    return ModeState(state.mode, wanted, count)
