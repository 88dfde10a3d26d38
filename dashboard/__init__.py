"""The viser supervision dashboard: the floor in 3D (`scene`), the supervisor's controls, the
launcher's and the panels on the bus (`app`: `Dashboard`, started by `swarm dashboard` or
`swarm up`)."""
