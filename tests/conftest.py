"""Shared fixtures: one instance of each crane of the seed paper per test
session, so that what is derived and cached on it (``crane_blocks``, the
compiled formulations) is built once."""

from __future__ import annotations

import pytest
from hypothesis import settings

# Property tests explore a fixed sequence of examples: CI is reproducible, and a
# failure seen once is seen again (explore further with --hypothesis-seed=random).
settings.register_profile("servodae", derandomize=True)
settings.load_profile("servodae")

import servodae


@pytest.fixture(scope="session")
def planar():
    """The planar overhead crane of Sect. 6 with the data of Sect. 6.4."""
    return servodae.models.planar()


@pytest.fixture(scope="session")
def rotary():
    """The rotary crane of Sect. 7 with the data of Sect. 7.4."""
    return servodae.models.rotary()
