"""What crosses the wire: the message schemas (`messages`), the key layout of a run with each key's
message, publisher and QoS, and the congestion rule (`wire`), the Zenoh sessions, inboxes and
freshness checks (`bus`), every process's Zenoh configuration (`zenoh_config`), what a lab's
links do to messages (`link`) and the relay that plays it between hosts (`relay`), TLS and
access control (`security`), the ROS 2 mapping of rmw_zenoh (`ros2`) and the SCARAB's topics on
it (`scarab_ros2`)."""
