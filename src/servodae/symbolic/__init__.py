"""servodae.symbolic."""
