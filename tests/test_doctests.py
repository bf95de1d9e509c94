"""Run the docstring examples of every module of the installed package, subpackages too."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import auvdepth

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(auvdepth.__path__, "auvdepth.")
    if m.name != "auvdepth.__main__"
)


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_every_subpackage_module_is_collected():
    assert "auvdepth.simulation.loop" in MODULES and "auvdepth.models.vehicle" in MODULES
    assert len(MODULES) > 40
