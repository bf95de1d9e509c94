"""The reproduction of Kadam & Tiwari as files: results.json, Figs. 2-9 and report.html.

:func:`write_reproduction` turns a :class:`auvdepth.studies.paper.PaperStudy` into an output
folder,
atomically, with the HTML building blocks of :mod:`auvdepth.report.html`.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from auvdepth.report.html import (
    Printed,
    ProgressCallback,
    atomic_output_dir,
    bullet_list,
    figure_section,
    html_table,
    margin_cells,
    paragraphs,
    render_html,
    write_json,
)

__all__ = ["study_plants", "write_reproduction"]


def write_reproduction(
    study: Any,
    out: str | Path,
    force: bool = False,
    progress: ProgressCallback | None = None,
) -> Path:
    """Write ``results.json``, ``figures/`` (PNG + SVG) and ``report.html`` for a study.

    Parameters
    ----------
    study : PaperStudy
        The result of :func:`auvdepth.studies.paper.run_paper_study`.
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
    """
    from auvdepth import __version__
    from auvdepth.analysis.frequency import loop_frequency_response
    from auvdepth.report.figures import (
        figure_bode,
        figure_identification,
        figure_states,
        figure_step,
        save_figure,
    )

    say = progress or (lambda _msg: None)
    with atomic_output_dir(out, force) as tmp:
        figdir = tmp / "figures"
        figdir.mkdir()
        say("figures: Figs. 2-9 as PNG and SVG")
        figures: dict[str, tuple[Path, str]] = {}

        def keep(name: str, fig: Any, caption: str) -> None:
            paths = save_figure(fig, figdir / name)
            figures[name] = (paths[0], caption)

        fits = list(study.fits.values())
        keep(
            "fig2_ipdt_approximation",
            figure_identification(study.fit_time, study.fit_true_response, fits),
            "Fig. 2 — the open-loop unit-step depth response of the linear model (black) and "
            "its IPDT approximations. The paper's K = 1.47, d = 0.5 s over-predicts the depth.",
        )
        mid = study.table_ii[1]
        for plant, what in (
            ("paper_ipdt", "the paper's IPDT model"),
            ("linear_model", "the full 4-state linear model"),
        ):
            keep(
                f"fig3_step_{plant}",
                figure_step(
                    {mid.label: mid.step[plant]},
                    f"Unit depth step, paper rule Am = 2, on {what} (Fig. 3)",
                ),
                f"Fig. 3 — unit depth step and stern-plane angle, paper rule Am = 2, on {what}.",
            )
            keep(
                f"fig4_gain_margins_{plant}",
                figure_step(
                    {c.label: c.step[plant] for c in study.table_ii},
                    f"Effect of the gain-margin specification on {what} (Fig. 4)",
                ),
                f"Fig. 4 — Table II designs (Am = 1, 2, 3) on {what}.",
            )
        omega = np.logspace(-2, 1.5, 1500)
        for plant_key, what in (
            ("paper_ipdt", "the paper's IPDT model"),
            ("linear_model", "the full linear model"),
        ):
            target = study_plants(study)[plant_key]
            curves = {
                c.label: (omega, loop_frequency_response(c.gains, target, omega))
                for c in study.table_ii
            }
            margins = {c.label: c.margins[plant_key] for c in study.table_ii}
            keep(
                f"fig5_bode_{plant_key}",
                figure_bode(
                    curves,
                    margins,
                    f"Loop L(jω) = C(jω) P(jω) with exact delay, on {what} (Fig. 5)",
                ),
                f"Fig. 5 — Bode plots of the Table II loops on {what}; markers show the gain "
                "margin at the phase crossover and the phase margin at the gain crossover.",
            )
        runs = study.command_runs
        keep(
            "fig6_depth_commands",
            figure_step(runs, "Response to a sequence of depth commands (Fig. 6)"),
            "Fig. 6 — depth-command sequence and stern-plane angle.",
        )
        keep(
            "fig7_heave_pitch",
            figure_states(
                {k: v for k, v in runs.items() if v.pitch is not None},
                "Heave velocity, pitch and pitch rate (Fig. 7)",
            ),
            "Fig. 7 — heave velocity, pitch and pitch rate of the full model during the "
            "depth-command sequence (the IPDT model has no such states).",
        )
        rec = study.recommended
        keep(
            "fig8_recommended_vs_paper",
            figure_step(
                {
                    f"{mid.label} (paper IPDT design)": mid.step["linear_model"],
                    f"{rec.label}": rec.step["linear_model"],
                },
                "Paper's Am = 2 design vs a design that meets Am = 2, on the full model",
            ),
            "Fig. 8 — the paper's Am = 2 design beside the gain-margin rule's design, both on "
            "the full linear model.",
        )
        lr = study.load_rejection
        if lr is not None:
            load_deg = np.degrees(lr.load.magnitude)
            for plant_key, what in (
                ("ipdt", "the paper's IPDT model"),
                ("full", "the full linear model"),
            ):
                runs = {
                    f"{row.controller}": res
                    for row, res in zip(lr.rows, lr.results, strict=True)
                    if row.plant == plant_key
                }
                keep(
                    f"fig9_load_rejection_{plant_key}",
                    figure_step(runs, f"Buoyancy offset ({load_deg:.3g} deg load) on {what}"),
                    f"Fig. 9 — depth held at 0 under a {load_deg:.3g} deg input-referred load "
                    f"from {lr.load.start_time:g} s, on {what}: PD keeps an offset, the "
                    "disturbance observer and the PID remove it.",
                )

        say("results: results.json")
        data = study.to_dict()
        data["auvdepth_version"] = __version__
        data["figures"] = sorted(p.name for p in figdir.iterdir())
        write_json(tmp / "results.json", data)

        say("report: report.html")
        (tmp / "report.html").write_text(
            _report_html(study, figures, __version__), encoding="utf-8"
        )
    return Path(out)


def study_plants(study: Any) -> dict[str, Any]:
    """The plant models a study's designs are checked on."""
    from auvdepth.models.ipdt import PAPER_IPDT

    return {
        "paper_ipdt": PAPER_IPDT,
        "fitted_ipdt": study.fitted.model,
        "linear_model": study.transfer_function,
    }


