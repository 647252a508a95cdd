"""The simulator's protocol endpoints: the peers the daemon's adapters talk to."""
