"""The reproduction of Kadam & Tiwari as files: results.json, Figs. 2-9 and report.html.

:func:`write_reproduction` turns a :class:`auvdepth.studies.paper.PaperStudy` into an output
folder, atomically, with the HTML building blocks of :mod:`auvdepth.report.html`. The report
follows the paper's order under a table of contents, each figure beside the table it
supports; every design is shown with its margins on every model (the paper's printed IPDT,
the vehicle's nominal IPDT and the full linear model), its peak sensitivity, delay margin and
time at the stern-plane travel limit, with a warning wherever it misses the usual robustness
bounds (:mod:`auvdepth.design.bounds`).

The figures are SVG (vector, embedded in the report as they are); they are drawn in
parallel processes where the platform forks (:func:`render_figures`).
"""

from __future__ import annotations

import html
import itertools
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from auvdepth.design.bounds import (
    MAX_SENSITIVITY,
    MIN_GAIN_MARGIN,
    MIN_PHASE_MARGIN_DEG,
    robustness_warnings,
)
from auvdepth.report.html import (
    TABLE_LEGEND,
    Flagged,
    Printed,
    ProgressCallback,
    atomic_output_dir,
    bullet_list,
    figure_section,
    html_table,
    paragraphs,
    render_html,
    write_json,
)
from auvdepth.studies.paper import CASCADE_STEP, cascade_cases

__all__ = ["FigureJob", "render_figures", "study_plants", "write_reproduction"]

#: The models every design is checked on, with their names in the report.
MODEL_NAMES: dict[str, str] = {
    "paper_ipdt": "paper's printed IPDT 1.47 e^(-0.5s)/s",
    "fitted_ipdt": "nominal IPDT",
    "linear_model": "full linear model",
}
#: Text of a response that does not settle, and of a time at the limit never reached.
NOT_SETTLED = "not settled"


@dataclass(frozen=True)
class FigureJob:
    """One figure to draw: its file stem, how to build it, and its caption."""

    name: str
    build: Callable[[], Any]
    caption: str


_JOBS: list[FigureJob] = []  # the jobs of the running render_figures (read by forked workers)


def _render_one(index: int) -> str:
    from auvdepth.report import figures

    job, folder = _JOBS[index], _FOLDER[0]
    return str(figures.save_figure(job.build(), folder / job.name, ("svg",))[0])


_FOLDER: list[Path] = []


def _ignore_interrupts() -> None:
    import signal

    # the parent handles Ctrl-C and cleans up; SIGTERM (the pool's terminate) just ends
    # the worker, without the command line's handler inherited through the fork
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def render_figures(
    jobs: Sequence[FigureJob],
    folder: Path,
    workers: int | None = None,
    meanwhile: Callable[[], Any] | None = None,
) -> tuple[dict[str, Path], Any]:
    """Draw and save each job as ``folder/NAME.svg``; return (name -> path in job order,
    the result of ``meanwhile``).

    Parameters
    ----------
    jobs : sequence of FigureJob
    folder : Path
        Existing folder.
    workers : int, optional
        Processes to draw in (default: the CPUs this process may use, at most 4). With one,
        or where processes cannot be forked, they are drawn here one after the other.
    meanwhile : callable, optional
        Work of this process while the workers draw (called once, without arguments).
    """
    import multiprocessing

    if workers is None:
        try:
            workers = len(os.sched_getaffinity(0))
        except AttributeError:  # not Linux
            workers = os.cpu_count() or 1
        workers = min(workers, 4)
    workers = max(1, min(workers, len(jobs)))
    fork = "fork" in multiprocessing.get_all_start_methods()
    _JOBS[:] = list(jobs)
    _FOLDER[:] = [folder]
    extra = None
    try:
        if workers == 1 or not fork:
            paths = [_render_one(i) for i in range(len(jobs))]
            extra = None if meanwhile is None else meanwhile()
        else:
            import matplotlib.figure  # noqa: F401  (imported once, before the fork)

            ctx = multiprocessing.get_context("fork")
            pool = ctx.Pool(workers, initializer=_ignore_interrupts)
            try:
                pending = pool.map_async(_render_one, range(len(jobs)), chunksize=1)
                extra = None if meanwhile is None else meanwhile()
                paths = pending.get()
                pool.close()
            except BaseException:
                pool.terminate()
                raise
            finally:
                pool.join()
    finally:
        _JOBS.clear()
        _FOLDER.clear()
    return {job.name: Path(p) for job, p in zip(jobs, paths, strict=True)}, extra


