"""servodae.codegen."""
