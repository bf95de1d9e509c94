"""Shared fixtures."""

from __future__ import annotations

import json
import os
import re
import shlex
import tempfile
from typing import Any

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


class CommandLine:
    """``auvdepth`` commands run through :func:`auvdepth.cli.main`, their output captured."""

    def __init__(self, capsys: pytest.CaptureFixture[str]) -> None:
        self.capsys = capsys

    def out(self, *args: str) -> str:
        """The standard output of a command that must succeed."""
        from auvdepth.cli import main

        self.capsys.readouterr()
        assert main(list(args)) == 0, args
        return self.capsys.readouterr().out

    def json(self, command: str) -> Any:
        """The JSON output of an ``auvdepth ...`` command line, run with --json."""
        return json.loads(self.out(*shlex.split(command)[1:], "--json"))

    def tune_margins(self, *args: str) -> dict[str, dict[str, str]]:
        """The margin rows ``auvdepth tune ARGS`` prints, per model ('ipdt', 'full'), as
        printed (label -> text)."""
        out: dict[str, dict[str, str]] = {}
        where = None
        for line in self.out("tune", *args).splitlines():
            if line.startswith("achieved on the design model"):  # the nominal IPDT model
                where = "ipdt"
            elif line.startswith("achieved on the vehicle's full linear model"):
                where = "full"
            elif where and "  " in line and not line.startswith(("-", "quantity", "note")):
                label, value = re.split(r"\s{2,}", line.strip())
                out.setdefault(where, {})[label] = value
        return out

    def cascade_margins(self, *args: str) -> dict[str, list[str]]:
        """The break-point rows ``auvdepth tune ARGS`` prints for a cascade, as printed
        (break point -> [GM, PM [deg], DM [s], Ms, stable])."""
        rows: dict[str, list[str]] = {}
        inside = False
        for line in self.out("tune", *args).splitlines():
            if line.startswith("break point"):
                inside = True
            elif line.startswith("bandwidth separation"):
                break
            elif inside and not line.startswith("-"):
                name, *cells = re.split(r"\s{2,}", line.strip())
                rows[name] = cells
        return rows


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> CommandLine:
    """Run ``auvdepth`` commands in-process and read what they print."""
    return CommandLine(capsys)