def write_reproduction(
    study: Any,
    out: str | Path,
    force: bool = False,
    progress: ProgressCallback | None = None,
    workers: int | None = None,
    while_drawing: Callable[[Any], Any] | None = None,
) -> Path:
    """Write ``results.json``, ``figures/`` (SVG) and ``report.html`` for a study.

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
    workers : int, optional
        Processes drawing the figures (:func:`render_figures`).
    while_drawing : callable, optional
        ``study -> study``, run while the figures are drawn (which must not depend on what
        it adds), e.g. :func:`auvdepth.studies.paper.add_nonlinear_verification`.

    Returns
    -------
    Path
        The output folder.
    """
    from auvdepth import __version__

    say = progress or (lambda _msg: None)
    jobs = figure_jobs(study)
    with atomic_output_dir(out, force) as tmp:
        figdir = tmp / "figures"
        figdir.mkdir()
        say(f"figures: Figs. 2-9 and the cascade as SVG ({len(jobs)} files)")
        more = None if while_drawing is None else (lambda: while_drawing(study))
        paths, completed = render_figures(jobs, figdir, workers, more)
        if completed is not None:
            study = completed
        figures = {job.name: (paths[job.name], job.caption) for job in jobs}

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


# ------------------------------------------------------------------------------ figures


def _limit(study: Any) -> float:
    return float(study.vehicle.stern_plane_limit)


def _gains_text(g: Any) -> str:
    text = f"Kp {g.kp:.4g}"
    if g.ki:
        text += f", Ki {g.ki:.4g}"
    return text + (f", Kd {g.kd:.4g}" if g.kd else "")


