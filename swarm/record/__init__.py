"""Recording and replay: every run as a rosbag2 bag in MCAP storage that Foxglove and `ros2 bag`
open (`bag`), the bus node that records a live run (`recorder`), and the replay of a bag onto the
bus for the dashboard (`replay`). docs/RECORDING.md has the channels."""
