"""The ``--structure`` of the commands: the paper's single depth loop, or a cascade with an
inner pitch loop designed by successive loop closure (:mod:`auvdepth.design.cascade`)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from auvdepth import validation as v
from auvdepth.cli.common import Number, emit
from auvdepth.textformat import fmt, table

#: The flags of the inner loop, which the single loop refuses.
INNER_FLAGS = ("--inner-rule", "--inner-phase-margin-deg", "--damping", "--pitch-limit-deg")

#: The structures and what they are.
STRUCTURES = {
    "single": "the paper's depth PD/PID on the stern plane",
    "cascade": "an outer depth loop commanding the pitch of an inner pitch loop",
}


def structure_args(p: argparse.ArgumentParser) -> None:
    """``--structure`` and the inner loop's options."""
    from auvdepth.design.cascade import INNER_RULES

    g = p  # (an argument group would bypass the Parser's 'allowed: ...' help)
    g.add_argument(
        "--structure",
        choices=[*STRUCTURES, "auto"],
        default="auto",
        help="single: the paper's depth loop; cascade: an inner pitch loop (PD on theta with "
        "q fed back) under an outer depth loop whose output is the pitch command; auto "
        "(default): single, or cascade for a vehicle whose pitch is open-loop unstable "
        "(no depth-only PD stabilises it, e.g. remus-100)",
    )
    g.add_argument(
        "--inner-rule",
        choices=list(INNER_RULES),
        default="exact-margin",
        help="cascade: the inner loop's design; exact-margin (default): the exact phase "
        "margin --inner-phase-margin-deg at the crossover that gives the cascade the largest "
        "delay margin at the stern plane; pole-placement: Fossen's pitch poles at "
        "--damping, w_n chosen by the same criterion",
    )
    g.add_argument(
        "--inner-phase-margin-deg",
        type=Number(v.PHASE_MARGIN.in_degrees(), "inner phase margin"),
        default=60.0,
        help="cascade, exact-margin: the inner loop's phase margin [deg] (default 60)",
    )
    g.add_argument(
        "--damping",
        type=Number(v.DAMPING, "damping"),
        default=0.8,
        help="cascade, pole-placement: damping ratio of the pitch poles [-] (default 0.8)",
    )
    g.add_argument(
        "--pitch-limit-deg",
        type=Number(v.PITCH_LIMIT_DEG, "pitch limit"),
        default=15.0,
        help="cascade: limit of the pitch command [deg] (default 15); the inner designs "
        "are kept to those whose proportional gain times this limit is within the stern "
        "plane's travel limit",
    )


def wants_cascade(args: argparse.Namespace, vehicle: Any) -> tuple[bool, str | None]:
    """(cascade?, the reason shown when ``auto`` chose it)."""
    if args.structure == "cascade":
        return True, None
    if args.structure == "single" or vehicle is None:
        return False, None
    from auvdepth.analysis.model import analyse_model

    analysis = analyse_model(vehicle, args.convention, getattr(args, "speed", None))
    obstacle = analysis.single_loop_obstacle
    if obstacle is None:
        return False, None
    return True, f"{obstacle}; using the cascade (--structure single to insist)"


def design_from_args(args: argparse.Namespace, vehicle: Any, delay: float = 0.0) -> Any:
    """The :class:`~auvdepth.design.cascade.CascadeDesign` of the command line."""
    from auvdepth.design.cascade import design_cascade
    from auvdepth.models.linear import build_linear_model

    model = build_linear_model(vehicle, args.convention, getattr(args, "speed", None))
    rule = getattr(args, "rule", None) or "gain-margin"
    pm = getattr(args, "phase_margin_deg", None)
    return design_cascade(
        model,
        inner_rule=args.inner_rule,
        outer_rule=rule,
        gain_margin=getattr(args, "gain_margin", None),  # None: Am chosen (see design_cascade)
        phase_margin=None if pm is None else math.radians(pm),
        inner_phase_margin=math.radians(args.inner_phase_margin_deg),
        damping=args.damping,
        pitch_limit=math.radians(args.pitch_limit_deg),
        travel_limit=vehicle.servo.travel_limit,
        input_delay=delay,
        actuator_time_constant=vehicle.servo.time_constant,
    )


def format_design(design: Any, title: str) -> str:
    """The design as text: gains, outer IPDT model, margins at each break point."""
    g = design.gains
    m = design.margins
    lines = [title]
    rows = [
        ["outer: depth -> pitch command", g.outer.kp, g.outer.ki, g.outer.kd, design.outer_rule],
        ["inner: pitch -> plane (kd on q)", g.inner.kp, g.inner.ki, g.inner.kd, design.inner_rule],
    ]
    lines.append(table(["loop", "kp", "ki", "kd", "rule"], rows))
    k = design.outer_sign * design.outer_model.gain
    lines.append(
        f"outer plant (inner loop closed): IPDT K = {fmt(k)} m/(s rad), "
        f"d = {fmt(design.outer_model.dead_time)} s; pitch command limit "
        f"{fmt(math.degrees(g.pitch_limit)) if g.pitch_limit else 'none'} deg"
    )
    lines.append(format_margins(m))
    lines.extend(f"note: {n}" for n in design.notes)
    return "\n".join(lines)


def format_margins(m: Any) -> str:
    """A cascade's margins at each break point (:class:`~auvdepth.analysis.cascade.
    CascadeMargins`) as a table, the bandwidth separation and the verdict."""
    rows = [
        _row("stern plane (both loops closed)", m.stern_plane),
        _row("inner loop alone", m.inner),
    ]
    pc = m.pitch_command
    if pc is not None:
        rows.append(["pitch command (inner closed)", pc.gain_margin, pc.phase_margin_deg,
                     pc.delay_margin, None, None])  # fmt: skip
    ratio = m.bandwidth_ratio
    return "\n".join(
        [
            table(["break point", "GM", "PM [deg]", "DM [s]", "Ms", "stable"], rows),
            f"bandwidth separation w_c inner / w_c outer = {fmt(ratio) if ratio else '-'} "
            "(successive loop closure wants at least 3)",
            f"closed loop {'stable' if m.stable else 'NOT STABLE'} (exact delay); the delay "
            "margin at the stern plane is the latency the autopilot survives",
        ]
    )


def _row(name: str, m: Any) -> list[Any]:
    return [name, m.gain_margin, m.phase_margin_deg, m.delay_margin, m.max_sensitivity, m.stable]


def emit_design(args: argparse.Namespace, design: Any, title: str) -> None:
    """Print the design (JSON with ``--json``)."""
    if getattr(args, "json", False):
        from auvdepth.textformat import dumps

        emit(dumps(design.to_dict()))
    else:
        emit(format_design(design, title))