def figure_jobs(study: Any) -> list[FigureJob]:
    """The figures of the reproduction, in paper order (Figs. 2-9)."""
    from auvdepth.report import figures as fg

    limit = _limit(study)
    mid = study.table_ii[1]
    rec = study.recommended
    jobs: list[FigureJob] = []
    fits = list(study.fits.values())
    jobs.append(
        FigureJob(
            "fig2_ipdt_approximation",
            lambda: fg.figure_identification(study.fit_time, study.fit_true_response, fits),
            "Fig. 2 — the open-loop unit-step depth response of the linear model (black) and "
            "its IPDT approximations; the lower panel shows the first 3 s, where the dead "
            "times differ and the ramp-asymptote and least-squares lines separate from the "
            "response. The paper's K = 1.47, d = 0.5 s over-predicts the depth.",
        )
    )
    plants = (
        ("paper_ipdt", "the paper's printed IPDT"),
        ("linear_model", "the full linear model"),
    )
    for plant, what in plants:
        jobs.append(
            FigureJob(
                f"fig3_step_{plant}",
                partial(
                    fg.figure_step,
                    {f"{mid.label} ({_gains_text(mid.gains)})": mid.step[plant]},
                    f"Unit depth step, paper rule Am = 2, on {what} (Fig. 3)",
                    saturation=limit,
                ),
                f"Fig. 3 — unit depth step and stern-plane angle, paper rule Am = 2, on {what}.",
            )
        )
    for plant, what in plants:
        jobs.append(
            FigureJob(
                f"fig4_gain_margins_{plant}",
                partial(
                    fg.figure_step,
                    {c.label: c.step[plant] for c in study.table_ii},
                    f"Effect of the gain-margin specification on {what} (Fig. 4)",
                    saturation=limit,
                ),
                f"Fig. 4 — Table II designs (Am = 1, 2, 3) on {what}, "
                f"{study.t_end:g} s: every design settles within the record.",
            )
        )
    for plant, what in plants:
        delay = "exact 0.5 s delay" if plant == "paper_ipdt" else "no delay"
        jobs.append(
            FigureJob(
                f"fig5_bode_{plant}",
                partial(_bode, study, plant, what, delay),
                f"Fig. 5 — Bode plots of the Table II loops on {what} ({delay}); the legend gives "
                "each loop's gain and phase margin, the markers (one shape per loop) show the "
                "gain margin at the phase crossover and the phase margin at the gain crossover"
                + (
                    "; the axes end where the delay's phase passes −540°."
                    if plant == "paper_ipdt"
                    else "; the phase never reaches −180°: the gain margins are infinite."
                ),
            )
        )
    runs = study.command_runs
    jobs.append(
        FigureJob(
            "fig6_depth_commands",
            lambda: fg.figure_step(
                runs, "Response to a sequence of depth commands (Fig. 6)", saturation=limit
            ),
            "Fig. 6 — depth-command sequence and stern-plane angle, with the ±"
            f"{math.degrees(limit):g}° travel limit.",
        )
    )
    jobs.append(
        FigureJob(
            "fig7_heave_pitch",
            lambda: fg.figure_states(
                {k: v for k, v in runs.items() if v.pitch is not None},
                "Heave velocity, pitch and pitch rate (Fig. 7)",
                zoom=(24.0, 34.0),
            ),
            "Fig. 7 — heave velocity, pitch and pitch rate of the full model during the "
            "depth-command sequence (the IPDT model has no such states); the right column "
            "shows 24-34 s, the 1 m → 3 m command, where the pitch rate peaks.",
        )
    )
    jobs.append(
        FigureJob(
            "fig8_recommended_vs_paper",
            lambda: fg.figure_step(
                {
                    f"{mid.label} ({_gains_text(mid.gains)})": mid.step["linear_model"],
                    f"{rec.label} ({_gains_text(rec.gains)})": rec.step["linear_model"],
                },
                "Paper's Am = 2 design vs the gain-margin rule's, on the full model (Fig. 8)",
                saturation=limit,
            ),
            "Fig. 8 — the paper's Am = 2 design beside the gain-margin rule's design on the "
            "nominal IPDT, both on the full linear model; the dashed lines are the travel limit.",
        )
    )
    lr = study.load_rejection
    if lr is not None:
        load_deg = math.degrees(lr.load.magnitude)
        for plant_key, what in (("ipdt", "the nominal IPDT"), ("full", "the full linear model")):
            chosen = {
                f"{row.controller} ({_gains_text(row.gains)})": res
                for row, res in zip(lr.rows, lr.results, strict=True)
                if row.plant == plant_key
            }
            jobs.append(
                FigureJob(
                    f"fig9_load_rejection_{plant_key}",
                    partial(
                        fg.figure_step,
                        chosen,
                        f"Buoyancy load of {load_deg:.3g} deg on {what} (Fig. 9)",
                        saturation=_limit(study),
                        load_time=lr.load.start_time,
                        load_label=f"load {load_deg:.3g}° from {lr.load.start_time:g} s",
                    ),
                    f"Fig. 9 — depth held at 0 under a {load_deg:.3g}° input-referred load from "
                    f"{lr.load.start_time:g} s (dash-dotted line), on {what}: PD keeps the offset "
                    "−d_u/Kp, the disturbance observer (λ = "
                    f"{lr.observer.time_constant:.3g} s) and the PID remove it.",
                )
            )
    jobs.append(
        FigureJob(
            "fig10_cascade",
            partial(_cascade_figure, study),
            "Beyond the paper — the cascade autopilot of REMUS 100 (open-loop unstable in "
            f"pitch) and NPS AUV II (non-minimum phase): a {CASCADE_STEP:g} m step on the "
            "nonlinear (solid) and the linear (dashed) model, and the single depth loop on the "
            "nonlinear vehicle where an IPDT model exists (dotted); the dashed horizontal lines "
            "are the pitch-command and the travel limits.",
        )
    )
    return jobs


def _cascade_figure(study: Any) -> Any:
    from auvdepth.report import figures as fg

    # drawn in a worker while the main process computes the cases: the same, deterministic
    return fg.figure_cascade(study.cascade or cascade_cases())


def _bode(study: Any, plant_key: str, what: str, delay: str) -> Any:
    from auvdepth.analysis.frequency import loop_frequency_response
    from auvdepth.report.figures import figure_bode

    omega = np.logspace(-2, 1.5, 1500)
    target = study_plants(study)[plant_key]
    curves = {
        c.label: (omega, loop_frequency_response(target, c.gains, omega)) for c in study.table_ii
    }
    margins = {c.label: c.margins[plant_key] for c in study.table_ii}
    short = "the paper's IPDT" if plant_key == "paper_ipdt" else what
    return figure_bode(curves, margins, f"Loop L(jω) on {short}, {delay.strip('()')} (Fig. 5)")


