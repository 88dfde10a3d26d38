"""Hardware-abstraction layer: what a SCARAB robot offers its software (`base`), served by the
world server over Zenoh (`simulated`) or by a real SCARAB over ROS 2 (`scarab`)."""
