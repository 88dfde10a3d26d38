"""What crosses the wire: the message schemas (`messages`), the Zenoh session, keys and
congestion rule (`bus`), what a lab's links do to messages (`link`), TLS and access control
(`security`), and the ROS 2 mapping of rmw_zenoh (`ros2`)."""
