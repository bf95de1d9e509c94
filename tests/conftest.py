"""Shared fixtures."""

from __future__ import annotations

import os
import tempfile

import pytest

# numba's disk cache checks only the file of the compiled function, not the jitable
# functions it calls from other modules: a fresh cache per test session can never be stale.
# (Set NUMBA_CACHE_DIR yourself to reuse one between runs of an unchanged tree.)
os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="auvdepth-numba-"))

from auvdepth.models.vehicle import Vehicle, load_vehicle


@pytest.fixture(scope="session")
def paper_vehicle() -> Vehicle:
    """The kadam-tiwari preset (Table I as printed)."""
    return load_vehicle("kadam-tiwari")
