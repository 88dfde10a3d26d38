"""Hardware-abstraction layer: what a SCARAB robot offers its software."""
