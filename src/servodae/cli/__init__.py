"""The ``servodae`` command line: ``servodae reproduce / solve / analyze / animate / models``."""

from .main import build_parser, main

__all__ = ["main", "build_parser"]
