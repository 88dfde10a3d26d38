"""The simulated floor: pymunk physics (`physics`), the overhead tracker (`tracker`), the world
server process that steps them (`server`) and its ROS 2 face (`ros2_face`)."""
