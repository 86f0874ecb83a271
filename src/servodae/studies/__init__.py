"""Studies built on solve: the projection method against minimal extension."""

from .projection import compare_projection

__all__ = ["compare_projection"]
