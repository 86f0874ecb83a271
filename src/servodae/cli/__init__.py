"""servodae.cli."""