# ------------------------------------------------------------------------------- report


def time_at_limit_per_command(run: Any, limit: float) -> list[tuple[float, float, float]]:
    """(command time [s], depth [m], time at the travel limit until the next command [s])
    of a depth-command run (each sample's held interval counted)."""
    t, a = np.asarray(run.time), np.abs(np.asarray(run.stern_plane))
    ref = np.asarray(run.reference)
    held = np.diff(t, append=t[-1] + (t[1] - t[0] if t.size > 1 else 0.0))
    at = a >= limit * (1.0 - 1e-9)
    changes = [0, *(np.flatnonzero(np.diff(ref) != 0.0) + 1).tolist(), t.size]
    out = []
    for start, stop in itertools.pairwise(changes):
        spent = float(np.sum(held[start:stop][at[start:stop]]))
        out.append((float(t[start]), float(ref[start]), spent))
    return out


def _margin_row(label: str, model: str, m: Any) -> list[Any]:
    """A margins row, each cell flagged where it misses the robustness bounds."""

    def flag(x: float, bad: bool) -> Any:
        return Flagged(x, "warn") if bad else x

    stable = m.stable
    return [
        label,
        model,
        flag(m.gain_margin, stable and m.gain_margin < MIN_GAIN_MARGIN),
        flag(m.phase_margin_deg, stable and m.phase_margin_deg < MIN_PHASE_MARGIN_DEG),
        m.delay_margin,
        flag(m.max_sensitivity, stable and m.max_sensitivity > MAX_SENSITIVITY),
        "yes" if stable else Flagged("NO", "bad"),
    ]


def _settling(x: float | None) -> Any:
    return NOT_SETTLED if x is None else x


