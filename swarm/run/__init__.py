"""Running one swarm run: in one process, lockstep (`inprocess`), or as processes on hosts
(`launcher`, from a host's typed plan `host_plan`, each process started from its typed spec
`role_spec`; processes stopped by PID, `processes`), and the lab's Zenoh configuration files
(`lab_configs`). Batches of runs are `swarm.experiment`."""
