"""The output of a verification: figures, ``verification.json``, CSV series and HTML.

:func:`write_verification` writes a :class:`auvdepth.studies.verify.VerificationResult` into an
output folder, atomically, with the building blocks of :mod:`auvdepth.report.html`;
:func:`figure_verification` draws one step's linear and nonlinear runs;
:func:`paper_designs_html` is the table of a
:class:`auvdepth.studies.verify.PaperDesignVerification` in the reproduce report.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from auvdepth.analysis.frequency import Margins
from auvdepth.design.tuning import RULES
from auvdepth.report.html import (
    atomic_output_dir,
    bullet_list,
    figure_section,
    html_table,
    margin_cells,
    paragraphs,
    render_html,
    write_json,
)
from auvdepth.simulation.metrics import NonlinearMetrics
from auvdepth.simulation.results import write_rows
from auvdepth.studies.verify import format_pair, pitch_angle, settling_text

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from auvdepth.studies.verify import (
        PaperDesignVerification,
        Progress,
        StepVerification,
        VerificationResult,
    )

__all__ = ["figure_verification", "paper_designs_html", "write_verification"]


def figure_verification(step: StepVerification, title: str = "") -> Figure:
    """Depth, stern-plane angle and pitch of the linear and the nonlinear run of one step.

    Parameters
    ----------
    step : StepVerification
    title : str
        Figure title (default: the step and speed).

    Returns
    -------
    matplotlib.figure.Figure
        Three panels sharing the time axis [s]: depth [m] (down; command dotted, the
        unlimited linear run dashed), stern plane [deg] with the travel limits, pitch [deg].
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 8.2))
    fig.subplots_adjust(left=0.11, right=0.975, top=0.95, bottom=0.06, hspace=0.12)
    ax_z, ax_d, ax_p = fig.subplots(3, 1, sharex=True)
    lin, nl, un = step.linear, step.nonlinear, step.linear_unlimited
    style = {"linewidth": 1.6}
    ax_z.plot(lin.time, lin.reference, color="0.5", linestyle=":", linewidth=1.2, label="command")
    ax_z.plot(
        un.time,
        un.depth,
        color="0.6",
        linestyle="--",
        linewidth=1.0,
        label="linear, no travel/rate limit",
    )
    ax_z.plot(lin.time, lin.depth, label="linear model", **style)
    ax_z.plot(nl.time, nl.depth, label="nonlinear model", **style)
    ax_d.plot(lin.time, np.degrees(lin.stern_plane), label="linear model", **style)
    ax_d.plot(nl.time, np.degrees(nl.stern_plane), label="nonlinear model", **style)
    if step.saturation is not None:
        for sign in (1.0, -1.0):
            ax_d.axhline(
                sign * math.degrees(step.saturation), color="0.4", linewidth=0.8, linestyle="--"
            )
    ax_p.plot(lin.time, np.degrees(pitch_angle(lin)), label="linear model", **style)
    ax_p.plot(nl.time, np.degrees(nl.pitch), label="nonlinear model", **style)
    for ax in (ax_z, ax_d, ax_p):
        ax.grid(True, alpha=0.35)
    ax_z.invert_yaxis()
    ax_z.set_ylabel("depth z [m] (down)")
    ax_d.set_ylabel("stern plane [deg]")
    ax_p.set_ylabel("pitch θ [deg]")
    ax_p.set_xlabel("time [s]")
    ax_z.legend(fontsize="small")
    ax_z.set_title(title or f"{step.step:g} m depth step at u0 = {step.speed:g} m/s")
    return fig


def _stem(step: StepVerification, off_design: bool) -> str:
    stem = f"step_{step.step:g}m"
    return f"{stem}_at_{step.speed:g}mps" if off_design else stem


