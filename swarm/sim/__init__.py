"""The simulated floor: pymunk physics (`physics`), the sensors' models (`sensors`: the tracker's
noise, the laser's ray casting), the world a scenario makes and each robot's sensor frames
(`floor`), the world's half of a lockstep tick (`tick`), the overhead tracker bridge (`tracker`),
the world server's pure cores (`roster`, `lockstep`, `latency`) and its ROS 2 face
(`ros2_face`); the world server process that steps them is `swarm/world_server.py`."""
