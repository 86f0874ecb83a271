"""servodae.analysis."""
