"""The supervisory agent (§II-D): it broadcasts the task, never addressing robots, decides from
the overhead tracker, and beside it the judge, which alone reads the simulator's truth."""
