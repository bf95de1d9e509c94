"""What the tuner's page shows for a design: the library's numbers and the figures.

:func:`plant_models` builds a vehicle's linear model, depth transfer function and IPDT fit
(Kadam & Tiwari eqs. (14)-(18)), as ``auvdepth tune --vehicle`` does; :func:`evaluate` tunes
the single loop on the fit (or takes free gains), computes the exact-delay margins on the
fit and on the full model, simulates the step on the chosen plant and does the same for the
paper's rule (eqs. (20)-(21)) beside it. A cascade (an inner pitch loop under the depth
loop, :func:`auvdepth.design.cascade.design_cascade`) is designed on the linear model as
``auvdepth tune --structure cascade`` designs it, with its margins at the stern plane, of
the inner loop and at the pitch command, the other inner-loop rule beside it. The figure
functions turn an :class:`Evaluation` into Plotly figure dictionaries (no Plotly import:
Dash sends them as they are), the table functions into rows of text formatted as the CLI
prints them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvdepth.analysis.cascade import (
    BreakPointMargins,
    break_point_warnings,
    cascade_warnings,
    inner_loop,
    stern_plane_loop,
)
from auvdepth.analysis.frequency import (
    Margins,
    loop_frequency_response,
    margin_warnings,
    stability_margins,
)
from auvdepth.analysis.model import analyse_model
from auvdepth.app.state import (
    DesignState,
    cascade_specification,
    cli_commands,
    rule_specification,
)
from auvdepth.design.cascade import INNER_RULES, CascadeDesign, design_cascade
from auvdepth.design.tuning import TuningResult, tune
from auvdepth.errors import AuvdepthError, InputError, ModelError
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.models.ipdt import IPDTFit, identify
from auvdepth.models.linear import LinearModel
from auvdepth.models.transfer import TransferFunctionModel
from auvdepth.models.vehicle import Vehicle
from auvdepth.simulation.inputs import LoopSettings
from auvdepth.simulation.linear import simulate
from auvdepth.simulation.nonlinear import simulate_nonlinear
from auvdepth.simulation.results import NonlinearResult, SimulationResult
from auvdepth.textformat import fmt

__all__ = [
    "LINEAR_SAMPLE_TIME",
    "NONLINEAR_SAMPLE_TIME",
    "Cascade",
    "Design",
    "Evaluation",
    "PlantModels",
    "bode_figure",
    "comparison_rows",
    "design_record",
    "equivalent_commands",
    "evaluate",
    "margin_columns",
    "margin_rows",
    "nyquist_figure",
    "plant_models",
    "step_figure",
]

#: Sample time of the IPDT and linear step responses [s] (``auvdepth simulate``'s default).
LINEAR_SAMPLE_TIME = 0.01
#: Sample and integration step of the nonlinear step response [s] (``auvdepth verify``'s).
NONLINEAR_SAMPLE_TIME = 0.02

#: Frequencies of the Bode and Nyquist views [rad/s] (the span of the paper's Fig. 5).
_OMEGA = np.logspace(-2, 1.5, 700)
_COLOURS = {"design": "#1f77b4", "paper": "#d62728", "reference": "#7f7f7f"}


@dataclass(frozen=True, eq=False)  # compared by identity: a key of the designs' cache
class PlantModels:
    """A vehicle's models for one convention.

    Attributes
    ----------
    vehicle : Vehicle
    convention : str
        The convention used (the vehicle's own when none was asked for).
    linear : LinearModel
        Eq. (14), x = [w, q, theta, z].
    transfer_function : TransferFunctionModel
        Z/delta_s [m/rad], eq. (15).
    fit : IPDTFit or None
        The ramp-asymptote IPDT fit K e^(-ds)/s, eq. (18) (``auvdepth tune``'s default);
        None where it does not apply (e.g. an open-loop unstable vehicle).
    no_single_loop : str or None
        Why the single loop is not designed for the vehicle (None where it is).
    needs_cascade : bool
        The structure ``--structure auto`` chooses is the cascade
        (:attr:`auvdepth.analysis.model.ModelAnalysis.single_loop_obstacle`; then
        ``no_single_loop`` is that sentence).
    """

    vehicle: Vehicle
    convention: str
    linear: LinearModel
    transfer_function: TransferFunctionModel
    fit: IPDTFit | None
    no_single_loop: str | None = None
    needs_cascade: bool = False


def plant_models(vehicle: Vehicle, convention: str | None = None) -> PlantModels:
    """Linear model, depth transfer function and IPDT fit of ``vehicle``, and whether a
    single loop can be designed for it."""
    analysis = analyse_model(vehicle, convention)
    tf = analysis.transfer_function
    obstacle = analysis.single_loop_obstacle
    fit, error = None, None
    try:
        fit = identify(tf, "ramp-asymptote")
    except ModelError as exc:
        error = str(exc)
    return PlantModels(
        vehicle,
        analysis.model.convention,
        analysis.model,
        tf,
        fit,
        obstacle or error,
        obstacle is not None,
    )


@dataclass(frozen=True)
class Design:
    """One single-loop controller on the page: its gains, margins and step response.

    Attributes
    ----------
    label : str
    gains : ControllerGains
    tuning : TuningResult or None
        The rule's result (None for free gains).
    ipdt, full_model : Margins
        Exact-delay margins on the IPDT fit and on the full linear model.
    run : SimulationResult or NonlinearResult
        The step response on the chosen plant.
    """

    label: str
    gains: ControllerGains
    tuning: TuningResult | None
    ipdt: Margins
    full_model: Margins
    run: SimulationResult | NonlinearResult


@dataclass(frozen=True)
class Cascade:
    """One cascade on the page: its design and its step response.

    Attributes
    ----------
    label : str
    design : CascadeDesign
        The gains, the outer plant's IPDT model and the exact-delay margins at the stern
        plane, of the inner loop and at the pitch command.
    run : SimulationResult or NonlinearResult
        The step response on the chosen plant (the vehicle's servo).
    """

    label: str
    design: CascadeDesign
    run: SimulationResult | NonlinearResult

    @property
    def gains(self) -> CascadeGains:
        """The outer and inner gains and the pitch-command limit."""
        return self.design.gains


@dataclass(frozen=True)
class Evaluation:
    """Everything the page shows for a state.

    Attributes
    ----------
    state : DesignState
    models : PlantModels
    design : Design or Cascade
        The chosen rule's (or the free gains') design.
    beside : Design, Cascade or None
        Single loop: Kadam & Tiwari's rule, eqs. (20)-(21), with the same Am (None when
        it is the chosen rule). Cascade: the other inner-loop rule with the same outer
        design (None where it has none; ``notes`` says why).
    notes : tuple of str
    """

    state: DesignState
    models: PlantModels
    design: Design | Cascade
    beside: Design | Cascade | None
    notes: tuple[str, ...] = ()

    @property
    def cascade(self) -> bool:
        """True for the cascade."""
        return isinstance(self.design, Cascade)

    @property
    def travel_limit(self) -> float:
        """The vehicle's stern-plane travel limit [rad]."""
        return self.models.vehicle.stern_plane_limit

    @property
    def designs(self) -> tuple[Design | Cascade, ...]:
        """The chosen design, then the one beside it, if any."""
        return (self.design,) if self.beside is None else (self.design, self.beside)

    def warnings(self) -> tuple[str, ...]:
        """The tuning's warnings and the margins short of common bounds (on either model;
        at each of a cascade's break points, :func:`~auvdepth.analysis.cascade.
        cascade_warnings`)."""
        d = self.design
        if isinstance(d, Cascade):
            out = [f"outer tuning: {w}" for w in d.design.outer_tuning.warnings]
            out += cascade_warnings(d.design.margins)
        else:
            out = list(() if d.tuning is None else d.tuning.warnings)
            for where, m in (("IPDT fit", d.ipdt), ("full model", d.full_model)):
                out += [f"{where}: {w}" for w in margin_warnings(m)]
        run = d.run
        out += [f"step response: {msg}" for msg in run.messages if "saturat" in msg]
        if run.diverged:
            out.append("step response: the simulation diverged")
        return tuple(out)

    def structure_note(self) -> str:
        """Why the cascade is used, for a vehicle no single loop stabilises (else '')."""
        if self.cascade and self.models.needs_cascade:
            return f"{self.models.no_single_loop}; using the cascade"
        return ""


def _step_response(models: PlantModels, state: DesignState, gains: Any) -> Any:
    limit = models.vehicle.stern_plane_limit
    if state.plant == "nonlinear":
        return simulate_nonlinear(
            models.vehicle,
            gains,
            t_end=state.t_end,
            dt=NONLINEAR_SAMPLE_TIME,
            convention=models.convention,
            reference=state.step,
        )
    if isinstance(gains, CascadeGains):  # on the linear model through the vehicle's servo
        run = LoopSettings(t_end=state.t_end, dt=LINEAR_SAMPLE_TIME, reference=state.step)
        return simulate(models.linear, gains, run.with_servo(models.vehicle.servo))
    plant: Any = models.linear
    if state.plant == "ipdt":
        assert models.fit is not None  # (evaluate refuses the single loop without one)
        plant = models.fit.model
    return simulate(
        plant,
        gains,
        t_end=state.t_end,
        dt=LINEAR_SAMPLE_TIME,
        reference=state.step,
        saturation=limit,
    )


def _design(
    label: str, models: PlantModels, state: DesignState, tuning: TuningResult | None, gains: Any
) -> Design:
    assert models.fit is not None
    fit = models.fit.model
    ipdt = tuning.achieved if tuning is not None else stability_margins(fit, gains)
    full = stability_margins(models.transfer_function, gains)
    return Design(label, gains, tuning, ipdt, full, _step_response(models, state, gains))


@functools.lru_cache(maxsize=32)
def _designed_cascade(models: PlantModels, spec: tuple[tuple[str, Any], ...]) -> CascadeDesign:
    """:func:`~auvdepth.design.cascade.design_cascade` on the vehicle's linear model with
    its servo, as ``auvdepth tune --structure cascade`` calls it (cached: a slider of the
    one design leaves the other's unchanged)."""
    servo = models.vehicle.servo
    return design_cascade(
        models.linear,
        travel_limit=servo.travel_limit,
        actuator_time_constant=servo.time_constant,
        **dict(spec),
    )


def _cascade(models: PlantModels, state: DesignState, inner_rule: str) -> Cascade:
    spec = {**cascade_specification(state), "inner_rule": inner_rule}
    # (each inner rule ignores the other's option: a move of that one keeps its cached design)
    spec.pop("damping" if inner_rule == "exact-margin" else "inner_phase_margin")
    design = _designed_cascade(models, tuple(sorted(spec.items())))
    return Cascade(f"{inner_rule} inner loop", design, _step_response(models, state, design.gains))


def evaluate(state: DesignState, models: PlantModels) -> Evaluation:
    """Tune (or take the free gains), analyse and simulate ``state`` and the design beside
    it (the paper's rule, or the cascade's other inner-loop rule).

    Raises
    ------
    AuvdepthError
        A specification the rule cannot meet (e.g. ``InfeasibleSpecificationError`` with
        the feasible range of the phase margin), numbers out of range; the single loop on
        a vehicle it cannot be designed for (``ModelError``, saying why), free gains or
        the IPDT plant with the cascade (``InputError``).
    """
    if state.structure == "cascade":
        return _evaluate_cascade(state, models)
    if models.fit is None:
        raise ModelError(
            f"the single depth loop cannot be designed here: {models.no_single_loop}; "
            "choose the cascade"
        )
    fit = models.fit.model
    if state.mode == "rule":
        spec = rule_specification(state)
        tuning = tune(
            state.rule,
            fit,
            gain_margin=spec.get("gain_margin"),
            phase_margin=spec.get("phase_margin"),
        )
        design = _design(f"rule {state.rule}", models, state, tuning, tuning.gains)
    else:
        gains = ControllerGains(kp=state.kp, ki=state.ki, kd=state.kd)
        design = _design("free gains", models, state, None, gains)
    paper = None
    if state.mode != "rule" or state.rule != "paper":
        result = tune("paper", fit, gain_margin=state.gain_margin)
        paper = _design("rule paper, eqs. (20)-(21)", models, state, result, result.gains)
    return Evaluation(state, models, design, paper)


def _evaluate_cascade(state: DesignState, models: PlantModels) -> Evaluation:
    if state.mode != "rule":
        raise InputError(
            "free gains are for the single loop here: the cascade's gains come from its rules "
            "(auvdepth margins --structure cascade takes given cascade gains)"
        )
    if state.plant == "ipdt":
        raise InputError(
            "the cascade feeds back the pitch, which the IPDT fit K e^(-ds)/s does not have: "
            "choose the full linear model or the nonlinear vehicle"
        )
    design = _cascade(models, state, state.inner_rule)
    other = next(r for r in INNER_RULES if r != state.inner_rule)
    try:
        return Evaluation(state, models, design, _cascade(models, state, other))
    except AuvdepthError as exc:  # the chosen design stands alone
        return Evaluation(state, models, design, None, (f"{other} inner loop: {exc}",))


# ------------------------------------------------------------------------------ tables

#: The margin rows of the page, labelled as ``auvdepth tune`` labels them.
_MARGIN_ROWS = (
    ("gain margin [-]", "gain_margin"),
    ("phase margin [deg]", "phase_margin_deg"),
    ("delay margin [s]", "delay_margin"),
    ("max sensitivity Ms [-]", "max_sensitivity"),
    ("stable", "stable"),
)


#: The one bound a margin row is checked against (the others disabled).
_ONE_BOUND = {
    "gain_margin": {"phase_margin": 0.0, "max_sensitivity": math.inf},
    "phase_margin_deg": {"gain_margin": 0.0, "max_sensitivity": math.inf},
    "max_sensitivity": {"gain_margin": 0.0, "phase_margin": 0.0},
}


def _flagged(field: str, m: Margins | BreakPointMargins | None) -> bool:
    if m is None:
        return False
    if isinstance(m, BreakPointMargins):  # no Ms, no verdict of its own
        if field not in ("gain_margin", "phase_margin_deg"):
            return False
        spec = {k: x for k, x in _ONE_BOUND[field].items() if k != "max_sensitivity"}
        return bool(break_point_warnings(m, **spec))
    if field not in _ONE_BOUND:
        return not m.stable
    return bool(margin_warnings(m, **_ONE_BOUND[field]))


def _margins(ev: Evaluation) -> list[tuple[str, str, Margins | BreakPointMargins | None]]:
    d = ev.design
    if isinstance(d, Cascade):
        m = d.design.margins
        return [
            ("stern", "stern plane (both loops closed)", m.stern_plane),
            ("inner", "inner loop alone", m.inner),
            ("pitch", "pitch command (inner closed)", m.pitch_command),
        ]
    return [("ipdt", "IPDT fit", d.ipdt), ("full", "full linear model", d.full_model)]


def margin_columns(ev: Evaluation) -> list[tuple[str, str]]:
    """The columns of the margins table: (key, heading). The single loop's are the IPDT
    fit and the full linear model; a cascade's its break points, named as ``auvdepth tune
    --structure cascade`` names them."""
    return [(key, heading) for key, heading, _ in _margins(ev)]


def margin_rows(ev: Evaluation) -> list[tuple[str, list[tuple[str, bool]]]]:
    """The margins table: (label, [(cell, short of a bound) per :func:`margin_columns`]).

    Cells are formatted as ``auvdepth tune`` prints them (6 significant digits; ``-``
    where a break point has no such number: the pitch command has no Ms and no verdict of
    its own); a cell is flagged where the margin falls short of the common bounds (GM < 2,
    or a gain reduction by less than 2; PM < 30 deg; Ms > 2:
    :func:`~auvdepth.analysis.frequency.margin_warnings`) or the loop is unstable.
    """
    rows = []
    for label, field in _MARGIN_ROWS:
        cells = []
        for _, _, m in _margins(ev):
            cells.append((fmt(getattr(m, field, None)), _flagged(field, m)))
        rows.append((label, cells))
    return rows


def _metric(run: Any, name: str) -> Any:
    value = getattr(run.metrics, name)
    if name == "peak_stern_plane" and value is not None:
        return math.degrees(value)
    return value


_STEP_ROWS: list[tuple[str, Any]] = [
    ("settling time (2 %) [s]", lambda d: _metric(d.run, "settling_time")),
    ("overshoot [%]", lambda d: _metric(d.run, "overshoot_percent")),
    ("peak stern plane [deg]", lambda d: _metric(d.run, "peak_stern_plane")),
]

_SINGLE_ROWS: list[tuple[str, Any]] = [
    ("kp [rad/m]", lambda d: d.gains.kp),
    ("ki [rad/(m s)]", lambda d: d.gains.ki),
    ("kd [rad s/m]", lambda d: d.gains.kd),
    ("GM on the IPDT fit [-]", lambda d: d.ipdt.gain_margin),
    ("PM on the IPDT fit [deg]", lambda d: d.ipdt.phase_margin_deg),
    ("GM on the full model [-]", lambda d: d.full_model.gain_margin),
    ("PM on the full model [deg]", lambda d: d.full_model.phase_margin_deg),
    ("delay margin, full model [s]", lambda d: d.full_model.delay_margin),
    ("Ms on the full model [-]", lambda d: d.full_model.max_sensitivity),
]


def _pitch_command(d: Cascade, field: str) -> Any:
    m = d.design.margins.pitch_command
    return None if m is None else getattr(m, field)


_CASCADE_ROWS: list[tuple[str, Any]] = [
    ("outer kp [rad/m]", lambda d: d.gains.outer.kp),
    ("outer ki [rad/(m s)]", lambda d: d.gains.outer.ki),
    ("outer kd [rad s/m]", lambda d: d.gains.outer.kd),
    ("inner kp [-]", lambda d: d.gains.inner.kp),
    ("inner ki [1/s]", lambda d: d.gains.inner.ki),
    ("inner kd, on q [s]", lambda d: d.gains.inner.kd),
    ("outer Am [-]", lambda d: d.design.outer_tuning.specification.get("gain_margin")),
    ("outer plant K [m/(s rad)]", lambda d: d.design.outer_sign * d.design.outer_model.gain),
    ("outer plant d [s]", lambda d: d.design.outer_model.dead_time),
    ("GM, stern plane [-]", lambda d: d.design.margins.stern_plane.gain_margin),
    ("PM, stern plane [deg]", lambda d: d.design.margins.stern_plane.phase_margin_deg),
    ("delay margin, stern plane [s]", lambda d: d.design.margins.stern_plane.delay_margin),
    ("Ms, stern plane [-]", lambda d: d.design.margins.stern_plane.max_sensitivity),
    ("PM, inner loop [deg]", lambda d: d.design.margins.inner.phase_margin_deg),
    ("GM, pitch command [-]", lambda d: _pitch_command(d, "gain_margin")),
    ("PM, pitch command [deg]", lambda d: _pitch_command(d, "phase_margin_deg")),
    ("bandwidth separation [-]", lambda d: d.design.margins.bandwidth_ratio),
]


def comparison_rows(ev: Evaluation) -> tuple[list[str], list[list[str]]]:
    """The design beside the chosen one (the paper's rule, or the cascade's other
    inner-loop rule): (column headers, rows of text)."""
    headers = ["", *(d.label for d in ev.designs)]
    spec = [*(_CASCADE_ROWS if ev.cascade else _SINGLE_ROWS), *_STEP_ROWS]
    rows = [[label, *(fmt(get(d), 4) for d in ev.designs)] for label, get in spec]
    return headers, rows


def equivalent_commands(ev: Evaluation, vehicle_argument: str) -> dict[str, str]:
    """The ``auvdepth`` commands that compute what the page shows
    (:func:`auvdepth.app.state.cli_commands`)."""
    fit = ev.models.fit
    return cli_commands(
        ev.state,
        vehicle_argument,
        None if fit is None else fit.gain,
        None if fit is None else fit.dead_time,
        math.degrees(ev.travel_limit),
    )


def design_record(ev: Evaluation, vehicle_argument: str) -> dict[str, Any]:
    """The design as JSON-ready data: the choices, the IPDT fit, both designs with their
    margins and step metrics, and the equivalent ``auvdepth`` commands."""

    def one(d: Design | Cascade) -> dict[str, Any]:
        if isinstance(d, Cascade):
            return {
                "label": d.label,
                "cascade": d.design.to_dict(),
                "step_response": d.run.to_dict(),
            }
        return {
            "label": d.label,
            "gains": d.gains.to_dict(),
            "tuning": None if d.tuning is None else d.tuning.to_dict(),
            "margins": {"ipdt": d.ipdt.to_dict(), "full_model": d.full_model.to_dict()},
            "step_response": d.run.to_dict(),
        }

    fit = ev.models.fit
    beside = None if ev.beside is None else one(ev.beside)
    return {
        "state": ev.state.to_dict(),
        "vehicle": ev.models.vehicle.summary(),
        "convention": ev.models.convention,
        "structure": ev.state.structure,
        "ipdt_fit": None if fit is None else fit.to_dict(),
        "design": one(ev.design),
        ("other_inner_rule" if ev.cascade else "paper_rule"): beside,
        "warnings": list(ev.warnings()),
        "notes": [n for n in (ev.structure_note(), *ev.notes) if n],
        "commands": equivalent_commands(ev, vehicle_argument),
    }


# ----------------------------------------------------------------------------- figures


def _drawn_values(a: Any) -> list[float]:
    """Values to draw, to 6 significant digits (a third of the JSON of full precision)."""
    return [float(f"{v:.6g}") for v in np.asarray(a, dtype=float).tolist()]


def _line(x: Any, y: Any, name: str, colour: str, **extra: Any) -> dict[str, Any]:
    return {
        "type": "scatter",
        "mode": "lines",
        "x": _drawn_values(x),
        "y": _drawn_values(y),
        "name": name,
        "line": {"color": colour, **extra.pop("line", {})},
        **extra,
    }


def _limit_lines(t: list[float], deg: float, label: str, yaxis: str) -> list[dict[str, Any]]:
    # the limits +-deg over the record, one legend entry
    return [
        _line(
            t,
            [sign * deg, sign * deg],
            f"{label} ±{deg:.4g} deg",
            "#444444",
            line={"dash": "dashdot", "width": 1},
            yaxis=yaxis,
            showlegend=sign > 0,
        )
        for sign in (1.0, -1.0)
    ]


def _layout(title: str, **axes: Any) -> dict[str, Any]:
    return {
        "title": {"text": title, "font": {"size": 14}},
        "margin": {"l": 60, "r": 20, "t": 40, "b": 45},
        "legend": {"orientation": "h", "y": -0.18},
        "uirevision": "keep",  # zoom and pan survive a slider move
        **axes,
    }


#: Most samples of a time series drawn (a 30 s run at dt = 0.01 s has 3001): every k-th
#: sample and the last, so that a slider move sends a small page update.
_DRAWN_SAMPLES = 800


def _drawn(series: Any) -> Any:
    a = np.asarray(series)
    k = max(1, math.ceil(a.size / _DRAWN_SAMPLES))
    return a if k == 1 else np.append(a[::k], a[-1]) if (a.size - 1) % k else a[::k]


def step_figure(ev: Evaluation) -> dict[str, Any]:
    """Depth and stern-plane angle of the step on the chosen plant, the travel limit drawn
    (at most 800 samples of each series); for a cascade also the pitch and the pitch
    command, with its limit."""
    data = []
    first = ev.design.run
    data.append(
        _line(
            _drawn(first.time),
            _drawn(first.reference),
            "depth command",
            _COLOURS["reference"],
            line={"dash": "dot"},
        )
    )
    for key, d in zip(("design", "paper"), ev.designs, strict=False):
        dash = "solid" if key == "design" else "dash"
        time = _drawn(d.run.time)
        data.append(_line(time, _drawn(d.run.depth), d.label, _COLOURS[key], line={"dash": dash}))
        data.append(
            _line(
                time,
                np.degrees(_drawn(d.run.stern_plane)),
                d.label,
                _COLOURS[key],
                line={"dash": dash},
                yaxis="y2",
                showlegend=False,
            )
        )
    t = [float(first.time[0]), float(first.time[-1])]
    data += _limit_lines(t, math.degrees(ev.travel_limit), "travel limit", "y2")
    title = f"Step of {ev.state.step:g} m on the {_PLANT_NAMES[ev.state.plant]}"
    depth = {"title": {"text": "depth z [m] (down)"}, "autorange": "reversed"}
    stern = {"title": {"text": "stern plane [deg]"}}
    if not ev.cascade:
        return {
            "data": data,
            "layout": _layout(
                title,
                xaxis={"title": {"text": "time [s]"}, "anchor": "y2"},
                yaxis={**depth, "domain": [0.5, 1.0]},
                yaxis2={**stern, "domain": [0.0, 0.42]},
                height=480,
            ),
        }
    data += _pitch_lines(ev, t)
    return {
        "data": data,
        "layout": _layout(
            title,
            xaxis={"title": {"text": "time [s]"}, "anchor": "y3"},
            yaxis={**depth, "domain": [0.68, 1.0]},
            yaxis2={**stern, "domain": [0.36, 0.62]},
            yaxis3={"title": {"text": "pitch [deg]"}, "domain": [0.0, 0.3]},
            height=620,
        ),
    }


def _pitch_lines(ev: Evaluation, t: list[float]) -> list[dict[str, Any]]:
    """A cascade's pitch and pitch command [deg] and the command's limit, on axis y3."""
    data = []
    for key, d in zip(("design", "paper"), ev.designs, strict=False):
        dash = "solid" if key == "design" else "dash"
        run, time = d.run, _drawn(d.run.time)
        if run.pitch is not None:
            pitch = np.degrees(_drawn(run.pitch))
            data.append(
                _line(
                    time,
                    pitch,
                    f"pitch, {d.label}",
                    _COLOURS[key],
                    line={"dash": dash},
                    yaxis="y3",
                    showlegend=False,
                )
            )
        if run.pitch_command is not None:
            command = np.degrees(_drawn(run.pitch_command))
            data.append(
                _line(
                    time,
                    command,
                    f"pitch command, {d.label}",
                    _COLOURS[key],
                    line={"dash": "dot", "width": 1},
                    yaxis="y3",
                )
            )
    limit = ev.design.gains.pitch_limit if isinstance(ev.design, Cascade) else None
    if limit is not None:
        data += _limit_lines(t, math.degrees(limit), "pitch-command limit", "y3")
    return data


_PLANT_NAMES = {
    "ipdt": "IPDT fit",
    "linear": "full linear model",
    "nonlinear": "nonlinear vehicle",
}


_UNIT = ControllerGains(kp=1.0)


def _loops(ev: Evaluation) -> list[tuple[str, Any, Any, Margins, str]]:
    """(name, plant, controller, margins, dash) of the loops drawn: the single loop on the
    IPDT fit and on the full model; a cascade broken at the stern plane (both loops
    closed) and its inner loop alone, each a rational loop with the exact delay."""
    d = ev.design
    if isinstance(d, Cascade):
        c = d.design
        kw = {"input_delay": c.input_delay, "actuator_time_constant": c.actuator_time_constant}
        return [
            ("stern plane", stern_plane_loop(ev.models.linear, c.gains, **kw), _UNIT,
             c.margins.stern_plane, "solid"),
            ("inner loop", inner_loop(ev.models.linear, c.gains, **kw), _UNIT,
             c.margins.inner, "dash"),
        ]  # fmt: skip
    assert ev.models.fit is not None
    return [
        ("IPDT fit", ev.models.fit.model, d.gains, d.ipdt, "solid"),
        ("full linear model", ev.models.transfer_function, d.gains, d.full_model, "dash"),
    ]


def bode_figure(ev: Evaluation) -> dict[str, Any]:
    """Bode plot of the design's loop with the exact delay, the gain and phase margins marked
    (on the IPDT fit and on the full linear model; for a cascade broken at the stern plane,
    and its inner loop alone)."""
    data = []
    phase_low, phase_high = -180.0, 0.0  # (an unstable pitch lifts a cascade's above 0)
    for name, plant, controller, m, dash in _loops(ev):
        resp = loop_frequency_response(plant, controller, _OMEGA)
        mag = 20.0 * np.log10(np.abs(resp))
        phase = np.degrees(np.unwrap(np.angle(resp)))
        phase_low = min(phase_low, float(phase.min()))
        phase_high = max(phase_high, float(phase.max()))
        colour = _COLOURS["design"] if dash == "solid" else "#2ca02c"
        data.append(_line(_OMEGA, mag, name, colour, line={"dash": dash}))
        data.append(
            _line(_OMEGA, phase, name, colour, line={"dash": dash}, yaxis="y2", showlegend=False)
        )
        wpc, wgc = m.phase_crossover_frequency, m.gain_crossover_frequency
        if math.isfinite(m.gain_margin) and math.isfinite(wpc) and wpc > 0:
            data.append(
                _line(
                    [wpc, wpc],
                    [-20.0 * math.log10(m.gain_margin), 0.0],
                    f"GM {fmt(m.gain_margin, 4)} ({name})",
                    colour,
                    mode="lines+markers",
                    line={"width": 3},
                )
            )
        if math.isfinite(m.phase_margin) and math.isfinite(wgc) and wgc > 0:
            at = float(np.interp(math.log(wgc), np.log(_OMEGA), phase))
            data.append(
                _line(
                    [wgc, wgc],
                    [at - m.phase_margin_deg, at],
                    f"PM {fmt(m.phase_margin_deg, 4)} deg ({name})",
                    colour,
                    mode="lines+markers",
                    line={"width": 3},
                    yaxis="y2",
                )
            )
    broken = " broken at the stern plane" if ev.cascade else ""
    return {
        "data": data,
        "layout": _layout(
            f"Loop L(jω){broken} with the exact delay",
            xaxis={"title": {"text": "ω [rad/s]"}, "type": "log", "anchor": "y2"},
            yaxis={"title": {"text": "|L| [dB]"}, "domain": [0.55, 1.0]},
            yaxis2={
                "title": {"text": "phase [deg]"},
                "domain": [0.0, 0.45],
                "range": [max(phase_low, -720.0) - 10.0, min(phase_high, 720.0) + 10.0],
            },
            height=480,
        ),
    }


def nyquist_figure(ev: Evaluation) -> dict[str, Any]:
    """Nyquist plot of the exact-delay loop near -1, with the circle of radius 1/Ms."""
    data = []
    for name, plant, controller, m, dash in _loops(ev):
        resp = loop_frequency_response(plant, controller, _OMEGA)
        colour = _COLOURS["design"] if dash == "solid" else "#2ca02c"
        data.append(_line(resp.real, resp.imag, name, colour, line={"dash": dash}))
        if math.isfinite(m.max_sensitivity) and m.max_sensitivity > 0:
            phi = np.linspace(0.0, 2.0 * math.pi, 121)
            r = 1.0 / m.max_sensitivity
            data.append(
                _line(
                    -1.0 + r * np.cos(phi),
                    r * np.sin(phi),
                    f"|1 + L| = 1/Ms ({name})",
                    colour,
                    line={"dash": "dot", "width": 1},
                )
            )
    data.append(
        {
            "type": "scatter",
            "mode": "markers",
            "x": [-1.0],
            "y": [0.0],
            "name": "-1",
            "marker": {"symbol": "x", "size": 11, "color": "#000000"},
        }
    )
    return {
        "data": data,
        "layout": _layout(
            "Nyquist plot, exact delay (ω from 0.01 to 31.6 rad/s)",
            xaxis={"title": {"text": "Re L"}, "range": [-2.5, 1.0], "zeroline": True},
            yaxis={
                "title": {"text": "Im L"},
                "range": [-2.0, 1.0],
                "scaleanchor": "x",
                "zeroline": True,
            },
            height=480,
        ),
    }
