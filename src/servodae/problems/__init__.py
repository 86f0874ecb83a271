"""servodae.problems."""
