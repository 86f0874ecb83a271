"""servodae.trajectories."""
