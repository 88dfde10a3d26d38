"""Running one swarm run: in one process, lockstep (`inprocess`), or as processes on hosts
(`launcher`, from a host's typed plan `host_plan`, each process started from its typed spec
`role_spec`; processes stopped by PID, `processes`), and the lab's Zenoh configuration files
(`lab_configs`). Batches of runs are `swarm.experiment`."""

from swarm import lazy_face

# The public face, imported when first asked for: a role process that reads its spec from
# `swarm.run.role_spec` does not pay for the in-process runner's physics.
_FACE = {
    "run_inprocess": "swarm.run.inprocess",
    "launch": "swarm.run.launcher",
    "UpOptions": "swarm.run.host_plan",
    "HostSettings": "swarm.run.host_plan",
    "load_host_config": "swarm.run.host_plan",
    "RoleSpec": "swarm.run.role_spec",
}
__all__ = sorted(_FACE)

__getattr__ = lazy_face(__name__, _FACE)
