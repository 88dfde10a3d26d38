"""The viser supervision dashboard (arrives with its own issue; nothing here yet)."""
