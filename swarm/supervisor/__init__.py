"""The supervisory agent (§II-D): it broadcasts the task, never addressing robots, decides from
the overhead tracker, and beside it the judge, which alone reads the simulator's truth.

- `core`: `SupervisorCore`, the task and its changes (pure).
- `corrections`: the reference governor, the goal correction, the overhead closure.
- `judge`: the verdict of a run, the only reader of truth.
- `node`: `Supervisor`, the core on the bus.
- `setup`: what a scenario gives the supervisor.
- `report`: run reports and traces.
- `alerts`: the operator's alerts, from what the supervisor hears (pure).
"""
