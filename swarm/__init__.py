"""Decentralized multi-robot caging and transport (Fink, Michael & Kumar, RSS 2007) over Zenoh."""

__version__ = "0.1.0"
