"""The viser supervision dashboard: the floor in 3D, the supervisor's controls, the launcher's
(`dashboard.app.Dashboard`, started by `swarm dashboard` or `swarm up`)."""
