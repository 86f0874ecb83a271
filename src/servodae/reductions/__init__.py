"""servodae.reductions."""
