"""The caging controller's equations (Fink, Michael & Kumar, RSS 2007), as pure numerics: numpy in,
numpy out, no I/O.

Equation numbers refer to the paper; the readings of its ambiguous spots are marked [A#] as in
docs/CONTROLLER.md, each behind a switch in `ControllerParams`. Conventions: `q` is the regulated
point P (a distance `l` ahead of the axle), `c` the cage centre, arrays of points are (m, 2),
lengths are metres unless a docstring says "units" (the interaction length unit).

- `params`: every tunable (`ControllerParams`).
- `modes`: the behaviours of Fig. 3 and their switching rules.
- `cage`: the caging radius and the team sizes (eqs 3, 15, 16).
- `fields`: the vector fields and the control law (eqs 4-14), the contact guard, the unicycle map.
- `quorum`: adjacency, quorum and closure (eqs 17-22).
- `reference`: the robot's own reference on the broadcast path (`LocalReference`).
- `trajectory`: the broadcast paths and the reference c(t) on them.
"""

from swarm.control.cage import (
    Cage,
    cage_radius,
    n_max,
    n_min_chord,
    n_min_eq15,
    n_min_sensing,
    n_ring_quorum,
)
from swarm.control.fields import (
    contact_guard,
    control_velocity,
    curl_stream,
    expit,
    expit_scalar,
    fields_at,
    grad_navigation,
    guard_bound,
    guard_reach,
    interaction_sum,
    modulation,
    navigation_function,
    pair_denominators,
    pair_terms,
    point_velocity,
    saturate,
    shape_function,
    sigma_minus,
    sigma_plus,
    unicycle_command,
    workspace_function,
)
from swarm.control.modes import (
    REGRESSION_CAUSES,
    Mode,
    ModeState,
    desired_mode,
    distance_to_cage,
    mode_transition,
)
from swarm.control.params import (
    ControllerParams,
    finite_point,
    require_nonnegative,
    require_positive,
)
from swarm.control.quorum import (
    adjacent_agents,
    adjacent_from_offsets,
    closure,
    frame_vectors,
    quorum_members,
    quorum_neighbour_mask,
    quorum_update,
)

__all__ = [
    "REGRESSION_CAUSES",
    "Cage",
    "ControllerParams",
    "Mode",
    "ModeState",
    "adjacent_agents",
    "adjacent_from_offsets",
    "cage_radius",
    "closure",
    "contact_guard",
    "control_velocity",
    "curl_stream",
    "desired_mode",
    "distance_to_cage",
    "expit",
    "expit_scalar",
    "fields_at",
    "finite_point",
    "frame_vectors",
    "grad_navigation",
    "guard_bound",
    "guard_reach",
    "interaction_sum",
    "mode_transition",
    "modulation",
    "n_max",
    "n_min_chord",
    "n_min_eq15",
    "n_min_sensing",
    "n_ring_quorum",
    "navigation_function",
    "pair_denominators",
    "pair_terms",
    "point_velocity",
    "quorum_members",
    "quorum_neighbour_mask",
    "quorum_update",
    "require_nonnegative",
    "require_positive",
    "saturate",
    "shape_function",
    "sigma_minus",
    "sigma_plus",
    "unicycle_command",
    "workspace_function",
]
