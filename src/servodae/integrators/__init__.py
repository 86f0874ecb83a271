"""servodae.integrators."""
