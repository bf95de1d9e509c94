"""``auvdepth verify``: a design checked on the full linear and the nonlinear vehicle."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

from auvdepth import validation as v
from auvdepth.cli.cascade import structure_args
from auvdepth.cli.common import (
    Number,
    check_out_folder,
    convention_arg,
    emit,
    json_arg,
    refuse,
    rule_args,
    rule_gain_margin,
    speed_arg,
    vehicle_arg,
)
from auvdepth.textformat import dumps

#: This module's commands and their one-line help (``auvdepth --help`` lists them).
COMMANDS: dict[str, str] = {
    "verify": "design with a rule, then verify on the full linear and the nonlinear vehicle",
}


def _servo(args: argparse.Namespace) -> dict[str, Any]:
    """The servo options as :class:`~auvdepth.simulation.inputs.LoopSettings` fields [rad,
    rad/s, s]; ``'vehicle'`` where not given."""
    rate = args.rate_limit_deg_s
    return {
        "saturation": _saturation(args.saturation_deg),
        "rate_limit": None if rate is None else math.radians(rate),
        "actuator_time_constant": "vehicle"
        if args.actuator_time_constant is None
        else args.actuator_time_constant,
    }


def _saturation(text: str | None) -> Any:
    """``--saturation-deg``: degrees, or ``none`` for no limit (None); not given: the
    vehicle's (``'vehicle'``)."""
    if text is None:
        return "vehicle"
    if text.strip().lower() == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        from auvdepth.errors import InputError

        raise InputError(
            f"--saturation-deg must be a number of degrees or 'none', got {text!r}"
        ) from None
    return math.radians(v.STERN_PLANE_LIMIT.in_degrees().check("--saturation-deg", value))


#: The flags of one design's verification, which --paper-designs does not take.
_DESIGN_FLAGS = (
    "--vehicle",
    "--convention",
    "--speed",
    "--rule",
    "--gain-margin",
    "--phase-margin-deg",
    "--fit-method",
    "--closed-loop-time-constant",
    "--no-actuator-in-fit",
    "--t-end",
    "--saturation-deg",
    "--rate-limit-deg-s",
    "--actuator-time-constant",
    "--speeds",
)


def _cmd_verify(args: argparse.Namespace) -> int:
    from auvdepth.report.verify import write_verification
    from auvdepth.studies.verify import run_verification, verify_paper_designs

    if args.out is None:
        refuse(args, ("--force",), "without --out (it replaces an existing --out folder)")
    if args.paper_designs:
        refuse(
            args,
            ("--out", "--force"),
            "with --paper-designs: its results are the Table II section of 'auvdepth "
            "reproduce' (DIR/report.html), or --json",
        )
        refuse(
            args,
            _DESIGN_FLAGS,
            "with --paper-designs, which verifies Table II's designs on kadam-tiwari and dsrv "
            "(only --steps, --dt, --tolerance-percent, --require-agreement, --strict, --json "
            "and --quiet apply)",
        )
    check_out_folder(args.out, args.force)  # before the work, not after it
    start = time.perf_counter()

    def say(msg: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"[{time.perf_counter() - start:5.1f} s] {msg}\n")
            sys.stderr.flush()

    tolerance = args.tolerance_percent / 100.0
    if args.paper_designs:
        paper = verify_paper_designs(
            steps=tuple(args.steps),
            dt=args.dt,
            tolerance=tolerance,
            require_agreement=args.require_agreement,
            progress=say,
        )
        if args.json:
            emit(dumps(paper.to_dict()))
        else:
            emit("\n".join(paper.summary()))
        return 0 if all(r.verified for r in paper.results) else 1
    cascade = _verify_cascade(args, tolerance, say)
    if cascade is not None:
        return cascade
    if args.rule is None:
        from auvdepth.errors import InputError

        raise InputError("give --rule NAME (see 'auvdepth tune --list') or --paper-designs")
    result = run_verification(
        args.vehicle,
        args.rule,
        convention=args.convention,
        speed=args.speed,
        gain_margin=rule_gain_margin(args.rule, args.gain_margin),
        phase_margin=None
        if args.phase_margin_deg is None
        else math.radians(args.phase_margin_deg),
        closed_loop_time_constant=args.closed_loop_time_constant,
        fit_method=args.fit_method,
        include_actuator_in_fit=not args.no_actuator_in_fit,
        steps=tuple(args.steps),
        t_end=args.t_end,
        dt=args.dt,
        **_servo(args),
        tolerance=tolerance,
        require_agreement=args.require_agreement,
        speeds=args.speeds,
        progress=say,
    )
    if args.out:
        write_verification(result, args.out, force=args.force, progress=say)
    if args.json:
        emit(dumps(result.to_dict()))
    else:
        emit("\n".join(result.summary()))
        if args.out:
            emit(f"wrote {args.out}/verification.json, figures/, series/, verification.html")
    return 0 if result.verified else 1


