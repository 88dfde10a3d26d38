"""The simulated floor: pymunk physics (`physics`), the world a scenario makes and each robot's
sensor frames (`floor`), the world's half of a lockstep tick (`tick`), the overhead tracker
bridge (`tracker`), the world server process that steps them (`server`) and its ROS 2 face
(`ros2_face`)."""