def _report_html(study: Any, figures: Mapping[str, tuple[Path, str]], version: str) -> str:
    from auvdepth.report.verify import paper_designs_html

    a = study.analysis
    fitted = study.fitted
    nominal = study.nominal
    nominal_name = nominal.name if nominal is not None else f"{fitted.method} IPDT fit"
    kv = a.integrator_gain
    rec = study.recommended
    t2 = study.table_ii
    paper_fit = study.fits["paper"]
    limit = _limit(study)
    limit_deg = math.degrees(limit)
    errata = {e.quantity: e for e in a.errata}
    k_row = errata.get("eqs. (16)-(18), K")

    def fig(*names: str) -> str:
        return figure_section({n: figures[n] for n in names if n in figures})

    rec_warn = [
        w
        for key in MODEL_NAMES
        for w in robustness_warnings(rec.margins[key], f"on the {MODEL_NAMES[key]}")
    ]
    rec_step_limit = {k: r.metrics.time_in_saturation for k, r in rec.step.items()}
    seq = study.command_runs.get("recommended on linear model")
    seq_limit = [] if seq is None else time_at_limit_per_command(seq, limit)
    mp = rec.margins["paper_ipdt"]
    findings = [
        f"The depth transfer function of {study.vehicle.name} built from Table I has the "
        f"integrating gain K = {kv:.4f} m/(s rad)"
        + (
            f" ({k_row.computed:.6g} from the printed eq. (14) A and B, which are rounded)"
            if k_row is not None
            else ""
        )
        + f", against the paper's 1.47: the paper's IPDT model over-predicts the depth rate "
        f"by {1.47 / kv:.2f}x (1.47/{kv:.4f}), and the depth at {paper_fit.window:g} s by "
        f"{max(paper_fit.end_ratio, 1 / paper_fit.end_ratio):.2f}x (its dead time differs too).",
        f"The exact ramp-asymptote dead time is d = {study.fits['ramp-asymptote'].dead_time:.4f} s"
        " (the paper reads 0.5 s off its Fig. 2).",
        f"Nominal model: every auvdepth command designs on the {nominal_name}; the paper's "
        "printed IPDT appears below where the paper's own designs are reproduced.",
        "Eqs. (20)-(21) reproduce Table II's gains, but the designs do not have the gain "
        "margin they are tuned for: "
        + ", ".join(
            f"Am = {c.requested_gain_margin:g} gives GM = "
            f"{c.margins['paper_ipdt'].gain_margin:.4g}"
            for c in t2
        )
        + " on the paper's own IPDT model (exact delay).",
        f"The gain-margin rule on the nominal IPDT ({rec.label}; the same design as "
        "auvdepth tune --rule gain-margin and the Python API give): "
        f"Kp = {rec.gains.kp:.4g} rad/m, Kd = {rec.gains.kd:.4g} rad s/m. It meets GM = "
        f"{rec.margins['fitted_ipdt'].gain_margin:.4g} on the nominal IPDT; on the paper's "
        f"IPDT it has GM {mp.gain_margin:.4g}, Ms {mp.max_sensitivity:.4g} and a delay margin "
        f"of {mp.delay_margin:.3g} s"
        + (
            f"; it holds the stern plane at the ±{limit_deg:g}° limit for "
            f"{rec_step_limit.get('linear_model') or 0:.3g} s after a 1 m step on the full model"
            if rec_step_limit.get("linear_model")
            else ""
        )
        + (
            " and for "
            + ", ".join(f"{x:.2g} s" for _, _, x in seq_limit)
            + " after the commands of Fig. 6"
            if seq_limit and any(x > 0 for _, _, x in seq_limit)
            else ""
        )
        + ".",
        "The full linear model has no dead time: under PD its phase never reaches -180°, so "
        "every design has an infinite gain margin there; the dead time is an artefact of the "
        "IPDT approximation, and the margins on the IPDT models are the conservative figures.",
    ]
    sections: list[tuple[str, str]] = [
        (
            "Findings",
            bullet_list(findings, "findings")
            + (
                paragraphs("Below the usual robustness bounds (GM 2, PM 30°, Ms 2):")
                + bullet_list(
                    [f"{rec.label}: {w}" for w in rec_warn]
                    + [
                        f"{c.label}: {w}"
                        for c in t2
                        for w in robustness_warnings(
                            c.margins["paper_ipdt"], "on the paper's IPDT"
                        )
                    ],
                    "warnings",
                )
            ),
        ),
        (
            "What the paper claims",
            paragraphs(
                "Kadam & Tiwari linearise the depth-plane dynamics of an AUV (Table I, "
                "eqs. 5-14), approximate the depth transfer function (eq. 15) by an "
                "integrating process with dead time K e^(-ds)/s with K = 1.47 and d = 0.5 s "
                "(eq. 18), and tune a parallel PD controller by a gain-margin rule, Kd = d/K "
                "and Kp = d/(Am sqrt(1 + K Kd d)) (eqs. 20-21, Table II). They conclude that "
                "the PD controller performs acceptably.",
                "Below, every printed number is recomputed from the paper's own inputs, and "
                "every design is checked on three models: "
                + "; ".join(
                    [
                        "the paper's printed IPDT 1.47 e^(-0.5s)/s",
                        f"the {nominal_name}",
                        "the full linear model (eq. 14, from Table I)",
                    ]
                )
                + ".",
            ),
        ),
        ("How to read the tables", f'<p class="legend">{html.escape(TABLE_LEGEND)}</p>'),
    ]
    # -- errata
    errata_rows = [
        [
            e.quantity,
            Printed("n/a" if e.printed is None else e.printed),
            e.computed,
            e.computed_from or "n/a",
            e.table_i,
            e.status,
            Flagged(e.explanation, "why"),
        ]
        for e in a.errata
    ]
    errata_cls = [e.status if e.status != "agrees" else "" for e in a.errata]
    sections.append(
        (
            "Printed vs computed (eqs. 12-18)",
            paragraphs(
                "'computed' follows from the printed inputs named beside it; 'Table I model' is "
                "the same quantity of the model auvdepth builds from Table I (what the other "
                "sections use). They differ in the last digits because the printed A and B are "
                "rounded."
            )
            + html_table(
                [
                    "quantity",
                    "printed",
                    "computed",
                    "computed from",
                    "Table I model",
                    "status",
                    "why",
                ],
                errata_rows,
                errata_cls,
                digits=6,
            ),
        )
    )
    # -- Fig. 2
    fit_rows = [
        [
            f.method + (" (nominal)" if f.method == fitted.method else ""),
            f.gain,
            f.dead_time,
            f.fit_rmse,
            f.max_error,
            f.end_ratio,
        ]
        for f in study.fits.values()
    ]
    sections.append(
        (
            "The IPDT approximation (eq. 18, Fig. 2)",
            paragraphs(
                f"Fit error of the unit-step depth response over 0-{fitted.window:g} s; the end "
                "ratio is the IPDT depth over the true depth at the end of that window."
            )
            + html_table(
                [
                    "method",
                    "K [m/(s rad)]",
                    "d [s]",
                    "rmse [m/rad]",
                    "max error [m/rad]",
                    "end ratio",
                ],
                fit_rows,
            )
            + fig("fig2_ipdt_approximation"),
        )
    )
    # -- Table II
    t2_rows = []
    for row, c in zip(study.table_ii_rows(), t2, strict=True):
        gm = c.margins["paper_ipdt"].gain_margin
        met = abs(gm - c.requested_gain_margin) < 1e-6
        gains_ok = (
            abs(row["kp"] - row["kp_printed"]) <= 5e-5
            and abs(row["kd"] - row["kd_printed"]) <= 5e-5
        )
        t2_rows.append(
            [
                f"{row['gain_margin_requested']:g}",
                Printed(row["kp_printed"]),
                row["kp"],
                Printed(row["kd_printed"]),
                row["kd"],
                Flagged("agree", "good") if gains_ok else Flagged("differ", "bad"),
                Flagged(gm, "good" if met else "bad"),
            ]
        )
    sections.append(
        (
            "Table II: the gains, reproduced",
            html_table(
                [
                    "Am",
                    "Kp printed",
                    "Kp computed",
                    "Kd printed",
                    "Kd computed",
                    "gains",
                    "GM achieved on the paper's IPDT",
                ],
                t2_rows,
            )
            + paragraphs(
                "The rule reproduces the printed gains (green: to the printed digits). The last "
                "column is red where the design misses the gain margin it was tuned for, on "
                "the model it was tuned on: eq. (20) sets K Kd = d, so the gain margin of PD "
                "on K e^(-ds)/s stays below 1/(K Kd) = 1/d = 2 whatever Am is asked for."
            ),
        )
    )
    # -- Figs. 3-4
    metric_rows = []
    for c in t2:
        for key, r in c.step.items():
            mt = r.metrics
            metric_rows.append(
                [
                    c.label,
                    MODEL_NAMES[key],
                    mt.rise_time,
                    _settling(mt.settling_time),
                    mt.overshoot_percent,
                    mt.peak_stern_plane_deg,
                    mt.time_in_saturation,
                    mt.iae,
                    "yes" if r.diverged else "no",
                ]
            )
    step_headers = [
        "design",
        "plant",
        "rise time [s]",
        "2 % settling [s]",
        "overshoot [%]",
        "peak stern plane [deg]",
        f"time at the ±{limit_deg:g}° limit [s]",
        "IAE [m s]",
        "diverged",
    ]
    sections.append(
        (
            "Step responses (Figs. 3, 4)",
            paragraphs(
                f"Unit depth step, {study.t_end:g} s, derivative on the measurement, "
                f"stern plane limited to ±{limit_deg:g}°."
            )
            + html_table(step_headers, metric_rows)
            + fig(
                "fig3_step_paper_ipdt",
                "fig3_step_linear_model",
                "fig4_gain_margins_paper_ipdt",
                "fig4_gain_margins_linear_model",
            ),
        )
    )
    # -- Fig. 5
    margin_rows = [
        _margin_row(c.label, MODEL_NAMES[key], c.margins[key]) for c in t2 for key in MODEL_NAMES
    ]
    sections.append(
        (
            "Margins with the exact delay (Fig. 5)",
            paragraphs(
                f"Yellow: below the usual robustness bounds (GM {MIN_GAIN_MARGIN:g}, PM "
                f"{MIN_PHASE_MARGIN_DEG:g}°, Ms {MAX_SENSITIVITY:g})."
            )
            + html_table(
                ["design", "plant", "GM", "PM [deg]", "delay margin [s]", "Ms", "stable"],
                margin_rows,
            )
            + bullet_list(sorted({w for c in t2 for w in c.tuning.warnings}))
            + fig("fig5_bode_paper_ipdt", "fig5_bode_linear_model"),
        )
    )
    # -- Figs. 6-7
    seq_rows = []
    for name, run in study.command_runs.items():
        for t0, z, at in time_at_limit_per_command(run, limit):
            seq_rows.append([name, t0, z, at])
    sections.append(
        (
            "Depth-command sequence (Figs. 6, 7)",
            html_table(
                [
                    "run",
                    "command at [s]",
                    "to depth [m]",
                    f"time at the ±{limit_deg:g}° limit [s]",
                ],
                seq_rows,
            )
            + fig("fig6_depth_commands", "fig7_heave_pitch"),
        )
    )
    # -- Fig. 8: the honest recommendation
    from auvdepth.design.gain_margin import THETA_CRITERION

    rec_rows = [_margin_row(rec.label, MODEL_NAMES[k], rec.margins[k]) for k in MODEL_NAMES]
    rec_steps = [
        [
            MODEL_NAMES[k],
            r.metrics.rise_time,
            _settling(r.metrics.settling_time),
            r.metrics.overshoot_percent,
            r.metrics.peak_stern_plane_deg,
            r.metrics.time_in_saturation,
        ]
        for k, r in rec.step.items()
    ]
    sections.append(
        (
            "A design that meets its gain margin (Fig. 8)",
            paragraphs(
                f"The gain-margin rule on the {nominal_name}, Am = "
                f"{rec.requested_gain_margin:g}: Kp = {rec.gains.kp:.4g} rad/m, Kd = "
                f"{rec.gains.kd:.4g} rad s/m. {THETA_CRITERION} It is the design that "
                "'auvdepth tune --rule gain-margin' and tune('gain-margin', ...) give.",
                "Its margins on every model, and what it does with the stern plane:",
            )
            + html_table(
                ["design", "plant", "GM", "PM [deg]", "delay margin [s]", "Ms", "stable"],
                rec_rows,
            )
            + html_table(
                [
                    "unit step on",
                    "rise time [s]",
                    "2 % settling [s]",
                    "overshoot [%]",
                    "peak stern plane [deg]",
                    f"time at the ±{limit_deg:g}° limit [s]",
                ],
                rec_steps,
            )
            + (
                bullet_list([f"warning: {w}" for w in rec_warn], "warnings")
                if rec_warn
                else paragraphs("It meets the usual robustness bounds on every model.")
            )
            + fig("fig8_recommended_vs_paper"),
        )
    )
    if study.load_rejection is not None:
        sections.append(_load_rejection_section(study.load_rejection, fig))
    if study.cascade:
        sections.append(_cascade_section(study.cascade, fig))
    if study.nonlinear is not None:
        sections.append(
            (
                "The paper's designs on the nonlinear vehicle",
                paragraphs(
                    "Table II's gains on the nonlinear depth-plane model (full kinematics, "
                    "hydrostatic moment, stern-plane limit and lag of the vehicle file) "
                    "beside the linear model, for a small and a large depth change. A "
                    "design is verified when it is stable on the full model and, on the "
                    "nonlinear vehicle, every step settles to 2 % with no sustained limit "
                    "cycle at the travel limit; the departure of the nonlinear depth from "
                    "the linear one is reported beside it (the linear model predicts the "
                    "manoeuvre where it is within the tolerance)."
                )
                + bullet_list(_verification_lines(study.nonlinear))
                + paper_designs_html(study.nonlinear),
            )
        )
    settings = study.settings
    sections.append(
        (
            "Settings",
            html_table(
                ["setting", "value"],
                [
                    ["vehicle", study.vehicle.name],
                    ["convention", a.model.convention],
                    ["nominal model", nominal_name],
                    ["sample time [s]", settings.get("dt")],
                    ["step runs [s]", settings.get("t_end")],
                    ["travel limit [deg]", limit_deg],
                    ["derivative on", settings.get("derivative_on")],
                ],
            ),
        )
    )
    return render_html(
        "auvdepth: Kadam & Tiwari reproduced",
        f"Vehicle <code>{html.escape(study.vehicle.name)}</code>, convention "
        f"<code>{html.escape(a.model.convention)}</code>; nominal model: "
        f"{html.escape(nominal_name)}.",
        sections,
        footer=f"Generated by auvdepth {html.escape(version)} with "
        "<code>auvdepth reproduce</code>. Margins use the exact delay (no Padé).",
        toc=True,
    )


