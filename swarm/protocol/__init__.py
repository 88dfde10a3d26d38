"""What crosses the wire: the message schemas (`messages`), the Zenoh session, keys and
congestion rule (`bus`), TLS and access control (`security`), and the ROS 2 mapping of
rmw_zenoh (`ros2`)."""
