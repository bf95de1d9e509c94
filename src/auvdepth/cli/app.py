"""``auvdepth app``: the interactive depth-autopilot tuner in the browser."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from auvdepth.cli.common import Number, vehicle_arg

#: This module's commands and their one-line help (``auvdepth --help`` lists them).
COMMANDS: dict[str, str] = {
    "app": "interactive depth-autopilot tuner in the browser (needs auvdepth[app])",
}


def server_function() -> Callable[..., None]:
    """:func:`auvdepth.app.server.serve`, imported here (it needs the optional extra).

    Raises
    ------
    InputError
        Naming the extra, when Dash (or asgiref, for its streaming callbacks) is missing.
    """
    from auvdepth.errors import InputError

    try:  # the optional extra: Dash, and asgiref for its streaming callbacks (dash[async])
        import asgiref  # noqa: F401
        import dash  # noqa: F401
    except ImportError as exc:
        raise InputError(
            f"auvdepth app needs the optional extra auvdepth[app] ({exc.name or 'dash'} is "
            "not installed): pip install 'auvdepth[app]'"
        ) from None
    from auvdepth.app.server import serve

    return serve


def _cmd_app(args: argparse.Namespace) -> int:
    serve = server_function()

    def ready(url: str) -> None:
        sys.stdout.write(f"auvdepth app: the tuner is at {url} (Ctrl-C stops it)\n")
        sys.stdout.flush()
        if not args.no_browser:
            import webbrowser

            webbrowser.open(url)

    serve(args.vehicle, port=args.port, ready=ready)
    return 0


def register(sub: Any) -> None:
    """Add ``app`` to the ``auvdepth`` parser."""
    p = sub.add_parser(
        "app",
        help=COMMANDS["app"],
        description="Serve the depth-autopilot tuner on http://127.0.0.1:PORT/ and open it "
        "in the browser: choose a vehicle (or upload a vehicle TOML file), a convention, a "
        "plant, the structure (the single depth loop, or a cascade with an inner pitch loop, "
        "chosen for a vehicle no single loop stabilises) and a rule with its gain and phase "
        "margins (or free gains), and see at once the step response with the stern-plane "
        "travel limit, the Bode and Nyquist plots and the margins with the exact delay, the "
        "paper's rule (Kadam & Tiwari eqs. (20)-(21)) or the other inner-loop rule beside "
        "the chosen one; run the nonlinear verification and a robustness "
        "study from the page. The address bar holds the design (share it as a link); the "
        "page exports it as JSON and as the equivalent auvdepth commands. Works offline. "
        "Needs the optional extra: pip install 'auvdepth[app]'.",
    )
    vehicle_arg(p)
    p.add_argument(
        "--port",
        type=Number(None, "port", low=1, high=65535, fix="give a TCP port, e.g. 8050"),
        default=8050,
        metavar="N",
        help="TCP port on 127.0.0.1 (default 8050)",
    )
    p.add_argument(
        "--no-browser",
        action="store_true",
        help="do not open the page in the browser (print its address only)",
    )
    p.set_defaults(handler=_cmd_app)