def write_verification(
    result: VerificationResult,
    out: str | Path,
    force: bool = False,
    progress: Progress | None = None,
) -> Path:
    """Write ``verification.json``, ``figures/*.png|svg``, ``series/*.csv`` and
    ``verification.html`` for a verification, atomically.

    Parameters
    ----------
    result : VerificationResult
    out : str or Path
        Output folder; refused if it exists unless ``force``.
    force : bool
        Replace an existing folder.
    progress : callable, optional
        Called with one line per stage.

    Returns
    -------
    Path
        The output folder.

    Raises
    ------
    OutputError
        ``out`` exists (without ``force``), is a file, or cannot be written. On any error
        nothing is left behind (:func:`auvdepth.report.html.atomic_output_dir`).
    """
    from auvdepth import __version__
    from auvdepth.report.figures import save_figure

    say = progress or (lambda _msg: None)
    with atomic_output_dir(out, force) as tmp:
        figdir, csvdir = tmp / "figures", tmp / "series"
        figdir.mkdir()
        csvdir.mkdir()
        figures: dict[str, tuple[Path, str]] = {}
        runs = [(s, False) for s in result.steps]
        runs += [(s, True) for c in result.off_design for s in c.steps]
        for sv, off in runs:
            stem = _stem(sv, off)
            say(f"figures: {stem}")
            title = (
                f"{result.vehicle.name} ({result.convention}), rule {result.rule!r}: "
                f"{sv.step:g} m step at u0 = {sv.speed:g} m/s"
            )
            paths = save_figure(figure_verification(sv, title), figdir / stem)
            figures[stem] = (paths[0], sv.verdict)
            _write_series(csvdir / f"{stem}.csv", sv)
        say("results: verification.json")
        data = result.to_dict()
        data["auvdepth_version"] = __version__
        data["figures"] = sorted(p.name for p in figdir.iterdir())
        write_json(tmp / "verification.json", data)
        say("report: verification.html")
        (tmp / "verification.html").write_text(
            _html(result, figures, __version__), encoding="utf-8"
        )
    return Path(out)


def _write_series(path: Path, sv: StepVerification) -> None:
    cols = sv.series()
    n = min(len(v) for v in cols.values())
    rows = np.column_stack([np.asarray(v[:n], dtype=np.float64) for v in cols.values()])
    with path.open("w", encoding="utf-8") as fh:  # text mode, as the file was written before
        write_rows(fh, list(cols), rows)


def _margin_row(label: str, m: Margins) -> list[Any]:
    return [label, *margin_cells(m)]


def _metrics_rows(steps: Sequence[StepVerification]) -> tuple[list[list[Any]], list[str]]:
    rows, classes = [], []
    for s in steps:
        runs: tuple[tuple[str, Any, NonlinearMetrics, float | None], ...] = (
            ("linear", s.linear, s.linear_metrics, None),
            ("nonlinear", s.nonlinear, s.nonlinear_metrics, s.depth_deviation),
            (
                "linear, no limits",
                s.linear_unlimited,
                s.linear_unlimited_metrics,
                s.unlimited_deviation,
            ),
        )
        for label, run, m, dev in runs:
            rows.append(
                [
                    s.step,
                    s.speed,
                    label,
                    m.settling_time,
                    m.overshoot_percent,
                    m.rise_time,
                    math.degrees(m.peak_pitch),
                    math.degrees(m.peak_stern_plane),
                    m.time_in_saturation,
                    m.steady_state_error,
                    "yes" if run.diverged else "no",
                    "-" if dev is None else f"{100 * dev:.3g} %",
                ]
            )
            verdict = "good" if s.passes else "bad"
            classes.append(verdict if label == "nonlinear" else "")
    return rows, classes