def _cascade_section(cases: Any, fig: Callable[..., str]) -> tuple[str, str]:
    rows, classes = [], []
    for c in cases:
        g, m = c.design.gains, c.design.margins
        sp = m.stern_plane
        nl = c.nonlinear.metrics
        single = c.single.metrics if c.single is not None else None
        rows.append(
            [
                c.vehicle.name,
                f"outer kp {g.outer.kp:.4g}, kd {g.outer.kd:.4g}; inner kp {g.inner.kp:.4g}, "
                f"kd {g.inner.kd:.4g} (on q)",
                sp.gain_margin,
                sp.phase_margin_deg,
                sp.delay_margin,
                sp.max_sensitivity,
                m.bandwidth_ratio,
                _settling(nl.settling_time),
                nl.overshoot_percent,
                math.degrees(nl.peak_pitch),
                "none" if single is None else _settling(single.settling_time),
            ]
        )
        classes.append("" if m.stable and not c.nonlinear.diverged else "bad")
    text = paragraphs(
        "The paper's structure, a depth PD on the stern plane alone, cannot hold every "
        "vehicle: Prestero's REMUS 100 model is open-loop unstable in pitch (the Munk "
        "moment), so no IPDT model and no depth-only PD exist for it. Real depth autopilots "
        "close an inner pitch loop first and command its pitch from an outer depth loop "
        "(successive loop closure; Fossen 2021, sec. 16.3). Here the inner loop has an exact "
        "phase margin of 60° at the crossover that gives the whole loop the largest delay "
        "margin, and the outer loop is the paper's steps 3 and 4 applied to the closed inner "
        "loop: its ramp-asymptote IPDT model, tuned by the exact gain-margin rule. Margins at "
        "the stern plane are those of both loops closed, with the exact delay; a gain margin "
        "below 1 there is the lower one of a conditionally stable loop."
    )
    table_html = html_table(
        [
            "vehicle",
            "gains",
            "GM at the plane",
            "PM [deg]",
            "delay margin [s]",
            "Ms",
            "separation",
            f"2 % settling, {CASCADE_STEP:g} m, nonlinear [s]",
            "overshoot [%]",
            "peak pitch [deg]",
            "single loop settling [s]",
        ],
        rows,
        classes,
    )
    notes = [f"{c.vehicle.name}: single loop: {c.single_note}" for c in cases]
    return (
        "Beyond the paper: a cascade autopilot",
        text + table_html + bullet_list(notes) + fig("fig10_cascade"),
    )


