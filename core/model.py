"""Build the simulation model (MjModel + MJX model + name tables) from a variant spec."""
