"""The simulator's pure model: vehicles, the room, the mocap cameras. No clock, no I/O."""
