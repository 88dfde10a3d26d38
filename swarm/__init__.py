"""Decentralized multi-robot caging and transport (Fink, Michael & Kumar, RSS 2007) over Zenoh.

The design card's modules: `agent` (one robot's process, around its pure core `agent_core`),
`behaviors` (one robot's step: Fig. 3's modes and the fields they compose), `world_server` (the
simulated floor's process); the packages `supervisor` and `hal`. Then one package per concern:
`control` (the equations), `protocol` (the wire), `scenario`, `sim` (the floor), `record`, `run`
(one run, in a process or as processes), `experiment` (batches), `cli`; `log` sets up logging.
README.md's layout table has every module."""

__version__ = "0.1.0"
