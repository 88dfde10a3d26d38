"""What a run is: the scenario (object, team, path, clock, seed), the objects' shapes, and the
named random streams every draw of a run comes from.

- `config`: `Scenario` and its TOML files, the admissible team sizes.
- `shapes`: the objects (`NAMED`), their caging geometry, object files.
- `streams`: one seed, many named streams (`Streams`).
- `faults`: robots killed or frozen at a time or a phase, the events every runner applies.
"""

from swarm.scenario.config import Scenario, load_scenario

__all__ = ["Scenario", "load_scenario"]
