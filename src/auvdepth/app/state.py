"""A design as the tuner's page holds it: the choices, their URL query and the CLI commands.

:class:`DesignState` is what the controls of the page set (vehicle, convention, plant,
structure, rule and specification or free gains, the cascade's inner loop, step and
duration). It round-trips through
the page's URL query (:meth:`DesignState.to_query`, :func:`state_from_query`), so a design
can be shared as a link, and it writes the ``auvdepth`` commands that compute the same
numbers (:func:`cli_commands`). Angles are in degrees here, as at every edge of the package
(``phase_margin_deg``); the views convert to radians before calling the library.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal
from urllib.parse import parse_qsl, urlencode

from auvdepth import validation as v
from auvdepth.design.cascade import INNER_RULES
from auvdepth.design.rules import RULES, rule_names
from auvdepth.errors import AuvdepthError
from auvdepth.models.vehicle import CONVENTIONS

__all__ = [
    "PLANTS",
    "STRUCTURES",
    "DesignState",
    "cascade_specification",
    "cli_commands",
    "rule_specification",
    "state_from_query",
]

#: The plants a design is viewed on: the IPDT fit (Kadam & Tiwari eq. (18)), the full
#: linear depth-plane model (eqs. (14)-(15)) and the nonlinear vehicle.
PLANTS: dict[str, str] = {
    "ipdt": "IPDT fit K e^(-ds)/s (eq. 18)",
    "linear": "full linear model (eqs. 14-15)",
    "nonlinear": "nonlinear vehicle",
}

#: Loop structures: the paper's single depth loop (PD on depth, eq. (19)), and a cascade
#: whose outer depth loop commands the pitch of an inner pitch loop (successive loop
#: closure: Prestero 2001, sec. 9; Fossen 2021, sec. 16.3; :mod:`auvdepth.design.cascade`).
STRUCTURES: dict[str, str] = {
    "single": "single depth loop (eq. 19)",
    "cascade": "cascade: depth loop over an inner pitch loop",
}

Plant = Literal["ipdt", "linear", "nonlinear"]
Mode = Literal["rule", "gains"]
Structure = Literal["single", "cascade"]
OuterGainMargin = Literal["chosen", "given"]


@dataclass(frozen=True)
class DesignState:
    """The choices of the tuner's page.

    Parameters
    ----------
    vehicle : str
        Key of the vehicle: a preset name, the vehicle file the app was started with, or
        ``'upload'`` for a TOML file uploaded in the page.
    convention : str or None
        Modelling convention (None: the vehicle's own).
    plant : {'ipdt', 'linear', 'nonlinear'}
        The plant the step response and the loop views are drawn for (:data:`PLANTS`).
    structure : {'single', 'cascade'}
        Loop structure (:data:`STRUCTURES`).
    mode : {'rule', 'gains'}
        Gains from a tuning rule applied to the IPDT fit, or given freely (the single
        loop only).
    rule : str
        Tuning rule (:func:`auvdepth.design.rules.rule_names`); the outer loop's in a
        cascade.
    gain_margin : float
        Am [-] for the rules that take one.
    phase_margin_deg : float or None
        Phase-margin specification [deg] for the rules that take one; None for none.
    kp, ki, kd : float
        Free gains [rad/m], [rad/(m s)], [rad s/m] (mode ``'gains'``).
    step : float
        Depth step [m].
    t_end : float
        Duration of the step response [s].
    inner_rule : {'exact-margin', 'pole-placement'}
        Cascade: the inner loop's rule (:data:`auvdepth.design.cascade.INNER_RULES`).
    inner_phase_margin_deg : float
        Cascade, ``'exact-margin'``: the inner loop's phase margin [deg].
    damping : float
        Cascade, ``'pole-placement'``: damping ratio of the pitch poles [-].
    pitch_limit_deg : float
        Cascade: limit of the pitch command [deg].
    outer_gain_margin : {'chosen', 'given'}
        Cascade, a rule that takes Am: Am chosen by the design among 2, 3, 4, 5, 6 and 8
        (the one ranked best, as ``auvdepth tune`` without ``--gain-margin``), or
        ``gain_margin``.

    The cascade's defaults are those of ``auvdepth tune --structure cascade``.
    """

    vehicle: str = "kadam-tiwari"
    convention: str | None = None
    plant: Plant = "linear"
    structure: Structure = "single"
    mode: Mode = "rule"
    rule: str = "gain-margin"
    gain_margin: float = 2.0
    phase_margin_deg: float | None = None
    kp: float = 0.2236  # Table II, Am = 2
    ki: float = 0.0
    kd: float = 0.3401
    step: float = 1.0
    t_end: float = 30.0
    inner_rule: str = "exact-margin"
    inner_phase_margin_deg: float = 60.0
    damping: float = 0.8
    pitch_limit_deg: float = 15.0
    outer_gain_margin: OuterGainMargin = "chosen"

    def to_query(self) -> str:
        """The URL query string of the state (``?``-less): the vehicle and the structure
        (whose default depends on the vehicle: the cascade where no single loop
        stabilises it), and the other choices where they differ from the defaults."""
        default = DesignState()
        items = []
        for f in fields(self):
            value = getattr(self, f.name)
            always = f.name in ("vehicle", "structure")
            if value is not None and (always or value != getattr(default, f.name)):
                items.append((_QUERY_NAMES[f.name], _text(value)))
        return urlencode(items)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary of the choices."""
        return asdict(self)


#: URL query names of the fields.
_QUERY_NAMES = {
    "vehicle": "vehicle",
    "convention": "convention",
    "plant": "plant",
    "structure": "structure",
    "mode": "mode",
    "rule": "rule",
    "gain_margin": "am",
    "phase_margin_deg": "pm_deg",
    "kp": "kp",
    "ki": "ki",
    "kd": "kd",
    "step": "step",
    "t_end": "t_end",
    "inner_rule": "inner_rule",
    "inner_phase_margin_deg": "inner_pm_deg",
    "damping": "damping",
    "pitch_limit_deg": "pitch_limit_deg",
    "outer_gain_margin": "outer_am",
}

#: Allowed values of the numeric fields (those of the CLI's flags).
_BOUNDS = {
    "gain_margin": v.GAIN_MARGIN,
    "phase_margin_deg": v.PHASE_MARGIN.in_degrees(),
    "kp": v.GIVEN_CONTROLLER_GAIN,
    "ki": v.GIVEN_CONTROLLER_GAIN,
    "kd": v.GIVEN_CONTROLLER_GAIN,
    "step": v.DEPTH,
    "t_end": v.TIME_SPAN,
    "inner_phase_margin_deg": v.PHASE_MARGIN.in_degrees(),
    "damping": v.DAMPING,
    "pitch_limit_deg": v.PITCH_LIMIT_DEG,
}


def _text(value: Any) -> str:
    return repr(float(value)).removesuffix(".0") if isinstance(value, float) else str(value)


def _number(name: str, key: str, text: str) -> float:
    """The value of field ``name`` given as URL parameter ``key``."""
    try:
        x = float(text)
    except ValueError:
        raise AuvdepthError(f"{key} must be a number, got {text[:40]!r}") from None
    return float(_BOUNDS[name].check(key, x))


def state_from_query(
    query: str | Mapping[str, str | None],
    vehicles: Sequence[str],
    default: DesignState | None = None,
) -> tuple[DesignState, tuple[str, ...]]:
    """The state a URL query describes, and a message for each value it could not take.

    Parameters
    ----------
    query : str or mapping
        ``'am=2.5&plant=ipdt'`` (a leading ``?`` is allowed) or its items (a None value: the
        control is empty).
    vehicles : sequence of str
        The vehicle keys the app offers; any other vehicle is refused (a URL never names a
        file on the server).
    default : DesignState, optional
        The state of the choices not in the query (default: :class:`DesignState`'s).

    Returns
    -------
    (DesignState, tuple of str)
        Unknown names and refused values keep their defaults, each with a message.
    """
    items: dict[str, str | None] = (
        dict(parse_qsl(query.removeprefix("?"), keep_blank_values=True))
        if isinstance(query, str)
        else dict(query)
    )
    names = {q: f for f, q in _QUERY_NAMES.items()}
    choices: dict[str, Sequence[str]] = {
        "vehicle": vehicles,
        "convention": tuple(CONVENTIONS),
        "plant": tuple(PLANTS),
        "structure": tuple(STRUCTURES),
        "mode": ("rule", "gains"),
        "rule": rule_names(),
        "inner_rule": tuple(INNER_RULES),
        "outer_gain_margin": ("chosen", "given"),
    }
    values: dict[str, Any] = {}
    messages = []
    for key, text in items.items():
        name = names.get(key)
        if name is None:
            messages.append(f"unknown URL parameter {key[:40]!r} ignored")
            continue
        if text is None:
            messages.append(f"{key} is empty; the default is used")
            continue
        try:
            if name in choices:
                if text not in choices[name]:
                    raise AuvdepthError(
                        f"{key} must be one of {', '.join(choices[name])}, got {text[:40]!r}"
                    )
                values[name] = text
            else:
                values[name] = _number(name, key, text)
        except AuvdepthError as exc:
            messages.append(f"{exc}; the default is used")
    return replace(default or DesignState(), **values), tuple(messages)


def rule_specification(state: DesignState) -> dict[str, float | None]:
    """The keywords of :func:`auvdepth.design.tuning.tune` the state's rule takes.

    ``gain_margin`` [-] for the rules that take one; ``phase_margin`` [rad] for those that
    take one, when the state specifies it.
    """
    takes = RULES[state.rule].parameters
    spec: dict[str, float | None] = {}
    if "gain_margin" in takes:
        spec["gain_margin"] = state.gain_margin
    if "phase_margin" in takes and state.phase_margin_deg is not None:
        spec["phase_margin"] = math.radians(state.phase_margin_deg)
    return spec


def cascade_specification(state: DesignState) -> dict[str, Any]:
    """The keywords of :func:`auvdepth.design.cascade.design_cascade` the state gives, as
    ``auvdepth tune --structure cascade`` gives them (the vehicle's travel limit and servo
    lag are the vehicle's).

    ``outer_rule``; ``gain_margin`` [-] (None: chosen by the design); ``phase_margin``
    [rad] or None; ``inner_rule``; ``inner_phase_margin`` [rad]; ``damping`` [-];
    ``pitch_limit`` [rad].
    """
    spec = rule_specification(state)
    return {
        "outer_rule": state.rule,
        "gain_margin": spec.get("gain_margin") if state.outer_gain_margin == "given" else None,
        "phase_margin": spec.get("phase_margin"),
        "inner_rule": state.inner_rule,
        "inner_phase_margin": math.radians(state.inner_phase_margin_deg),
        "damping": state.damping,
        "pitch_limit": math.radians(state.pitch_limit_deg),
    }


def _cascade_flags(state: DesignState) -> list[str]:
    """``--structure cascade``, the outer rule and the inner loop's options, as
    :func:`cascade_specification` (the inner rule's own option only)."""
    spec = cascade_specification(state)
    flags = ["--structure", "cascade", "--rule", state.rule]
    if spec["gain_margin"] is not None:
        flags += ["--gain-margin", _text(state.gain_margin)]
    if spec["phase_margin"] is not None:
        flags += ["--phase-margin-deg", _text(state.phase_margin_deg)]
    flags += ["--inner-rule", state.inner_rule]
    if state.inner_rule == "exact-margin":
        flags += ["--inner-phase-margin-deg", _text(state.inner_phase_margin_deg)]
    else:
        flags += ["--damping", _text(state.damping)]
    return [*flags, "--pitch-limit-deg", _text(state.pitch_limit_deg)]


def _rule_flags(state: DesignState) -> list[str]:
    spec = rule_specification(state)
    flags = ["--rule", state.rule]
    if "gain_margin" in spec:
        flags += ["--gain-margin", _text(state.gain_margin)]
    if "phase_margin" in spec:
        flags += ["--phase-margin-deg", _text(state.phase_margin_deg)]
    return flags


def _gain_flags(state: DesignState) -> list[str]:
    return ["--kp", _text(state.kp), "--ki", _text(state.ki), "--kd", _text(state.kd)]


def cli_commands(
    state: DesignState,
    vehicle_argument: str,
    gain: float | None,
    dead_time: float | None,
    travel_limit_deg: float,
) -> dict[str, str]:
    """The ``auvdepth`` commands that compute what the page shows for ``state``.

    Parameters
    ----------
    state : DesignState
    vehicle_argument : str
        What ``--vehicle`` is given: the preset name or the vehicle file's path.
    gain, dead_time : float or None
        The IPDT fit K [m/(s rad)] and d [s] the single loop is tuned on (written in full,
        for the IPDT plant's simulation); None for a cascade on a vehicle without one.
    travel_limit_deg : float
        The vehicle's stern-plane travel limit [deg] (given to the IPDT plant's simulation,
        whose default is 30 deg).

    Returns
    -------
    dict of str
        ``'design'`` (tune or margins), ``'step_response'`` (simulate, or verify on the
        nonlinear vehicle), ``'verification'`` and ``'robustness'`` (omitted where no command
        computes the same: verify and robustness tune by a rule, and robustness takes no
        phase margin).
    """
    vehicle = ["--vehicle", vehicle_argument]
    if state.convention is not None:
        vehicle += ["--convention", state.convention]
    ipdt = ["--gain", repr(gain), "--dead-time", repr(dead_time)]
    cascade = state.structure == "cascade"
    by_rule = cascade or state.mode == "rule"
    if cascade:
        controller = _cascade_flags(state)
    else:
        controller = _rule_flags(state) if by_rule else _gain_flags(state)
    run = ["--step", _text(state.step), "--t-end", _text(state.t_end)]
    out: dict[str, list[str]] = {}
    if by_rule:
        out["design"] = ["tune", *vehicle, *controller]
    else:
        out["design"] = ["margins", *vehicle, *ipdt, *controller]
    # (a cascade is designed on the linear model: there is no IPDT fit to leave the servo out of)
    unfitted = [] if cascade else ["--no-actuator-in-fit"]
    verify = ["verify", *vehicle, *(controller if by_rule else []), *unfitted]
    if state.plant == "ipdt" and not cascade:
        limit = ["--saturation-deg", f"{travel_limit_deg:.12g}"]
        out["step_response"] = ["simulate", *ipdt, *controller, *run, *limit]
    elif state.plant == "linear":
        out["step_response"] = ["simulate", *vehicle, *controller, *run]
    if by_rule:
        out["verification"] = verify
        if state.plant == "nonlinear":
            out["step_response"] = [
                *verify,
                "--steps",
                _text(state.step),
                "--t-end",
                _text(state.t_end),
            ]
        if rule_specification(state).get("phase_margin") is None:
            out["robustness"] = ["robustness", *vehicle, *controller]
    return {k: shlex.join(["auvdepth", *args]) for k, args in out.items()}
