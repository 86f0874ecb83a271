"""servodae.report."""