def _verify_cascade(args: argparse.Namespace, tolerance: float, say: Any) -> int | None:
    """``verify --structure cascade`` (auto on a vehicle no depth-only PD holds): design the
    cascade (outer rule --rule, default the exact gain-margin rule) and verify it; its exit
    status, or None for the single loop."""
    from auvdepth.cli.cascade import INNER_FLAGS, design_from_args, wants_cascade
    from auvdepth.models.vehicle import load_vehicle
    from auvdepth.simulation.inputs import LoopSettings
    from auvdepth.studies.verify import run_cascade_verification

    if args.paper_designs:
        refuse(args, INNER_FLAGS, "with --paper-designs (Table II's single loops)")
        return None
    vehicle = load_vehicle(args.vehicle)
    cascade, why = wants_cascade(args, vehicle)
    if not cascade:
        refuse(args, INNER_FLAGS, "to the single loop; give --structure cascade")
        return None
    refuse(
        args,
        ("--out", "--force", "--speeds", "--fit-method", "--no-actuator-in-fit",
         "--closed-loop-time-constant"),
        "to a cascade verification (the table and --json carry its results)",
    )  # fmt: skip
    if why:
        say(f"note: {why}")
    say("design: cascade by successive loop closure")
    design = design_from_args(args, vehicle)
    result = run_cascade_verification(
        vehicle,
        design,
        steps=tuple(args.steps),
        t_end=args.t_end,
        settings=LoopSettings(dt=args.dt, **_servo(args)),
        tolerance=tolerance,
        require_agreement=args.require_agreement,
        convention=args.convention,
        speed=args.speed,
        progress=say,
    )
    emit(dumps(result.to_dict()) if args.json else "\n".join(result.summary()))
    return 0 if result.verified else 1


def register(sub: Any) -> None:
    """Add ``verify`` to the ``auvdepth`` parser."""
    p = sub.add_parser(
        "verify",
        help=COMMANDS["verify"],
        description="The pipeline model -> IPDT fit -> tuning -> exact-delay margins on the "
        "full linear model -> linear and nonlinear simulation of a small and a large depth "
        "change, with metrics side by side (settling time, overshoot, peak pitch, peak stern "
        "plane, time in saturation) and a verdict on the nonlinear vehicle: verified when the "
        "loop is stable (exact-delay margins on the full linear model, the nonlinear "
        "model's Jacobian at trim) and every step settles to 2 % within 3/4 of its record "
        "with no sustained limit cycle at the travel limit (the stern-plane command off the "
        "limit over the last quarter). The nonlinear depth's departure from the linear one "
        "is reported against --tolerance-percent of the step (a departure says the linear "
        "model does not predict that manoeuvre); --require-agreement makes it a criterion "
        "too. Open-loop unstable vehicles (remus-100) get the cascade (--structure auto): "
        "an IPDT design needs an inner pitch loop first. Exit status: 0 verified (with "
        "--paper-designs: every design), 1 not verified (the table says why), 2 bad input "
        "(one line on stderr), 3 unexpected error.",
    )
    vehicle_arg(p)
    convention_arg(p)
    speed_arg(p)
    rule_args(p)
    p.add_argument(
        "--closed-loop-time-constant",
        type=Number(v.TIME_CONSTANT.allowing_zero(), "closed_loop_time_constant"),
        default=None,
        metavar="SECONDS",
        help="closed-loop time constant [s] for the SIMC rules",
    )
    p.add_argument(
        "--no-actuator-in-fit",
        action="store_true",
        help="fit the IPDT model to the vehicle alone, not through the actuator lag",
    )
    p.add_argument(
        "--steps",
        type=Number(v.DEPTH_CHANGE, "step"),
        nargs="+",
        default=[1.0, 20.0],
        metavar="METRES",
        help="depth changes to simulate [m] (default: 1 20)",
    )
    p.add_argument(
        "--t-end",
        type=Number(v.TIME_SPAN, "t_end"),
        default=None,
        metavar="SECONDS",
        help="duration [s] (default: long enough to settle, at least 60 s)",
    )
    p.add_argument(
        "--dt",
        type=Number(v.SAMPLE_TIME, "dt"),
        default=0.02,
        metavar="SECONDS",
        help="controller sample time and integration step [s] (default 0.02)",
    )
    p.add_argument(
        "--saturation-deg",
        default=None,
        metavar="DEG|none",
        help="stern-plane travel limit [deg], or 'none' (default: the vehicle's)",
    )
    p.add_argument(
        "--rate-limit-deg-s",
        type=Number(v.RATE_LIMIT.in_degrees(), "rate_limit"),
        default=None,
        metavar="DEG_PER_S",
        help="stern-plane rate limit [deg/s] (default: none)",
    )
    p.add_argument(
        "--actuator-time-constant",
        type=Number(v.TIME_CONSTANT.allowing_zero(), "actuator_time_constant"),
        default=None,
        metavar="SECONDS",
        help="first-order actuator lag [s] (default: the vehicle's)",
    )
    p.add_argument(
        "--tolerance-percent",
        type=Number(v.TOLERANCE.scaled(100.0, "%"), "tolerance"),
        default=2.0,
        metavar="PCT",
        help="agreement tolerance: the largest nonlinear-vs-linear depth difference, in "
        "percent of the step, reported beside the verdict (required with "
        "--require-agreement; default 2, the settling band)",
    )
    p.add_argument(
        "--require-agreement",
        action="store_true",
        help="also require the nonlinear depth within --tolerance-percent of the step from "
        "the linear one, i.e. that the linear design model predicts each manoeuvre (default: "
        "reported, not required)",
    )
    p.add_argument(
        "--speeds",
        type=Number(v.SPEED, "off-design speed"),
        nargs="+",
        default=None,
        metavar="M_PER_S",
        help="also check the design at these off-design speeds [m/s]",
    )
    p.add_argument(
        "--paper-designs",
        action="store_true",
        help="verify the paper's Table II designs on kadam-tiwari (paper convention) "
        "and dsrv (nondimensional, 1 s actuator lag) instead",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="write verification.json, figures/, series/ and verification.html",
    )
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")
    p.add_argument(
        "--strict",
        action="store_true",
        help="kept for scripts that give it: the exit status is always 1 when the design "
        "(with --paper-designs: any of them) is not verified, 0 when it is",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    json_arg(p)
    structure_args(p)
    p.set_defaults(handler=_cmd_verify)