def _load_rejection_section(lr: Any) -> tuple[str, str]:
    rows = []
    classes = []
    for r in lr.rows:
        rows.append(
            [
                r.controller,
                r.plant,
                r.steady_state_error,
                r.predicted_steady_state_error,
                r.iae,
                r.recovery_time,
                r.peak_error,
                r.margins.gain_margin,
                r.margins.phase_margin_deg,
                r.margins.delay_margin,
                r.margins.max_sensitivity,
                r.equivalent_integral_gain,
            ]
        )
        classes.append("bad" if r.permanent_saturation or not r.margins.stable else "")
    obs = lr.observer
    text = paragraphs(
        f"A {np.degrees(lr.load.magnitude):.3g} deg equivalent stern-plane load (a buoyancy "
        f"trim) from {lr.load.start_time:g} s. PD on an integrating plant keeps the offset "
        "d_u/Kp; the disturbance observer d_hat = Q(s)[(s/K) y - e^(-ds) u] with "
        f"Q = 1/({obs.time_constant:g} s + 1) on the IPDT model (K = {obs.gain:g}, "
        f"d = {obs.dead_time:g} s) removes it at the price of margin; its equivalent integral "
        "gain is Kp/(lambda + d)."
    )
    table_html = html_table(
        [
            "controller",
            "plant",
            "e_ss [m]",
            "predicted e_ss [m]",
            "IAE [m s]",
            "recovery [s]",
            "peak error [m]",
            "GM",
            "PM [deg]",
            "delay margin [s]",
            "Ms",
            "Ki equivalent",
        ],
        rows,
        classes,
    )
    return (
        "Load disturbance: PD, PD + observer, PID",
        text + table_html + bullet_list(list(lr.notes)),
    )


def _verification_lines(paper: Any) -> list[str]:
    """One line per verified vehicle: which Table II designs hold, computed from the data."""
    lines = []
    by_case: dict[tuple[str, str], list[Any]] = {}
    for r in paper.results:
        by_case.setdefault((getattr(r.vehicle, "name", str(r.vehicle)), r.convention), []).append(
            r
        )
    for (vehicle, convention), results in by_case.items():
        ok = [r for r in results if r.verified]
        unstable = [r for r in results if not r.stable]
        am = [f"{r.specification.get('gain_margin', float('nan')):g}" for r in ok]
        bad = [f"{r.specification.get('gain_margin', float('nan')):g}" for r in unstable]
        text = f"{vehicle} ({convention}): {len(ok)} of {len(results)} designs verified" + (
            f" (Am = {', '.join(am)})" if am else ""
        )
        if bad:
            text += f"; unstable on the full model: Am = {', '.join(bad)}"
        lines.append(text)
    return lines