def _html(
    result: VerificationResult, figures: Mapping[str, tuple[Path, str]], version: str
) -> str:
    g, fit = result.gains, result.fit
    sections: list[tuple[str, str]] = [
        ("Verdict", bullet_list(result.summary(), "findings")),
        (
            "Design",
            html_table(
                [
                    "IPDT fit",
                    "K [m/(s rad)]",
                    "d [s]",
                    "fit rmse [m/rad]",
                    "kp [rad/m]",
                    "ki [rad/(m s)]",
                    "kd [rad s/m]",
                ],
                [[fit.method, fit.gain, fit.dead_time, fit.fit_rmse, g.kp, g.ki, g.kd]],
            )
            + html_table(
                ["margins on", "GM", "PM [deg]", "delay margin [s]", "Ms", "stable"],
                [
                    _margin_row("IPDT model (as tuned)", result.margins["ipdt"]),
                    _margin_row("full linear model", result.margins["linear_model"]),
                    _margin_row(
                        f"full linear model + actuator lag {result.actuator_time_constant:g} s",
                        result.margins["linear_model_with_actuator"],
                    ),
                ],
            ),
        ),
    ]
    headers = [
        "step [m]",
        "u0 [m/s]",
        "run",
        "settling [s]",
        "overshoot [%]",
        "rise [s]",
        "peak pitch [deg]",
        "peak stern plane [deg]",
        "time in saturation [s]",
        "steady-state error [m]",
        "diverged",
        "max |Δz| / step",
    ]
    rows, classes = _metrics_rows(result.steps)
    limit = "none" if result.saturation is None else f"{math.degrees(result.saturation):g} deg"
    sections.append(
        (
            "Linear vs nonlinear",
            paragraphs(
                "Both runs use the same sampled controller and actuator (travel limit "
                f"{limit}, lag {result.actuator_time_constant:g} s); max |Δz| / step is the "
                "largest depth difference to the nonlinear run, relative to the step, "
                f"against the agreement tolerance {100 * result.tolerance:g} % ("
                + ("required" if result.require_agreement else "reported, not required")
                + "). A nonlinear row is marked good when the step passes: settled to 2 % "
                "and no sustained limit cycle at the travel limit. Time in saturation counts "
                "the samples whose command reaches the travel limit."
            )
            + html_table(headers, rows, classes, digits=4),
        )
    )
    sections.append(
        (
            "Figures",
            figure_section(figures),
        )
    )
    if result.off_design:
        off_rows = [
            [
                c.speed,
                "yes" if c.open_loop_stable else "NO",
                c.margins.gain_margin,
                c.margins.phase_margin_deg,
                "yes" if c.margins.stable else "NO",
                "yes" if c.verified else "NO",
            ]
            for c in result.off_design
        ]
        orows, oclasses = _metrics_rows([s for c in result.off_design for s in c.steps])
        sections.append(
            (
                "Off-design speeds",
                html_table(
                    ["u0 [m/s]", "open-loop stable", "GM", "PM [deg]", "loop stable", "verified"],
                    off_rows,
                )
                + html_table(headers, orows, oclasses, digits=4),
            )
        )
    messages = [m for s in result.steps for m in s.messages]
    sections.append(("Notes", bullet_list([*result.notes, *messages])))
    v = result.vehicle
    subtitle = html.escape(
        f"{v.title} — convention {result.convention!r}, u0 = {result.speed:g} m/s, rule "
        f"{result.rule!r} ({RULES[result.rule].citation})"
    )
    return render_html(
        f"Depth autopilot verification: {v.name}",
        subtitle,
        sections,
        footer=html.escape(f"auvdepth {version}; Kadam & Tiwari's pipeline, verified."),
    )


# ----------------------------------------------------------------------- Table II designs


def paper_designs_html(paper: PaperDesignVerification) -> str:
    """An HTML table of ``paper.rows()``, one row per (vehicle, Am, step), for the
    reproduce report.

    Parameters
    ----------
    paper : PaperDesignVerification
        The result of :func:`auvdepth.studies.verify.verify_paper_designs`.

    Returns
    -------
    str
        A ``<table>`` element: gains, margins on the full linear model with the actuator lag,
        the linear / nonlinear metrics, the agreement with the linear model and the verdict
        of each row.
    """
    headers = [
        "vehicle (convention)",
        "Am",
        "kp",
        "kd",
        "GM full",
        "PM full [deg]",
        "step [m]",
        "settling lin / nl",
        "overshoot lin / nl [%]",
        "peak pitch lin / nl [deg]",
        "time in sat. lin / nl [s]",
        "max |z_nl - z_lin| / step",
        "linear model",
        "verdict",
    ]
    rows, classes = [], []
    for r in paper.rows():
        rows.append(
            [
                f"{r['vehicle']} ({r['convention']})",
                r["gain_margin_requested"],
                r["kp"],
                r["kd"],
                r["gain_margin_linear_model"],
                r["phase_margin_deg_linear_model"],
                r["step"],
                " / ".join(
                    settling_text(r[f"settling_time_{k}"], r["t_end"])
                    for k in ("linear", "nonlinear")
                ),
                format_pair(r["overshoot_percent_linear"], r["overshoot_percent_nonlinear"]),
                format_pair(r["peak_pitch_deg_linear"], r["peak_pitch_deg_nonlinear"]),
                format_pair(r["time_in_saturation_linear"], r["time_in_saturation_nonlinear"]),
                r["depth_deviation"],
                "agrees" if r["agrees"] else "differs",
                "passes" if r["passes"] and r["stable_linear_model"] else "fails",
            ]
        )
        good = r["passes"] and r["stable_linear_model"]
        classes.append("good" if good else "bad")
    return html_table(headers, rows, classes, digits=4)