def _load_rejection_section(lr: Any, fig: Callable[..., str]) -> tuple[str, str]:
    rows = []
    classes = []
    for r in lr.rows:
        rows.append(
            [
                r.controller,
                "nominal IPDT" if r.plant == "ipdt" else "full linear model",
                _gains_text(r.gains),
                r.steady_state_error,
                r.predicted_steady_state_error,
                r.iae,
                "not recovered" if r.recovery_time is None else r.recovery_time,
                r.peak_error,
                r.margins.gain_margin,
                r.margins.phase_margin_deg,
                r.margins.delay_margin,
                r.margins.max_sensitivity,
            ]
        )
        classes.append("bad" if r.permanent_saturation or not r.margins.stable else "")
    obs = lr.observer
    text = paragraphs(
        f"A {math.degrees(lr.load.magnitude):.3g}° equivalent stern-plane load (a buoyancy "
        f"trim) from {lr.load.start_time:g} s, on the nominal IPDT model and the full model. "
        "PD on an integrating plant keeps the offset -d_u/Kp; the disturbance observer "
        f"d_hat = Q(s)[(s/K) y - e^(-ds) u] with Q = 1/({obs.time_constant:.3g} s + 1) on the "
        f"nominal IPDT (K = {obs.gain:.4g}, d = {obs.dead_time:.4g} s) removes it at the price "
        "of margin (its equivalent integral gain is Kp/(lambda + d)); the PID is the AMIGO "
        "rule on the same model. 'recovery' is the time from the load until the depth is back "
        "at the command for good (within 2 % of the peak error)."
    )
    table_html = html_table(
        [
            "controller",
            "plant",
            "gains",
            "offset at the end [m]",
            "predicted offset [m]",
            "IAE [m s]",
            "recovery [s]",
            "peak error [m]",
            "GM",
            "PM [deg]",
            "delay margin [s]",
            "Ms",
        ],
        rows,
        classes,
    )
    return (
        "Load disturbance: PD, PD + observer, PID (Fig. 9)",
        text
        + table_html
        + bullet_list(list(lr.notes))
        + fig("fig9_load_rejection_ipdt", "fig9_load_rejection_full"),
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
