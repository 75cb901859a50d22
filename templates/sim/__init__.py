"""Templates of the simulator's own compiled code (never part of a generated package)."""