def _gm_text(m: Any) -> str:

    if math.isinf(m.gain_margin):
        return "infinite (the phase never crosses -180 deg)"
    return f"{m.gain_margin:.4f}"


def _report_html(study: Any, figures: Mapping[str, tuple[Path, str]], version: str) -> str:
    from auvdepth.report.verify import paper_designs_html

    a = study.analysis
    fitted = study.fitted
    kv = a.integrator_gain
    rec = study.recommended
    t2 = study.table_ii
    paper_fit = study.fits["paper"]
    findings = [
        f"The depth transfer function of {study.vehicle.name} has the integrating gain "
        f"K = {kv:.4f} m/(s rad), against the paper's 1.47: the paper's IPDT model "
        + ("over" if paper_fit.end_ratio > 1 else "under")
        + "-predicts the depth by a factor "
        + f"{max(paper_fit.end_ratio, 1 / paper_fit.end_ratio):.2f}"
        f" at {paper_fit.window:g} s.",
        f"The exact ramp-asymptote dead time is d = {study.fits['ramp-asymptote'].dead_time:.3f} s"
        " (the paper's 0.5 s).",
        "Eqs. (20)-(21) reproduce Table II, but the designs do not have the gain margin they "
        "are tuned for: "
        + ", ".join(
            f"Am = {c.requested_gain_margin:g} gives GM = "
            f"{c.margins['paper_ipdt'].gain_margin:.3f}"
            for c in t2
        )
        + " on the paper's own IPDT model (exact delay).",
        f"A PD that meets Am = {rec.requested_gain_margin:g} exactly on the fitted IPDT model "
        f"(K = {fitted.gain:.4f}, d = {fitted.dead_time:.3f} s): Kp = {rec.gains.kp:.4f}, "
        f"Kd = {rec.gains.kd:.4f}; on the full linear model its gain margin is "
        f"{_gm_text(rec.margins['linear_model'])}.",
        "The full linear model has no dead time: its phase never reaches -180 deg under PD "
        "control, so every design has an infinite gain margin there; the dead time is an "
        "artefact of the IPDT approximation and the margins on the IPDT models are the "
        "conservative figures.",
    ]
    errata_rows = [
        [
            e.quantity,
            Printed("-" if e.printed is None else e.printed),
            e.computed,
            e.status,
            e.explanation,
        ]
        for e in a.errata
    ]
    errata_cls = [e.status if e.status != "agrees" else "" for e in a.errata]
    fit_rows = [
        [f.method, f.gain, f.dead_time, f.fit_rmse, f.max_error, f.end_ratio]
        for f in study.fits.values()
    ]
    t2_rows, t2_cls = [], []
    for row, c in zip(study.table_ii_rows(), t2, strict=True):
        ok = abs(c.margins["paper_ipdt"].gain_margin - c.requested_gain_margin) < 1e-6
        t2_rows.append(
            [
                f"{row['gain_margin_requested']:g}",
                Printed(row["kp_printed"]),
                row["kp"],
                Printed(row["kd_printed"]),
                row["kd"],
            ]
        )
        t2_cls.append("" if ok else "bad")
    margin_rows, margin_cls = [], []
    for c in [*t2, rec]:
        for key, what in (
            ("paper_ipdt", "paper IPDT 1.47 e^-0.5s/s"),
            ("fitted_ipdt", "fitted IPDT"),
            ("linear_model", "full linear model"),
        ):
            m = c.margins[key]
            margin_rows.append([c.label, what, c.requested_gain_margin, *margin_cells(m)])
            design_plant = "fitted_ipdt" if c is rec else "paper_ipdt"
            missed = key == design_plant and abs(m.gain_margin - c.requested_gain_margin) > 1e-6
            margin_cls.append("bad" if (not m.stable or missed) else "")
    metric_rows = []
    for c in [*t2, rec]:
        for key, r in c.step.items():
            mt = r.metrics
            metric_rows.append(
                [
                    c.label,
                    key.replace("_", " "),
                    mt.rise_time,
                    mt.settling_time,
                    mt.overshoot_percent,
                    mt.peak_stern_plane_deg,
                    mt.iae,
                    "yes" if r.diverged else "no",
                ]
            )
    warnings = sorted({w for c in t2 for w in c.tuning.warnings})
    sections = [
        ("Findings", bullet_list(findings, "findings")),
        (
            "What the paper claims",
            paragraphs(
                "Kadam & Tiwari linearise the depth-plane dynamics of an AUV (Table I, "
                "eqs. 5-14), approximate the depth transfer function (eq. 15) by an "
                "integrating process with dead time K e^(-ds)/s with K = 1.47 and d = 0.5 s "
                "(eq. 18), and tune a parallel PD controller by a gain-margin rule, Kd = d/K "
                "and Kp = d/(Am sqrt(1 + K Kd d)) (eqs. 20-21, Table II). They conclude that "
                "the PD controller performs acceptably.",
                "Below, every printed number is recomputed from the paper's own inputs.",
            ),
        ),
        (
            "Printed vs computed",
            html_table(
                ["quantity", "printed", "computed", "status", "why"], errata_rows, errata_cls
            ),
        ),
        (
            "IPDT approximations (eq. 18, Fig. 2)",
            paragraphs(f"Fit error of the unit-step depth response over 0-{fitted.window:g} s.")
            + html_table(
                ["method", "K [m/(s rad)]", "d [s]", "rmse [m/rad]", "max error", "end ratio"],
                fit_rows,
            ),
        ),
        (
            "Table II: the gains, reproduced",
            html_table(
                ["Am", "Kp printed", "Kp computed", "Kd printed", "Kd computed"], t2_rows, t2_cls
            )
            + paragraphs(
                "The rule reproduces the printed gains. Rows are highlighted where the "
                "design does not achieve the gain margin it was tuned for (on the model it "
                "was tuned on)."
            ),
        ),
        (
            "Achieved margins (exact delay)",
            html_table(
                [
                    "design",
                    "plant",
                    "Am requested",
                    "GM",
                    "PM [deg]",
                    "delay margin [s]",
                    "Ms",
                    "stable",
                ],
                margin_rows,
                margin_cls,
            )
            + bullet_list(warnings),
        ),
        (
            "Step metrics (unit depth step, derivative on the measurement)",
            html_table(
                [
                    "design",
                    "plant",
                    "rise time [s]",
                    "2 % settling [s]",
                    "overshoot [%]",
                    "peak stern plane [deg]",
                    "IAE [m s]",
                    "diverged",
                ],
                metric_rows,
            ),
        ),
        (
            "Recommended design",
            paragraphs(
                f"Gain-margin rule on the fitted IPDT model: Kp = {rec.gains.kp:.4f} rad/m, "
                f"Kd = {rec.gains.kd:.4f} rad s/m. Verified with the exact delay: GM = "
                f"{rec.margins['fitted_ipdt'].gain_margin:.4f} on the fitted IPDT model and "
                f"{_gm_text(rec.margins['linear_model'])} on the full linear model "
                f"(phase margin {rec.margins['linear_model'].phase_margin_deg:.1f} deg, "
                f"Ms = {rec.margins['linear_model'].max_sensitivity:.3f})."
            ),
        ),
        *([] if study.load_rejection is None else [_load_rejection_section(study.load_rejection)]),
        *(
            []
            if study.nonlinear is None
            else [
                (
                    "The paper's designs on the nonlinear vehicle",
                    paragraphs(
                        "Table II's gains on the nonlinear depth-plane model (full kinematics, "
                        "hydrostatic moment, stern-plane limit and lag of the vehicle file) "
                        "beside the linear model, for a small and a large depth change. A "
                        "design is verified when it is stable on the full model and the "
                        "nonlinear depth stays within the tolerance of the linear one."
                    )
                    + bullet_list(_verification_lines(study.nonlinear))
                    + paper_designs_html(study.nonlinear),
                )
            ]
        ),
        ("Figures", figure_section(figures)),
    ]
    return render_html(
        "auvdepth: Kadam & Tiwari reproduced",
        f"Vehicle <code>{html.escape(study.vehicle.name)}</code>, convention "
        f"<code>{html.escape(a.model.convention)}</code>.",
        sections,
        footer=f"Generated by auvdepth {html.escape(version)} with "
        "<code>auvdepth reproduce</code>. Margins use the exact delay (no Padé).",
    )
