"""The tuner's page in Dash: layout, callbacks and the local server on 127.0.0.1.

:class:`Tuner` holds the vehicles the page offers and has one method per callback; the
methods take and return plain values, so they are tested without a browser. Every script
and style comes from the installed Dash and Plotly packages (``serve_locally``): the page
works offline. The long runs (nonlinear verification, robustness study) are streaming
callbacks: they run in a worker thread and send their progress while it lasts.
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import functools
import logging
import math
import os
import socket
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import replace
from typing import Any
from urllib.parse import parse_qsl

import dash
from dash import Dash, Input, Output, State, dcc, html
from werkzeug.serving import make_server

from auvdepth.app.state import (
    PLANTS,
    STRUCTURES,
    DesignState,
    rule_specification,
    state_from_query,
)
from auvdepth.app.views import (
    Cascade,
    Evaluation,
    PlantModels,
    bode_figure,
    comparison_rows,
    design_record,
    equivalent_commands,
    evaluate,
    margin_columns,
    margin_rows,
    nyquist_figure,
    plant_models,
    step_figure,
)
from auvdepth.design.cascade import INNER_RULES
from auvdepth.design.rules import RULES, rule_names
from auvdepth.errors import AuvdepthError, InputError, VehicleFileError
from auvdepth.models.vehicle import CONVENTIONS, Vehicle, list_presets, load_vehicle, parse_vehicle
from auvdepth.report.robustness import format_robustness
from auvdepth.studies.robustness import robustness_study
from auvdepth.studies.verify import run_cascade_verification, run_verification
from auvdepth.textformat import dumps, fmt

__all__ = ["CONTROLS", "MAX_ROBUSTNESS_SAMPLES", "UPLOAD", "Tuner", "serve"]

#: The vehicle key of a TOML file uploaded in the page.
UPLOAD = "upload"
#: The largest robustness study the page runs (the CLI runs up to 10^7 variants).
MAX_ROBUSTNESS_SAMPLES = 10_000

#: The controls of the design, as (component id, property); their values are the
#: arguments of the callbacks, in this order, and the URL holds them.
CONTROLS: tuple[tuple[str, str], ...] = (
    ("vehicle", "value"),
    ("convention", "value"),
    ("plant", "value"),
    ("structure", "value"),
    ("mode", "value"),
    ("rule", "value"),
    ("gain-margin", "value"),
    ("pm-on", "value"),
    ("phase-margin", "value"),
    ("kp", "value"),
    ("ki", "value"),
    ("kd", "value"),
    ("step", "value"),
    ("t-end", "value"),
    ("inner-rule", "value"),
    ("inner-phase-margin", "value"),
    ("damping", "value"),
    ("pitch-limit", "value"),
    ("am-chosen", "value"),
)
_FIELDS = (
    "vehicle",
    "convention",
    "plant",
    "structure",
    "mode",
    "rule",
    "am",
    None,
    "pm_deg",
    "kp",
    "ki",
    "kd",
    "step",
    "t_end",
    "inner_rule",
    "inner_pm_deg",
    "damping",
    "pitch_limit_deg",
    "outer_am",
)
#: The phase margin the control shows when none is specified [deg].
_PM_SHOWN = 60.0
_PLANT_OPTIONS = [{"label": f" {text}", "value": k} for k, text in PLANTS.items()]
_MODE_OPTIONS = [
    {"label": " tuning rule", "value": "rule"},
    {"label": " free gains", "value": "gains"},
]
_INNER_OPTIONS = [{"label": f" {k}: {text}", "value": k} for k, text in INNER_RULES.items()]
_AM_CHOSEN = {
    "label": " cascade: Am chosen by the design (2, 3, 4, 5, 6 or 8, the best ranked)",
    "value": "on",
}
_FLAG = {"backgroundColor": "#f8d7da", "color": "#721c24"}
_MONO = {"fontFamily": "monospace", "whiteSpace": "pre-wrap", "fontSize": "12px"}


def _decode_upload(contents: str) -> str:
    """The text of a dcc.Upload data URL."""
    _, _, payload = contents.partition(",")
    try:
        return base64.b64decode(payload, validate=True).decode("utf-8")
    except (binascii.Error, UnicodeDecodeError):
        raise VehicleFileError(
            "the uploaded file is not UTF-8 text; give a vehicle TOML file"
        ) from None


@functools.lru_cache(maxsize=16)
def _uploaded_vehicle(text: str, name: str) -> Vehicle:
    return parse_vehicle(text, source=name)


@functools.lru_cache(maxsize=32)
def _models(key: str, upload: tuple[str, str] | None, convention: str | None) -> PlantModels:
    """The models of a preset or vehicle file (``upload`` None) or of an uploaded file
    (text, name)."""
    vehicle = load_vehicle(key) if upload is None else _uploaded_vehicle(*upload)
    return plant_models(vehicle, convention)


class Tuner:
    """The tuner's vehicles and callbacks.

    Parameters
    ----------
    vehicle : str
        The vehicle the page starts with: a preset name or the path of a vehicle TOML
        file (validated here, as the CLI does; offered in the page beside the presets).

    Raises
    ------
    VehicleFileError
        Unknown preset or a malformed vehicle file.
    """

    def __init__(self, vehicle: str = "kadam-tiwari") -> None:
        load_vehicle(vehicle)  # refused here, before the server starts
        self.presets = list_presets()
        self.start = vehicle
        self.vehicles = [*self.presets, *([] if vehicle in self.presets else [vehicle]), UPLOAD]
        self.default = self.auto_structure(DesignState(vehicle=vehicle), None)

    # ----------------------------------------------------------------------- the state
    def state(self, values: Sequence[Any]) -> tuple[DesignState, tuple[str, ...]]:
        """The design the control values (in :data:`CONTROLS` order) describe."""
        query: dict[str, str | None] = {}
        given = dict(zip(_FIELDS, values, strict=True))
        pm_on = bool(given.pop(None))
        for name, value in given.items():
            assert name is not None
            if name == "convention" and not value:
                continue
            if name == "pm_deg" and not pm_on:
                continue
            if name == "outer_am":
                value = "chosen" if value else "given"
            if name in ("am", "pm_deg", "inner_pm_deg") and isinstance(value, (int, float)):
                # a slider's steps carry binary noise (2.0500000000000003): 12 digits
                value = f"{value:.12g}"
            query[name] = None if value is None or value == "" else str(value)
        return state_from_query(query, self.vehicles, self.default)

    def control_values(self, state: DesignState) -> list[Any]:
        """The control values (in :data:`CONTROLS` order) that show ``state``."""
        pm = state.phase_margin_deg
        return [
            state.vehicle,
            state.convention or "",
            state.plant,
            state.structure,
            state.mode,
            state.rule,
            state.gain_margin,
            ["on"] if pm is not None else [],
            _PM_SHOWN if pm is None else pm,
            state.kp,
            state.ki,
            state.kd,
            state.step,
            state.t_end,
            state.inner_rule,
            state.inner_phase_margin_deg,
            state.damping,
            state.pitch_limit_deg,
            ["on"] if state.outer_gain_margin == "chosen" else [],
        ]

    def auto_structure(
        self, state: DesignState, upload: dict[str, str] | None, only_cascade: bool = False
    ) -> DesignState:
        """``state`` with the structure ``--structure auto`` chooses for its vehicle: the
        cascade where no single loop stabilises it, else (unless ``only_cascade``) the
        single loop; then a plant and a controller the structure takes (the cascade has
        no IPDT plant and no free gains here)."""
        try:
            needs = self.models(state, upload).needs_cascade
        except AuvdepthError:
            needs = False  # (update_views says why)
        if needs or not only_cascade:
            state = replace(state, structure="cascade" if needs else "single")
        return _for_structure(state)

    def vehicle_argument(self, state: DesignState, upload: dict[str, str] | None) -> str:
        """What ``--vehicle`` is given in the equivalent commands."""
        if state.vehicle == UPLOAD:
            return (upload or {}).get("name", "VEHICLE.toml")
        return state.vehicle

    def vehicle(self, state: DesignState, upload: dict[str, str] | None) -> Vehicle | None:
        """The uploaded vehicle, or None for a preset or the start file."""
        if state.vehicle != UPLOAD:
            return None
        if not upload:
            raise VehicleFileError("no vehicle file uploaded yet: upload a vehicle TOML file")
        return _uploaded_vehicle(upload["text"], upload["name"])

    def models(self, state: DesignState, upload: dict[str, str] | None) -> PlantModels:
        """The vehicle's models for the state's convention (cached)."""
        self.vehicle(state, upload)  # checks that a file was uploaded
        text = None if state.vehicle != UPLOAD or not upload else (upload["text"], upload["name"])
        return _models(state.vehicle, text, state.convention)

    def evaluation(self, state: DesignState, upload: dict[str, str] | None) -> Evaluation:
        """:func:`auvdepth.app.views.evaluate` of the state."""
        return evaluate(state, self.models(state, upload))

    # ----------------------------------------------------------------------- callbacks
    def sync_url(
        self,
        triggered: str | None,
        search: str | None,
        *values: Any,
        upload: dict[str, str] | None = None,
    ) -> list[Any]:
        """Keep the URL and the controls in step.

        On page load or navigation (``triggered`` None or ``'url'``) the controls take the
        URL's state; when a control moves, the URL takes the controls' state. A URL without
        a structure, and a change of vehicle, take the structure ``auvdepth tune
        --structure auto`` chooses (the cascade for a vehicle no single loop stabilises);
        a change of convention takes the cascade where it is needed. Returns the control
        values, the URL query and the messages about refused URL values
        (``dash.no_update`` where nothing changes).
        """
        if triggered in (None, "url"):
            query = search or ""
            state, messages = state_from_query(query, self.vehicles, self.default)
            if "structure" in dict(parse_qsl(query.removeprefix("?"))):
                state = _for_structure(state)
            else:
                state = self.auto_structure(state, upload)
            return [*self.control_values(state), dash.no_update, _message_list(messages, "")]
        state, messages = self.state(values)
        if triggered in ("vehicle", "convention"):
            fixed = self.auto_structure(state, upload, only_cascade=triggered == "convention")
        else:
            fixed = _for_structure(state)
        keep = [dash.no_update] * len(CONTROLS)
        controls = keep if fixed == state else self.control_values(fixed)
        return [*controls, "?" + fixed.to_query(), _message_list(messages, "")]

    def update_views(self, upload: dict[str, str] | None, *values: Any) -> list[Any]:
        """The slider callback: margins, warnings, figures, comparison and commands.

        Returns, in order: the status line, the margins table, the warnings, the step,
        Bode and Nyquist figures, the comparison table, the commands, the note on the
        structure and the error line (``dash.no_update`` for the views when the design
        cannot be computed; the status line says so and the error line why).
        """
        start = time.perf_counter()
        state, _ = self.state(values)
        try:
            ev = self.evaluation(state, upload)
            views = [
                _margins_table(ev),
                _message_list([*ev.warnings(), *ev.notes]),
                step_figure(ev),
                bode_figure(ev),
                nyquist_figure(ev),
                _comparison_table(ev),
                _commands(equivalent_commands(ev, self.vehicle_argument(state, upload))),
                ev.structure_note(),
            ]
        except AuvdepthError as exc:
            status = "not computed, for the reason below (the views show the last design computed)"
            return [status] + [dash.no_update] * 7 + ["", str(exc)]
        ms = f"computed in {1e3 * (time.perf_counter() - start):.0f} ms"
        return [f"{_status(ev)}; {ms}", *views, ""]

    def enable_controls(
        self,
        mode: str,
        rule: str,
        pm_on: Sequence[str],
        structure: str = "single",
        inner_rule: str = "exact-margin",
        am_chosen: Sequence[str] = ("on",),
    ) -> list[bool]:
        """``disabled`` of the rule, Am, PM switch, PM and the three gain controls, then of
        the Am slider, the switch 'Am chosen by the design', the IPDT plant and the free
        gains (neither for the cascade), the inner rule, its phase margin, the damping and
        the pitch limit (the cascade's)."""
        takes = RULES[rule].parameters if rule in RULES else ()
        cascade = structure == "cascade"
        by_rule = mode == "rule" or cascade
        no_pm = not by_rule or "phase_margin" not in takes
        no_am = cascade and ("gain_margin" not in takes or bool(am_chosen))
        return [
            not by_rule,
            no_pm,
            no_pm or not pm_on,
            *([by_rule] * 3),
            no_am,
            not cascade or "gain_margin" not in takes,
            cascade,
            cascade,
            not cascade,
            not cascade or inner_rule != "exact-margin",
            not cascade or inner_rule != "pole-placement",
            not cascade,
        ]

    def upload(self, contents: str | None, name: str | None) -> list[Any]:
        """Check an uploaded vehicle file as the CLI checks a vehicle file.

        Returns the store's data ({'name', 'text'}), the vehicle control's value and the
        message (the one-line error of a malformed file).
        """
        if contents is None:
            return [dash.no_update, dash.no_update, ""]
        label = name or "uploaded.toml"
        try:
            text = _decode_upload(contents)
            vehicle = _uploaded_vehicle(text, label)
        except AuvdepthError as exc:
            return [dash.no_update, dash.no_update, str(exc)]
        return [
            {"name": label, "text": text},
            UPLOAD,
            f"{label}: vehicle {vehicle.name!r} ({vehicle.title}) checked",
        ]

    def export_json(self, upload: dict[str, str] | None, *values: Any) -> Any:
        """The design as a JSON download (dcc.Download data)."""
        state, _ = self.state(values)
        try:
            ev = self.evaluation(state, upload)
        except AuvdepthError:
            return dash.no_update
        record = design_record(ev, self.vehicle_argument(state, upload))
        return {"content": dumps(record), "filename": "auvdepth-design.json"}

    async def verify(
        self, upload: dict[str, str] | None, *values: Any
    ) -> AsyncIterator[list[Any]]:
        """Run the nonlinear verification of the design, streaming its stages.

        Yields [progress value (None while running: an indeterminate bar), log text]. The
        single loop's verification tunes by the state's rule on the IPDT fit of the vehicle
        alone (as the page does: ``auvdepth verify --no-actuator-in-fit``); a cascade's
        verifies the page's design (``auvdepth verify --structure cascade``).
        """
        state, _ = self.state(values)
        cascade = state.structure == "cascade"
        if state.mode != "rule" and not cascade:
            yield [0, "the verification tunes by a rule: choose 'tuning rule' above"]
            return
        lines: list[str] = []
        try:
            vehicle = self.vehicle(state, upload) or load_vehicle(state.vehicle)
            ev = self.evaluation(state, upload) if cascade else None
        except AuvdepthError as exc:
            yield [0, str(exc)]
            return
        spec = rule_specification(state)
        job: Callable[[], Any]
        if ev is not None and isinstance(ev.design, Cascade):
            job = functools.partial(
                run_cascade_verification,
                vehicle,
                ev.design.design,
                convention=state.convention,
                progress=lines.append,
            )
        else:
            job = functools.partial(
                run_verification,
                vehicle,
                state.rule,
                convention=state.convention,
                gain_margin=spec.get("gain_margin"),
                phase_margin=spec.get("phase_margin"),
                include_actuator_in_fit=False,
                progress=lines.append,
            )
        async for frame in _stream(job, lambda: [None, "\n".join(lines)]):
            if isinstance(frame, BaseException):
                yield [0, "\n".join([*lines, f"error: {frame}"])]
                return
            if not isinstance(frame, list):
                yield [1, "\n".join([*lines, "", *frame.summary()])]
                return
            yield frame

    async def robustness(
        self, samples: Any, spread: Any, upload: dict[str, str] | None, *values: Any
    ) -> AsyncIterator[list[Any]]:
        """Run a Monte Carlo study of the design over perturbed coefficients (at most
        :data:`MAX_ROBUSTNESS_SAMPLES` variants), streaming its progress.

        Yields [progress in 0..1, text]. A rule without a phase-margin specification is
        studied as ``auvdepth robustness --rule`` does; free gains, or a phase margin, are
        studied as given gains, and so is a cascade (as ``auvdepth robustness --structure
        cascade`` studies its design).
        """
        state, _ = self.state(values)
        done = [0, 1]
        try:
            n = _count(samples)
            spread_fraction = float(spread) / 100.0
            vehicle = self.vehicle(state, upload) or load_vehicle(state.vehicle)
            ev = self.evaluation(state, upload)
        except (AuvdepthError, TypeError, ValueError) as exc:
            yield [0, str(exc)]
            return
        by_rule = (
            state.structure == "single"
            and state.mode == "rule"
            and "phase_margin" not in rule_specification(state)
        )
        design: dict[str, Any] = (
            {"rule": state.rule, "gain_margin": rule_specification(state).get("gain_margin")}
            if by_rule
            else {"rule": None, "gains": ev.design.gains}
        )

        def progress(finished: int, total: int) -> None:
            done[:] = [finished, total]

        job = functools.partial(
            robustness_study,
            vehicle,
            samples=n,
            spread=spread_fraction,
            convention=state.convention,
            chunk_size=max(100, math.ceil(n / 20)),
            progress=progress,
            **design,
        )

        def running() -> list[Any]:
            return [done[0] / done[1], f"{done[0]} of {done[1]} variants simulated"]

        async for frame in _stream(job, running):
            if isinstance(frame, BaseException):
                yield [0, f"error: {frame}"]
                return
            if not isinstance(frame, list):
                yield [1, format_robustness(frame)]
                return
            yield frame

    # -------------------------------------------------------------------------- page
    def layout(self) -> html.Div:
        """The page."""
        vehicle_options = [{"label": p, "value": p} for p in self.presets]
        if self.start not in self.presets:
            vehicle_options.append({"label": f"{self.start} (file)", "value": self.start})
        vehicle_options.append({"label": "uploaded TOML file", "value": UPLOAD})
        d = self.default
        side = {"width": "330px", "flex": "0 0 330px", "paddingRight": "16px"}
        return html.Div(
            [
                dcc.Location(id="url", refresh=False),
                dcc.Store(id="upload-store", storage_type="memory"),
                dcc.Download(id="download"),
                html.H2("auvdepth: depth-autopilot tuner", style={"margin": "4px 0"}),
                html.P(
                    "PD depth autopilot of an AUV tuned on the IPDT fit K e^(-ds)/s (Kadam & "
                    "Tiwari, eqs. (18)-(21)), or a cascade of a depth loop over an inner pitch "
                    "loop by successive loop closure (Prestero 2001, sec. 9; Fossen 2021, sec. "
                    "16.3); margins with the exact delay, no Padé approximation. The address "
                    "bar holds the design: copy it to share it.",
                    style={"margin": "0 0 8px 0"},
                ),
                html.Div(id="url-messages", style={"color": "#856404"}),
                html.Div(
                    [
                        html.Div(self._controls(vehicle_options, d), style=side),
                        html.Div(self._views(), style={"flex": "1 1 auto", "minWidth": "0"}),
                    ],
                    style={"display": "flex"},
                ),
            ],
            style={"fontFamily": "sans-serif", "fontSize": "14px", "margin": "8px 16px"},
        )

    def _controls(self, vehicle_options: list[dict[str, str]], d: DesignState) -> list[Any]:
        rules = [{"label": f"{n}", "value": n} for n in rule_names()]
        return [
            _label("vehicle"),
            dcc.Dropdown(id="vehicle", options=vehicle_options, value=d.vehicle, clearable=False),
            dcc.Upload(
                id="upload",
                children=html.Button("upload a vehicle TOML file"),
                accept=".toml",
                multiple=False,
            ),
            html.Div(id="upload-message", style={"fontSize": "12px"}),
            _label("convention"),
            dcc.Dropdown(
                id="convention",
                options=[{"label": "the vehicle's own", "value": ""}]
                + [{"label": k, "value": k} for k in CONVENTIONS],
                value="",
                clearable=False,
            ),
            _label("plant of the step response"),
            dcc.RadioItems(id="plant", options=_PLANT_OPTIONS, value=d.plant),
            _label("structure"),
            dcc.RadioItems(
                id="structure",
                options=[{"label": f" {text}", "value": k} for k, text in STRUCTURES.items()],
                value=d.structure,
            ),
            html.Div(id="structure-note", style={"fontSize": "12px", "color": "#856404"}),
            _label("controller (a cascade: its outer loop)"),
            dcc.RadioItems(id="mode", options=_MODE_OPTIONS, value=d.mode, inline=True),
            dcc.Dropdown(id="rule", options=rules, value=d.rule, clearable=False),
            _label("gain margin Am [-] (also the paper's rule beside it)"),
            dcc.Slider(
                id="gain-margin", min=1.0, max=5.0, step=0.05, value=d.gain_margin, marks=None
            ),
            dcc.Checklist(
                id="am-chosen",
                options=[_AM_CHOSEN],
                value=["on"] if d.outer_gain_margin == "chosen" else [],
            ),
            dcc.Checklist(
                id="pm-on",
                options=[{"label": " specify the phase margin [deg]", "value": "on"}],
                value=[],
            ),
            dcc.Slider(
                id="phase-margin", min=10.0, max=89.0, step=1.0, value=_PM_SHOWN, marks=None
            ),
            _label("cascade: the inner pitch loop's rule"),
            dcc.RadioItems(id="inner-rule", options=_INNER_OPTIONS, value=d.inner_rule),
            _label("inner phase margin [deg] (exact-margin)"),
            dcc.Slider(
                id="inner-phase-margin",
                min=10.0,
                max=89.0,
                step=1.0,
                value=d.inner_phase_margin_deg,
                marks=None,
            ),
            _label("damping [-] (pole-placement), pitch-command limit [deg]"),
            html.Div(
                [
                    _number_input("damping", d.damping, 0.05),
                    _number_input("pitch-limit", d.pitch_limit_deg, 1),
                ],
                style={"display": "flex", "gap": "4px"},
            ),
            _label("free gains kp [rad/m], ki [rad/(m s)], kd [rad s/m]"),
            html.Div(
                [
                    _number_input("kp", d.kp, 0.0001),
                    _number_input("ki", d.ki, 0.0001),
                    _number_input("kd", d.kd, 0.0001),
                ],
                style={"display": "flex", "gap": "4px"},
            ),
            _label("depth step [m], duration [s]"),
            html.Div(
                [
                    _number_input("step", d.step, 0.1),
                    _number_input("t-end", d.t_end, 1),
                ],
                style={"display": "flex", "gap": "4px"},
            ),
            html.Hr(),
            html.Button("run the nonlinear verification", id="verify-run"),
            html.Progress(id="verify-progress", value="0", max="1", style={"width": "100%"}),
            html.Pre(id="verify-log", style=_MONO),
            html.Hr(),
            _label("robustness study: variants (at most 10^4), spread [%]"),
            html.Div(
                [
                    dcc.Input(
                        id="robust-samples",
                        type="number",
                        value=1000,
                        min=1,
                        max=MAX_ROBUSTNESS_SAMPLES,
                        step=1,
                        style={"width": "110px"},
                    ),
                    dcc.Input(
                        id="robust-spread",
                        type="number",
                        value=20,
                        min=0,
                        max=99,
                        step=1,
                        style={"width": "110px"},
                    ),
                ],
                style={"display": "flex", "gap": "4px"},
            ),
            html.Button("run the robustness study", id="robust-run"),
            html.Progress(id="robust-progress", value="0", max="1", style={"width": "100%"}),
            html.Pre(id="robust-log", style=_MONO),
        ]

    def _views(self) -> list[Any]:
        return [
            html.Div(id="status", style={"fontSize": "13px", "color": "#333"}),
            html.Div(id="error", style={"color": "#721c24", "fontWeight": "bold"}),
            html.Div(
                [
                    html.Div(
                        [html.H4("Margins (exact delay)"), html.Div(id="margins")],
                        style={"flex": "0 0 auto", "marginRight": "24px"},
                    ),
                    html.Div(
                        [html.H4("Warnings"), html.Div(id="warnings")],
                        style={"flex": "1 1 auto"},
                    ),
                ],
                style={"display": "flex"},
            ),
            html.Div(
                [
                    html.Div(_graph("step-figure"), style={"flex": "1 1 50%"}),
                    html.Div(_graph("bode-figure"), style={"flex": "1 1 50%"}),
                ],
                style={"display": "flex", "flexWrap": "wrap"},
            ),
            html.Div(
                [
                    html.Div(_graph("nyquist-figure"), style={"flex": "1 1 40%"}),
                    html.Div(
                        [
                            html.H4(
                                "Beside the design: the paper's rule (single loop) or the "
                                "other inner-loop rule (cascade)"
                            ),
                            html.Div(id="comparison"),
                        ],
                        style={"flex": "1 1 60%"},
                    ),
                ],
                style={"display": "flex", "flexWrap": "wrap"},
            ),
            html.H4("Export"),
            html.Button("download the design (JSON)", id="export-json"),
            html.P("The same numbers from the command line:"),
            html.Div(id="commands"),
        ]

    # --------------------------------------------------------------------------- app
    def app(self) -> Dash:
        """The Dash application (scripts and styles served from the installed packages)."""
        app = Dash(
            __name__,
            title="auvdepth tuner",
            update_title=None,
            serve_locally=True,
            shared_storage=dash.LocalSharedStorage(namespace=f"auvdepth-app-{os.getpid()}"),
        )
        app.layout = self.layout()
        controls = [Input(i, p) for i, p in CONTROLS]
        states = [State(i, p) for i, p in CONTROLS]

        @app.callback(
            [Output(i, p) for i, p in CONTROLS],
            Output("url", "search"),
            Output("url-messages", "children"),
            Input("url", "search"),
            *controls,
            State("upload-store", "data"),
        )
        def sync_url(search: str | None, *values: Any) -> list[Any]:
            *control_values, upload = values
            return self.sync_url(dash.ctx.triggered_id, search, *control_values, upload=upload)

        app.callback(
            Output("status", "children"),
            Output("margins", "children"),
            Output("warnings", "children"),
            Output("step-figure", "figure"),
            Output("bode-figure", "figure"),
            Output("nyquist-figure", "figure"),
            Output("comparison", "children"),
            Output("commands", "children"),
            Output("structure-note", "children"),
            Output("error", "children"),
            Input("upload-store", "data"),
            *controls,
        )(self.update_views)
        app.callback(
            Output("rule", "disabled"),
            Output("pm-on", "options"),
            Output("phase-margin", "disabled"),
            Output("kp", "disabled"),
            Output("ki", "disabled"),
            Output("kd", "disabled"),
            Output("gain-margin", "disabled"),
            Output("am-chosen", "options"),
            Output("plant", "options"),
            Output("mode", "options"),
            Output("inner-rule", "options"),
            Output("inner-phase-margin", "disabled"),
            Output("damping", "disabled"),
            Output("pitch-limit", "disabled"),
            Input("mode", "value"),
            Input("rule", "value"),
            Input("pm-on", "value"),
            Input("structure", "value"),
            Input("inner-rule", "value"),
            Input("am-chosen", "value"),
        )(self._enable)
        app.callback(
            Output("upload-store", "data"),
            Output("vehicle", "value", allow_duplicate=True),
            Output("upload-message", "children"),
            Input("upload", "contents"),
            State("upload", "filename"),
            prevent_initial_call=True,
        )(self.upload)
        app.callback(
            Output("download", "data"),
            Input("export-json", "n_clicks"),
            State("upload-store", "data"),
            *states,
            prevent_initial_call=True,
        )(lambda _, upload, *values: self.export_json(upload, *values))

        @app.callback(
            Output("verify-progress", "value"),
            Output("verify-log", "children"),
            Input("verify-run", "n_clicks"),
            State("upload-store", "data"),
            *states,
            prevent_initial_call=True,
        )
        async def verify(_: int, upload: Any, *values: Any) -> AsyncIterator[list[Any]]:
            async for frame in self.verify(upload, *values):
                yield frame

        @app.callback(
            Output("robust-progress", "value"),
            Output("robust-log", "children"),
            Input("robust-run", "n_clicks"),
            State("robust-samples", "value"),
            State("robust-spread", "value"),
            State("upload-store", "data"),
            *states,
            prevent_initial_call=True,
        )
        async def robustness(
            _: int, samples: Any, spread: Any, upload: Any, *values: Any
        ) -> AsyncIterator[list[Any]]:
            async for frame in self.robustness(samples, spread, upload, *values):
                yield frame

        return app

    def _enable(self, *values: Any) -> list[Any]:
        off = self.enable_controls(*values)
        pm_option = {"label": " specify the phase margin [deg]", "value": "on"}
        return [
            off[0],
            [{**pm_option, "disabled": off[1]}],
            *off[2:7],
            [{**_AM_CHOSEN, "disabled": off[7]}],
            [{**o, "disabled": off[8] and o["value"] == "ipdt"} for o in _PLANT_OPTIONS],
            [{**o, "disabled": off[9] and o["value"] == "gains"} for o in _MODE_OPTIONS],
            [{**o, "disabled": off[10]} for o in _INNER_OPTIONS],
            *off[11:],
        ]

    def warm_up(self) -> None:
        """Evaluate the starting design once (this compiles or loads the simulation loop), so
        that the first slider move is as fast as the others."""
        try:
            self.evaluation(self.default, None)
            self.evaluation(replace(self.default, plant="nonlinear"), None)
        except AuvdepthError:
            pass  # the page says why


def _for_structure(state: DesignState) -> DesignState:
    """``state`` with a plant and a controller its structure takes: the cascade feeds back
    the pitch, which the IPDT plant lacks, and takes its gains from its rules here."""
    if state.structure != "cascade":
        return state
    return replace(state, plant="linear" if state.plant == "ipdt" else state.plant, mode="rule")


def _status(ev: Evaluation) -> str:
    """The status line: the vehicle, the model and the gains."""
    where = f"{ev.models.vehicle.name}, {ev.models.convention} convention"
    d = ev.design
    if isinstance(d, Cascade):
        g, k = d.gains, d.design.outer_model
        return (
            f"{where}: cascade, outer plant (inner loop closed) IPDT K = "
            f"{fmt(d.design.outer_sign * k.gain)} m/(s rad), d = {fmt(k.dead_time)} s; outer "
            f"kp = {fmt(g.outer.kp)}, ki = {fmt(g.outer.ki)}, kd = {fmt(g.outer.kd)}; inner "
            f"kp = {fmt(g.inner.kp)}, ki = {fmt(g.inner.ki)}, kd = {fmt(g.inner.kd)} (on q)"
        )
    fit = ev.models.fit
    assert fit is not None  # (a single loop has one)
    return (
        f"{where}: IPDT fit K = {fmt(fit.gain)} m/(s rad), d = {fmt(fit.dead_time)} s (ramp "
        f"asymptote); gains kp = {fmt(d.gains.kp)}, ki = {fmt(d.gains.ki)}, "
        f"kd = {fmt(d.gains.kd)}"
    )


def _count(samples: Any) -> int:
    try:
        n = float(samples)
    except (TypeError, ValueError):
        raise InputError(f"the number of variants must be a number, got {samples!r}") from None
    if not (1 <= n <= MAX_ROBUSTNESS_SAMPLES and n == int(n)):
        raise InputError(
            f"the number of variants must be an integer in 1 .. {MAX_ROBUSTNESS_SAMPLES} "
            f"here, got {samples!r} (auvdepth robustness runs more)"
        )
    return int(n)


async def _stream(job: Callable[[], Any], running: Callable[[], list[Any]]) -> AsyncIterator[Any]:
    """Run ``job`` in a worker thread; yield ``running()`` every 0.3 s while it lasts, then
    its result (or the AuvdepthError it raised)."""
    loop = asyncio.get_running_loop()
    future = loop.run_in_executor(None, job)
    while not future.done():
        await asyncio.wait([future], timeout=0.3)
        if not future.done():
            yield running()
    try:
        yield future.result()
    except AuvdepthError as exc:
        yield exc


def _number_input(name: str, value: float, step: float) -> dcc.Input:
    return dcc.Input(
        id=name, type="number", value=value, step=step, debounce=True, style={"width": "110px"}
    )


def _graph(name: str) -> dcc.Graph:
    return dcc.Graph(id=name, config={"displaylogo": False})


def _label(text: str) -> html.Div:
    return html.Div(text, style={"fontWeight": "bold", "margin": "10px 0 2px 0"})


def _message_list(messages: Sequence[str], none: str = "none") -> Any:
    return html.Ul([html.Li(m) for m in messages]) if messages else none


def _margins_table(ev: Evaluation) -> html.Table:
    """The margins, a cell ``margin-{column}-{row}`` each (columns of
    :func:`~auvdepth.app.views.margin_columns`)."""
    columns = margin_columns(ev)
    head = html.Tr([html.Th(h, style=_CELL) for h in ("quantity", *(h for _, h in columns))])
    body = []
    for (label, cells), field in zip(
        margin_rows(ev),
        ("gain-margin", "phase-margin", "delay-margin", "ms", "stable"),
        strict=True,
    ):
        tds = [
            html.Td(
                text, id=f"margin-{where}-{field}", style={**_CELL, **(_FLAG if flagged else {})}
            )
            for (text, flagged), (where, _) in zip(cells, columns, strict=True)
        ]
        body.append(html.Tr([html.Td(label, style=_CELL), *tds]))
    return html.Table([html.Thead(head), html.Tbody(body)], id="margins-table", style=_TABLE)


_TABLE = {"borderCollapse": "collapse", "fontSize": "13px"}
_CELL = {"padding": "1px 10px", "borderBottom": "1px solid #ddd", "textAlign": "left"}


def _comparison_table(ev: Evaluation) -> html.Table:
    headers, rows = comparison_rows(ev)
    return html.Table(
        [
            html.Thead(html.Tr([html.Th(h, style=_CELL) for h in headers])),
            html.Tbody([html.Tr([html.Td(c, style=_CELL) for c in row]) for row in rows]),
        ],
        id="comparison-table",
        style=_TABLE,
    )


def _commands(commands: dict[str, str]) -> html.Pre:
    labels = {
        "design": "design and margins",
        "step_response": "step response",
        "verification": "nonlinear verification",
        "robustness": "robustness study",
    }
    text = "\n".join(f"# {labels[k]}\n{c}" for k, c in commands.items())
    return html.Pre(text, id="commands-text", style=_MONO)


def serve(
    vehicle: str = "kadam-tiwari",
    port: int = 8050,
    ready: Callable[[str], None] | None = None,
) -> None:
    """Serve the tuner on http://127.0.0.1:PORT/ until interrupted.

    Parameters
    ----------
    vehicle : str
        The starting vehicle: preset name or vehicle TOML path.
    port : int
        TCP port on 127.0.0.1.
    ready : callable, optional
        Called with the page's address once the server listens.

    Raises
    ------
    VehicleFileError
        Unknown preset or malformed vehicle file.
    InputError
        The port cannot be bound (in use, or not permitted).
    """
    tuner = Tuner(vehicle)
    logging.getLogger("werkzeug").setLevel(logging.ERROR)  # no line per request
    try:  # bound here: werkzeug would exit the process on a port in use
        listening = socket.create_server(("127.0.0.1", port))
    except OSError as exc:
        raise InputError(
            f"cannot serve on 127.0.0.1:{port}: {exc.strerror or exc}; give another --port"
        ) from None
    with listening:
        server = make_server(
            "127.0.0.1", port, tuner.app().server, threaded=True, fd=listening.fileno()
        )
    try:
        tuner.warm_up()
        if ready is not None:
            ready(f"http://127.0.0.1:{server.port}/")
        server.serve_forever()
    finally:
        server.server_close()
