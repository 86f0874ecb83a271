"""Symbolic building blocks: jet-space symbols, the labelled DAE, the lambdify wrapper."""

from .dae import DAE, Equation
from .jets import base_of, derivative, diff_t, jet_symbols, order_of, symbol, tidy
from .lambdify import matrix_function, pretty

__all__ = ["DAE", "Equation", "base_of", "derivative", "diff_t", "jet_symbols", "order_of", "symbol", "tidy", "matrix_function", "pretty"]
