"""Design verification of a depth autopilot: IPDT design -> linear -> nonlinear, in one call.

:func:`run_verification` carries a vehicle through the whole pipeline of Kadam & Tiwari and
then checks the design where the paper does not:

1. model: the linear depth-plane model (eqs. 5-14) and its transfer function (eq. 15);
   open-loop-unstable vehicles are refused (an IPDT model cannot describe them), a
   non-minimum-phase one is noted with what the IPDT fit did with its inverse response;
2. identify: an IPDT model K e^{-ds}/s (eq. 18) of the stern-plane command -> depth response
   (by default including the actuator lag, which is part of the loop);
3. tune: a rule of :data:`auvdepth.design.tuning.RULES` on that IPDT model;
4. margins: exact-delay margins of the design on the full linear model, with and without
   the actuator lag;
5. linear and nonlinear verification: for each depth step, the sampled closed loop on the
   linear model (:func:`auvdepth.simulation.linear.simulate`) and on the nonlinear model
   (:func:`auvdepth.simulation.nonlinear.simulate_nonlinear`) with the same controller and
   actuator (travel limit, rate limit, lag), and the linear model without the travel and rate
   limits; their metrics side by side and a verdict;
6. optionally the same at other speeds (off-design).

The verdict (:data:`CRITERIA`) is about the nonlinear vehicle's own behaviour: the loop is
stable (exact-delay margins on the full linear model, which is the nonlinear model's
Jacobian at trim, so they hold for the vehicle near trim), and for every step the runs
settle to 2 % within three quarters of the record and the nonlinear run has no sustained
limit cycle at the travel limit (its stern-plane command does not reach the limit in the
last quarter). Beside it, the departure of the nonlinear from the linear model is
reported, max_k |z_nl(t_k) - z_lin(t_k)| / step, against a tolerance (default 2 %, the
settling band: within it, the linear model predicts the manoeuvre); ``require_agreement``
makes it a criterion too. Both runs have the same actuator, so the difference is the
vehicle's own nonlinearity (full kinematics, sin(theta) restoring moment, quadratic drag);
what the actuator limits do is shown by the difference to the unlimited linear run.

:func:`verify_paper_designs` verifies Kadam & Tiwari's Table II designs on the paper's
vehicle and on the DSRV preset. The results are frozen dataclasses (:class:`StepVerification`,
:class:`OffDesignCheck`, :class:`VerificationResult`, :class:`PaperDesignVerification`);
``to_dict`` gives the JSON form, ``summary`` the closing lines. The output folder
(``verification.json``, ``figures/``, ``series/`` and ``verification.html``) is written by
:func:`auvdepth.report.verify.write_verification`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auvdepth.analysis.frequency import Margins, stability_margins
from auvdepth.analysis.model import ModelAnalysis, analyse_model
from auvdepth.design.tuning import RULES, TuningResult, rule_names, tune
from auvdepth.errors import InputError, ModelError
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.models.ipdt import IDENTIFICATION_METHODS, IPDTFit, identify
from auvdepth.models.linear import LinearModel
from auvdepth.models.nonlinear import NonlinearModel, build_nonlinear_model
from auvdepth.models.transfer import with_lag
from auvdepth.models.trim import find_trim, jacobian_at_trim
from auvdepth.models.vehicle import Vehicle, load_vehicle
from auvdepth.simulation.inputs import LoopSettings
from auvdepth.simulation.linear import simulate
from auvdepth.simulation.metrics import NonlinearMetrics, manoeuvre_metrics, saturation_time
from auvdepth.simulation.nonlinear import simulate_nonlinear
from auvdepth.simulation.results import NonlinearResult, SimulationResult
from auvdepth.textformat import json_degrees, json_safe
from auvdepth.validation import (
    DEPTH_CHANGE,
    SPEED,
    TIME_SPAN,
    TOLERANCE,
    finite,
    shorten,
)

__all__ = [
    "CRITERIA",
    "DEFAULT_STEPS",
    "DEFAULT_TOLERANCE",
    "NOT_SETTLED",
    "PAPER_DESIGN_CASES",
    "CascadeVerification",
    "OffDesignCheck",
    "PaperDesignVerification",
    "StepVerification",
    "VerificationResult",
    "criteria_text",
    "format_pair",
    "pitch_angle",
    "run_cascade_verification",
    "run_verification",
    "settling_text",
    "verify_paper_designs",
]

#: Depth changes verified by default: a small and a large one [m].
DEFAULT_STEPS: tuple[float, ...] = (1.0, 20.0)
#: Largest depth difference nonlinear vs linear, relative to the step, that agrees [-].
DEFAULT_TOLERANCE: float = 0.02
#: What a verified design meets (:attr:`StepVerification.passes` per step), in words.
CRITERIA: tuple[str, ...] = (
    "stable: the exact-delay margins of the loop on the full linear model (the nonlinear "
    "model's Jacobian at trim)",
    "every step settles: the depth stays within 2 % of the step from three quarters of the "
    "record on, in the nonlinear and the linear run",
    "no sustained limit cycle at the travel limit: the nonlinear run's stern-plane command "
    "does not reach the limit in the last quarter of the record",
)
#: (vehicle, convention) pairs of :func:`verify_paper_designs`.
PAPER_DESIGN_CASES: tuple[tuple[str, str], ...] = (
    ("kadam-tiwari", "paper"),
    ("dsrv", "nondimensional"),
)
_EXTENSIONS = 2  # doublings of the default t_end while a run has not settled
_MIN_T_END = 60.0  # [s], the shortest default run

FloatArray = NDArray[np.float64]
Progress = Callable[[str], None]


# ------------------------------------------------------------------------------ measures


def _metrics_of(
    res: SimulationResult | NonlinearResult,
    saturation: float | None,
    rate_limit: float | None,
    tau: float,
) -> NonlinearMetrics:
    """The same measures for a linear and a nonlinear run (time in saturation: commands)."""
    zero = np.zeros_like(res.time)
    return manoeuvre_metrics(
        res.time,
        res.reference,
        res.depth,
        zero if res.heave_velocity is None else res.heave_velocity,
        zero if res.pitch is None else res.pitch,
        zero if res.pitch_rate is None else res.pitch_rate,
        res.stern_plane,
        res.stern_plane_command,
        saturation=saturation,
        rate_limit=rate_limit,
        actuator_time_constant=tau,
    )


def pitch_angle(run: SimulationResult) -> FloatArray:
    """The pitch angle of a linear run, zeros for a plant without a pitch state.

    Parameters
    ----------
    run : SimulationResult
        A run of :func:`auvdepth.simulation.linear.simulate`.

    Returns
    -------
    ndarray
        theta at ``run.time`` [rad]; zeros when the plant has no pitch state (an IPDT
        model), so that a linear and a nonlinear run can be compared alike.

    Examples
    --------
    >>> from auvdepth.models.controller import ControllerGains
    >>> from auvdepth.models.ipdt import PAPER_IPDT
    >>> run = simulate(PAPER_IPDT, ControllerGains(kp=0.2, kd=0.5), t_end=1.0, dt=0.5)
    >>> pitch_angle(run)
    array([0., 0., 0.])
    """
    return run.pitch if run.pitch is not None else np.zeros_like(run.time)


def _num(x: float | None, digits: int = 4) -> str:
    if x is None or math.isnan(x):
        return "-"
    return "inf" if math.isinf(x) else f"{x:.{digits}g}"


def format_pair(linear: float | None, nonlinear: float | None) -> str:
    """Two values side by side, ``'linear / nonlinear'``, to 3 significant digits.

    Parameters
    ----------
    linear, nonlinear : float or None
        The same measure of the linear and the nonlinear run (any unit; the caller
        names it).

    Returns
    -------
    str
        ``'-'`` stands for a value that is None or NaN (not defined), ``'inf'`` for an
        infinite one.

    Examples
    --------
    >>> format_pair(12.345, None)
    '12.3 / -'
    >>> format_pair(float("inf"), 0.5)
    'inf / 0.5'
    """
    return f"{_num(linear, 3)} / {_num(nonlinear, 3)}"


#: The one text of a run that does not settle (2 %) within 3/4 of its record.
NOT_SETTLED = "not settled"


def settling_text(settling_time: float | None, t_end: float) -> str:
    """A settling time [s] as shown beside a verdict: 3 significant digits with its unit, or
    ``'not settled'`` when it is None or later than 3/4 of the ``t_end`` [s] record (the
    criterion of :attr:`StepVerification.settled`).

    Examples
    --------
    >>> settling_text(12.345, 60.0), settling_text(50.0, 60.0), settling_text(None, 60.0)
    ('12.3 s', 'not settled', 'not settled')
    """
    if settling_time is None or not settling_time <= 0.75 * t_end:
        return NOT_SETTLED
    return f"{settling_time:.3g} s"


def _metric_text(s: StepVerification) -> str:
    lin, nl = s.linear_metrics, s.nonlinear_metrics

    def pair(a: float | None, b: float | None, unit: str) -> str:
        return format_pair(a, b) + unit

    deg = math.degrees
    return (
        "linear / nonlinear: settling "
        + f"{settling_text(lin.settling_time, s.t_end)} / "
        + settling_text(nl.settling_time, s.t_end)
        + ", overshoot "
        + pair(lin.overshoot_percent, nl.overshoot_percent, " %")
        + ", peak pitch "
        + pair(deg(lin.peak_pitch), deg(nl.peak_pitch), " deg")
        + ", peak stern plane "
        + pair(deg(lin.peak_stern_plane), deg(nl.peak_stern_plane), " deg")
        + ", time in saturation "
        + pair(lin.time_in_saturation, nl.time_in_saturation, " s")
    )


def criteria_text(tolerance: float, require_agreement: bool = False) -> str:
    """The verdict's criteria in one line (:data:`CRITERIA`), as the summaries print it.

    Parameters
    ----------
    tolerance : float
        The agreement tolerance on max |z_nl - z_lin| / step [-].
    require_agreement : bool
        Whether the agreement is a criterion too.

    Examples
    --------
    >>> criteria_text(0.02).split(" against ")[1]
    '2 % of the step, not required'
    >>> criteria_text(0.05, require_agreement=True).split("; ")[1]
    'and the nonlinear depth within 5 % of the step from the linear one (required)'
    """
    tol = f"{100 * tolerance:g} %"
    agreement = (
        f"and the nonlinear depth within {tol} of the step from the linear one (required)"
        if require_agreement
        else f"the nonlinear depth's departure from the linear one is reported against {tol} "
        "of the step, not required"
    )
    return (
        "verified means: stable, and on the nonlinear vehicle every step settles to 2 % "
        f"with no sustained limit cycle at the travel limit; {agreement}"
    )


# ------------------------------------------------------------------------------ checks


def _check_inputs(
    rule: str,
    speed: float | None,
    steps: Sequence[float],
    t_end: float | None,
    fit_method: str,
    tolerance: float,
    speeds: Sequence[float] | None,
) -> tuple[float | None, tuple[float, ...], float | None, float, tuple[float, ...]]:
    if not isinstance(rule, str) or rule not in RULES:
        raise InputError(f"unknown tuning rule {rule!r}; available: {', '.join(rule_names())}")
    if fit_method not in IDENTIFICATION_METHODS:
        raise InputError(
            f"unknown fit method {fit_method!r}; choose one of: "
            f"{', '.join(IDENTIFICATION_METHODS)}"
        )

    u0 = None if speed is None else SPEED.check("speed", speed)
    if isinstance(steps, (int, float)):
        steps = (steps,)
    try:
        step_list = tuple(finite("step", s) for s in steps)
    except TypeError:
        raise InputError("steps must be a sequence of depth changes [m], e.g. (1, 20)") from None
    if not step_list:
        raise InputError("steps is empty; give at least one depth change [m], e.g. (1, 20)")
    for s in step_list:
        if s <= 0.0:
            raise InputError(
                f"each step must be a depth change > 0 m (a dive from z = 0), got {shorten(s)}"
            )
        DEPTH_CHANGE.check("step", s)
    if t_end is not None:
        t_end = TIME_SPAN.check("t_end", t_end)
    tolerance = TOLERANCE.check("tolerance", tolerance)
    off = tuple(SPEED.check("off-design speed", u) for u in (speeds or ()))
    return u0, step_list, t_end, tolerance, off


def _refuse_unsuitable(analysis: ModelAnalysis) -> None:
    model = analysis.model
    where = f"{model.vehicle} ({model.convention}, u0 = {model.speed:g} m/s)"
    if not analysis.open_loop_stable:
        rhp = [p for p in analysis.poles if p.real > 0 or (p.real == 0 and p != 0)]
        poles = ", ".join(f"{p:.4g}" for p in rhp) or "on the imaginary axis"
        raise ModelError(
            f"{where} is open-loop unstable (poles {poles} besides the integrator): an "
            "IPDT model cannot describe it, so the IPDT tuning rules do not apply; close an "
            "inner pitch loop (pitch and pitch-rate feedback to the stern plane) first and "
            "design the depth loop on the stabilised vehicle (the cascade of "
            "'auvdepth tune --structure cascade', run by 'auvdepth simulate')"
        )
    if analysis.split is None:
        raise ModelError(
            f"{where}: the depth response has no single integrator "
            f"({'; '.join(analysis.warnings)}); an IPDT model does not apply"
        )


def _phase_note(analysis: ModelAnalysis, fit: IPDTFit) -> str | None:
    rhp = [z for z in analysis.zeros if z.real >= 0]
    if not rhp:
        return None
    share = float(sum((1.0 / z).real for z in rhp if z != 0))
    zeros = ", ".join(f"{z.real:.4g}" if abs(z.imag) < 1e-12 else f"{z:.4g}" for z in rhp)
    return (
        f"non-minimum phase: Z/delta_s has zero(s) {zeros} 1/s in the right half-plane (the "
        f"depth first moves the wrong way); the {fit.method} IPDT fit has no inverse "
        f"response and folds it into the dead time, d = {fit.dead_time:.4g} s, to which "
        f"the zeros contribute sum(1/z) = {share:.4g} s of the ramp-asymptote lag; the "
        "margins on the full linear model account for the zeros exactly"
    )


def _jacobian_error(model: NonlinearModel, analysis: ModelAnalysis) -> float | None:
    try:
        jac = jacobian_at_trim(model, find_trim(model))
    except ModelError:
        return None
    a_lin, b_lin = analysis.model.A, analysis.model.B
    scale = np.maximum(np.max(np.abs(a_lin), axis=1, keepdims=True), 1e-300)
    err_a = float(np.max(np.abs(jac.A - a_lin) / scale))
    err_b = float(np.max(np.abs(jac.B - b_lin)) / max(float(np.max(np.abs(b_lin))), 1e-300))
    return max(err_a, err_b)


def _default_t_end(
    gain: float,
    dead_time: float,
    loop_gains: ControllerGains | CascadeGains,
    step: float,
    sat: float,
    speed: float,
) -> float:
    """A run long enough to settle: twice the dead time, the closed-loop settling estimate
    4 (1 + K kd)/(K kp) of PD on K/s (a cascade's outer loop), and the saturated travel
    step / min(K sat, u0)."""
    gains = loop_gains.outer if isinstance(loop_gains, CascadeGains) else loop_gains
    settle = 4.0 * (1.0 + gain * max(gains.kd, 0.0)) / (gain * gains.kp) if gains.kp > 0 else 300.0
    rate = min(gain * sat, speed) if math.isfinite(sat) else speed
    return max(_MIN_T_END, 2.0 * (dead_time + settle + step / rate))


# ------------------------------------------------------------------------------ results


@dataclass(frozen=True)
class StepVerification:
    """One depth step on the linear and the nonlinear model, side by side.

    Attributes
    ----------
    step : float
        Depth change [m].
    speed : float
        Surge speed u0 [m/s].
    t_end : float
        Length of the runs [s].
    tolerance : float
        Agreement tolerance on ``depth_deviation`` [-].
    saturation : float or None
        Stern-plane travel limit [rad]; None for none.
    linear, linear_unlimited : SimulationResult
        The linear model with the same actuator, and without travel and rate limits.
    nonlinear : NonlinearResult
    linear_metrics, linear_unlimited_metrics, nonlinear_metrics : NonlinearMetrics
        Measured alike (:func:`auvdepth.simulation.nonlinear.manoeuvre_metrics`); time in
        saturation counts the samples whose command reaches the travel limit.
    depth_deviation : float
        max |z_nl - z_lin| / step over the common record [-] (the verdict measure).
    unlimited_deviation : float
        max |z_nl - z_lin,unlimited| / step [-]: the actuator limits' share shows here.
    stern_plane_deviation : float
        max |delta_nl - delta_lin| [rad].
    pitch_deviation : float
        max |theta_nl - theta_lin| [rad].
    final_saturation_time : float or None
        Time the nonlinear run's stern-plane command is at the travel limit in the last
        quarter of the record [s] (:func:`auvdepth.simulation.metrics.saturation_time`);
        None without a limit.
    messages : tuple of str
        Messages of the runs.
    require_agreement : bool
        Whether :attr:`passes` requires :attr:`agrees` as well.
    """

    step: float
    speed: float
    t_end: float
    tolerance: float
    saturation: float | None
    linear: SimulationResult
    linear_unlimited: SimulationResult
    nonlinear: NonlinearResult
    linear_metrics: NonlinearMetrics
    linear_unlimited_metrics: NonlinearMetrics
    nonlinear_metrics: NonlinearMetrics
    depth_deviation: float
    unlimited_deviation: float
    stern_plane_deviation: float
    pitch_deviation: float
    final_saturation_time: float | None
    messages: tuple[str, ...] = ()
    require_agreement: bool = False

    @property
    def agrees(self) -> bool:
        """Nonlinear within ``tolerance`` of linear, and neither run diverged."""
        return (
            not self.linear.diverged
            and not self.nonlinear.diverged
            and self.depth_deviation <= self.tolerance
        )

    @property
    def settled(self) -> bool:
        """Both runs settle (2 %) within the first three quarters of the record, so that
        they are seen to stay settled (a limit cycle may enter the band at the very end)."""
        return all(
            m.settling_time is not None and m.settling_time <= 0.75 * self.t_end
            for m in (self.linear_metrics, self.nonlinear_metrics)
        )

    @property
    def limit_cycle(self) -> bool:
        """The nonlinear run's stern-plane command still reaches the travel limit in the last
        quarter of the record: a sustained limit cycle (or a hold) at the limit."""
        return bool(self.final_saturation_time)

    @property
    def passes(self) -> bool:
        """The step's criteria (:data:`CRITERIA`): neither run diverged, both settle
        (:attr:`settled`), no sustained limit cycle at the travel limit
        (:attr:`limit_cycle`); and :attr:`agrees` when ``require_agreement``."""
        return (
            not self.linear.diverged
            and not self.nonlinear.diverged
            and self.settled
            and not self.limit_cycle
            and (self.agrees or not self.require_agreement)
        )

    @property
    def verdict(self) -> str:
        """One line: the criteria on the nonlinear vehicle, then the agreement with the
        linear model against the tolerance."""
        tol = f"{100 * self.tolerance:g} %"
        head = f"{self.step:g} m step at u0 = {self.speed:g} m/s"
        if self.nonlinear.diverged or self.linear.diverged:
            which = "nonlinear" if self.nonlinear.diverged else "linear"
            return f"{head}: FAILS: the {which} run diverged (see messages)"
        found = [
            "settled to 2 %"
            if self.settled
            else f"not settled to 2 % within 3/4 of the {self.t_end:g} s record"
        ]
        if self.limit_cycle:
            found.append(
                f"the stern-plane command is at its travel limit for "
                f"{self.final_saturation_time:.3g} s of the last quarter of the record (a "
                "sustained limit cycle)"
            )
        elif self.saturation is not None:
            found.append("no limit cycle at the travel limit")
        dev = f"{100 * self.depth_deviation:.3g} %"
        if self.agrees:
            agreement = f"nonlinear depth within {dev} of the linear one (tolerance {tol})"
        else:
            why = (
                "required"
                if self.require_agreement
                else "the linear model does not predict this manoeuvre; reported, not required"
            )
            agreement = (
                f"nonlinear depth differs from the linear one by {dev} of the step (more "
                f"than the {tol} tolerance: {why})"
            )
        status = "passes" if self.passes else "FAILS"
        return f"{head}: {status}: {', '.join(found)}; {agreement}"

    def to_dict(self, include_series: bool = False) -> dict[str, Any]:
        """JSON-ready (no NaN/Inf); the time series only if asked for."""
        d: dict[str, Any] = {
            "step": self.step,
            "speed": self.speed,
            "t_end": self.t_end,
            "tolerance": self.tolerance,
            "saturation_deg": None if self.saturation is None else json_degrees(self.saturation),
            "passes": self.passes,
            "agrees": self.agrees,
            "require_agreement": self.require_agreement,
            "settled": self.settled,
            "limit_cycle": self.limit_cycle,
            "final_saturation_time": self.final_saturation_time,
            "verdict": self.verdict,
            "depth_deviation": self.depth_deviation,
            "unlimited_deviation": self.unlimited_deviation,
            "stern_plane_deviation_deg": json_degrees(self.stern_plane_deviation),
            "pitch_deviation_deg": json_degrees(self.pitch_deviation),
            "metrics": {
                "linear": self.linear_metrics.to_dict(),
                "nonlinear": self.nonlinear_metrics.to_dict(),
                "linear_unlimited": self.linear_unlimited_metrics.to_dict(),
            },
            "diverged": {
                "linear": self.linear.diverged,
                "nonlinear": self.nonlinear.diverged,
                "linear_unlimited": self.linear_unlimited.diverged,
            },
            "nonlinear_terms": list(self.nonlinear.terms),
            "messages": list(self.messages),
        }
        if include_series:
            d["series"] = self.series()
        return json_safe(d)

    def series(self) -> dict[str, list[float]]:
        """The compared series on the common time grid (angles in degrees)."""
        n = _common(self)
        lin, nl, un = self.linear, self.nonlinear, self.linear_unlimited
        cols = {
            "time": lin.time[:n],
            "reference": lin.reference[:n],
            "depth_linear": lin.depth[:n],
            "depth_nonlinear": nl.depth[:n],
            "depth_linear_unlimited": un.depth[: min(n, un.time.size)],
            "stern_plane_deg_linear": np.degrees(lin.stern_plane[:n]),
            "stern_plane_deg_nonlinear": np.degrees(nl.stern_plane[:n]),
            "pitch_deg_linear": np.degrees(pitch_angle(lin)[:n]),
            "pitch_deg_nonlinear": np.degrees(nl.pitch[:n]),
        }
        return {k: [float(x) for x in v] for k, v in cols.items()}


def _common(sv: StepVerification) -> int:
    return int(min(sv.linear.time.size, sv.nonlinear.time.size))


@dataclass(frozen=True)
class OffDesignCheck:
    """The design at another speed: margins on the linear model there, and the steps.

    Attributes
    ----------
    speed : float
        u0 [m/s].
    open_loop_stable, minimum_phase : bool
        Of the linear model at this speed.
    margins : Margins
        Exact-delay margins of the design on the linear model at this speed, with the
        actuator lag.
    jacobian_error : float or None
        Largest row-scaled |J - A| of the nonlinear model's Jacobian at trim against the
        linear model [-].
    steps : tuple of StepVerification
    notes : tuple of str
    """

    speed: float
    open_loop_stable: bool
    minimum_phase: bool
    margins: Margins
    jacobian_error: float | None
    steps: tuple[StepVerification, ...]
    notes: tuple[str, ...] = ()

    @property
    def verified(self) -> bool:
        """Stable loop and every step passes (:attr:`StepVerification.passes`)."""
        return self.margins.stable and all(s.passes for s in self.steps)

    def to_dict(self, include_series: bool = False) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return json_safe(
            {
                "speed": self.speed,
                "open_loop_stable": self.open_loop_stable,
                "minimum_phase": self.minimum_phase,
                "margins": self.margins.to_dict(),
                "jacobian_error": self.jacobian_error,
                "verified": self.verified,
                "steps": [s.to_dict(include_series) for s in self.steps],
                "notes": list(self.notes),
            }
        )


@dataclass(frozen=True)
class VerificationResult:
    """Everything :func:`run_verification` computed (see the module docstring).

    Attributes
    ----------
    vehicle : Vehicle
    convention : str
    speed : float
        Design speed u0 [m/s].
    rule : str
        Tuning rule.
    specification : Mapping
        ``gain_margin`` [-], ``phase_margin_deg``, ``closed_loop_time_constant`` [s].
    analysis : ModelAnalysis
        Linear model, transfer function, poles, zeros at the design speed.
    fit : IPDTFit
        The IPDT model the rule was applied to (K [m/(s rad)], d [s]).
    tuning : TuningResult
        Gains and the margins on the IPDT model.
    margins : Mapping of str -> Margins
        ``'ipdt'``, ``'linear_model'`` (vehicle only) and ``'linear_model_with_actuator'``
        (with the first-order actuator lag; the loop that is simulated).
    saturation : float or None
        Travel limit [rad]; None for none.
    rate_limit : float or None
        [rad/s].
    actuator_time_constant : float
        [s].
    include_actuator_in_fit : bool
        Whether the IPDT was fitted to the response through the actuator lag.
    dt : float
        Sample time [s].
    tolerance : float
        Agreement tolerance [-].
    jacobian_error : float or None
        Largest row-scaled |J - A| of the nonlinear model's Jacobian at trim against the
        linear model [-] (the linear model is the nonlinear one's linearisation).
    steps : tuple of StepVerification
        At the design speed.
    off_design : tuple of OffDesignCheck
    notes : tuple of str
        What the pipeline did and found (fit, phase character, rule warnings).
    require_agreement : bool
        Whether the steps' verdicts require the agreement with the linear model too.
    """

    vehicle: Vehicle
    convention: str
    speed: float
    rule: str
    specification: Mapping[str, float | None]
    analysis: ModelAnalysis
    fit: IPDTFit
    tuning: TuningResult
    margins: Mapping[str, Margins]
    saturation: float | None
    rate_limit: float | None
    actuator_time_constant: float
    include_actuator_in_fit: bool
    dt: float
    tolerance: float
    jacobian_error: float | None
    steps: tuple[StepVerification, ...]
    off_design: tuple[OffDesignCheck, ...] = ()
    notes: tuple[str, ...] = field(default=())
    require_agreement: bool = False

    @property
    def gains(self) -> ControllerGains:
        """The controller gains."""
        return self.tuning.gains

    @property
    def stable(self) -> bool:
        """The simulated loop (linear model with actuator lag) is stable, exact delay."""
        return self.margins["linear_model_with_actuator"].stable

    @property
    def verified(self) -> bool:
        """Stable, and at the design speed every step passes
        (:attr:`StepVerification.passes`, :data:`CRITERIA`)."""
        return self.stable and all(s.passes for s in self.steps)

    def summary(self) -> list[str]:
        """The closing note: design, margins, one line per step with its metrics."""
        g, m = self.gains, self.margins["linear_model_with_actuator"]
        spec = ", ".join(f"{k} = {v:g}" for k, v in self.specification.items() if v is not None)
        lines = [
            f"{self.vehicle.name} ({self.convention}, u0 = {self.speed:g} m/s), rule "
            f"{self.rule!r}{' (' + spec + ')' if spec else ''}: kp = {g.kp:.4g} rad/m, "
            f"ki = {g.ki:.4g} rad/(m s), kd = {g.kd:.4g} rad s/m on the "
            + (
                "paper's printed IPDT (eq. 18)"
                if self.fit.method == "paper"
                else f"{'nominal' if self.fit.method == 'ramp-asymptote' else self.fit.method}"
                " IPDT"
            )
            + f" K = {self.fit.gain:.4g} m/(s rad), d = {self.fit.dead_time:.4g} s",
            f"full linear model with actuator: GM = {_num(m.gain_margin)}, PM = "
            f"{_num(m.phase_margin_deg)} deg, "
            f"{'stable' if m.stable else 'UNSTABLE'}",
        ]
        for s in self.steps:
            lines.append(s.verdict + "; " + _metric_text(s))
        for c in self.off_design:
            lines.append(
                f"off-design u0 = {c.speed:g} m/s: GM = {_num(c.margins.gain_margin)}, PM = "
                f"{_num(c.margins.phase_margin_deg)} deg, "
                f"{'verified' if c.verified else 'NOT verified'}"
            )
        lines.append(criteria_text(self.tolerance, self.require_agreement))
        lines.append("VERIFIED" if self.verified else "NOT VERIFIED")
        return lines

    def to_dict(self, include_series: bool = False) -> dict[str, Any]:
        """JSON-ready dictionary (no NaN or Inf); the time series only if asked for."""
        return json_safe(
            {
                "vehicle": self.vehicle.summary(),
                "convention": self.convention,
                "speed": self.speed,
                "rule": self.rule,
                "citation": RULES[self.rule].citation,
                "specification": dict(self.specification),
                "model": self.analysis.to_dict(),
                "ipdt_fit": self.fit.to_dict(),
                "include_actuator_in_fit": self.include_actuator_in_fit,
                "tuning": self.tuning.to_dict(),
                "margins": {k: v.to_dict() for k, v in self.margins.items()},
                "saturation_deg": None
                if self.saturation is None
                else json_degrees(self.saturation),
                "rate_limit_deg_s": None
                if self.rate_limit is None
                else json_degrees(self.rate_limit),
                "actuator_time_constant": self.actuator_time_constant,
                "dt": self.dt,
                "tolerance": self.tolerance,
                "criteria": list(CRITERIA),
                "require_agreement": self.require_agreement,
                "deviation_measure": "max |z_nonlinear - z_linear| / step, same actuator",
                "jacobian_error": self.jacobian_error,
                "stable": self.stable,
                "verified": self.verified,
                "steps": [s.to_dict(include_series) for s in self.steps],
                "off_design": [c.to_dict(include_series) for c in self.off_design],
                "notes": list(self.notes),
                "summary": self.summary(),
            }
        )


@dataclass(frozen=True)
class PaperDesignVerification:
    """Kadam & Tiwari's Table II designs verified on vehicles (:func:`verify_paper_designs`).

    Attributes
    ----------
    gain_margins : tuple of float
        The Am of Table II [-].
    results : tuple of VerificationResult
        One per (vehicle, convention) case and Am, case-major.
    """

    gain_margins: tuple[float, ...]
    results: tuple[VerificationResult, ...]

    def rows(self) -> list[dict[str, Any]]:
        """One flat, JSON-ready row per (vehicle, Am, step): gains, margins, metrics."""
        out = []
        for res in self.results:
            m = res.margins["linear_model_with_actuator"]
            for s in res.steps:
                lin, nl = s.linear_metrics, s.nonlinear_metrics
                out.append(
                    json_safe(
                        {
                            "vehicle": res.vehicle.name,
                            "convention": res.convention,
                            "gain_margin_requested": res.specification.get("gain_margin"),
                            "kp": res.gains.kp,
                            "kd": res.gains.kd,
                            "actuator_time_constant": res.actuator_time_constant,
                            "gain_margin_linear_model": m.gain_margin,
                            "phase_margin_deg_linear_model": m.phase_margin_deg,
                            "stable_linear_model": m.stable,
                            "step": s.step,
                            "t_end": s.t_end,
                            "settling_time_linear": lin.settling_time,
                            "settling_time_nonlinear": nl.settling_time,
                            "overshoot_percent_linear": lin.overshoot_percent,
                            "overshoot_percent_nonlinear": nl.overshoot_percent,
                            "peak_pitch_deg_linear": json_degrees(lin.peak_pitch),
                            "peak_pitch_deg_nonlinear": json_degrees(nl.peak_pitch),
                            "peak_stern_plane_deg_nonlinear": json_degrees(nl.peak_stern_plane),
                            "time_in_saturation_linear": lin.time_in_saturation,
                            "time_in_saturation_nonlinear": nl.time_in_saturation,
                            "steady_state_error_nonlinear": nl.steady_state_error,
                            "depth_deviation": s.depth_deviation,
                            "unlimited_deviation": s.unlimited_deviation,
                            "passes": s.passes,
                            "agrees": s.agrees,
                            "settled": s.settled,
                            "limit_cycle": s.limit_cycle,
                            "diverged": s.nonlinear.diverged,
                        }
                    )
                )
        return out

    def summary(self) -> list[str]:
        """The closing note: every result's :meth:`VerificationResult.summary`, their common
        criteria line (:func:`criteria_text`) once, at the end."""
        lines, criteria = [], []
        for res in self.results:
            *body, said, verdict = res.summary()  # ..., the criteria, VERIFIED or not
            lines += [*body, verdict]
            criteria = [said]
        return lines + criteria

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the rows and every verification (without series)."""
        return {
            "gain_margins": list(self.gain_margins),
            "rows": self.rows(),
            "verifications": [r.to_dict() for r in self.results],
        }


# ------------------------------------------------------------------------ the pipeline


@dataclass(frozen=True)
class _Loop:
    """The settings shared by every run of one verification."""

    gains: ControllerGains | CascadeGains
    settings: LoopSettings  # the vehicle's servo filled in
    tolerance: float
    require_agreement: bool = False

    @property
    def saturation(self) -> float:
        """The travel limit [rad], math.inf for none."""
        sat = self.settings.servo.travel_limit
        return math.inf if sat is None else sat


def _verify_step(
    loop: _Loop,
    linear: LinearModel,
    model: NonlinearModel,
    step: float,
    t_end: float,
) -> StepVerification:
    run = loop.settings.replace(t_end=t_end, reference=step)
    lin = simulate(linear, loop.gains, run)  # the vehicle's servo in both models
    unlimited = simulate(linear, loop.gains, run.replace(saturation=None))
    nl = simulate_nonlinear(model, loop.gains, run)
    n = min(lin.time.size, nl.time.size)
    m = min(n, unlimited.time.size)
    servo = run.servo
    limit, rate, tau = servo.travel_limit, servo.rate_limit, servo.time_constant
    return StepVerification(
        step=step,
        speed=model.speed,
        t_end=t_end,
        tolerance=loop.tolerance,
        saturation=limit,
        linear=lin,
        linear_unlimited=unlimited,
        nonlinear=nl,
        linear_metrics=_metrics_of(lin, limit, rate, tau),
        linear_unlimited_metrics=_metrics_of(unlimited, None, None, tau),
        nonlinear_metrics=_metrics_of(nl, limit, rate, tau),
        depth_deviation=float(np.max(np.abs(nl.depth[:n] - lin.depth[:n]))) / step,
        unlimited_deviation=float(np.max(np.abs(nl.depth[:m] - unlimited.depth[:m]))) / step,
        stern_plane_deviation=float(np.max(np.abs(nl.stern_plane[:n] - lin.stern_plane[:n]))),
        pitch_deviation=float(np.max(np.abs(nl.pitch[:n] - pitch_angle(lin)[:n]))),
        final_saturation_time=None
        if limit is None
        else saturation_time(
            nl.time, nl.stern_plane_command, limit, start_time=nl.time[0] + 0.75 * t_end
        ),
        messages=tuple(
            [f"linear: {msg}" for msg in lin.messages]
            + [f"nonlinear: {msg}" for msg in nl.messages]
        ),
        require_agreement=loop.require_agreement,
    )


def _verify_steps(
    loop: _Loop,
    linear: LinearModel,
    model: NonlinearModel,
    steps: tuple[float, ...],
    t_end: float | None,
    gain: float,
    dead_time: float,
    say: Progress,
) -> tuple[StepVerification, ...]:
    out = []
    for step in steps:
        say(f"simulate: {step:g} m step at u0 = {model.speed:g} m/s, linear and nonlinear")
        if t_end is not None:
            out.append(_verify_step(loop, linear, model, step, t_end))
            continue
        t = _default_t_end(gain, dead_time, loop.gains, step, loop.saturation, model.speed)
        t = math.ceil(t / 10.0) * 10.0
        for _ in range(_EXTENSIONS + 1):
            sv = _verify_step(loop, linear, model, step, t)
            if sv.settled or sv.linear.diverged or sv.nonlinear.diverged:
                break
            t *= 2.0
        out.append(sv)
    return tuple(out)


def run_verification(
    vehicle: Vehicle | str,
    rule: str,
    *,
    convention: str | None = None,
    speed: float | None = None,
    gain_margin: float | None = None,
    phase_margin: float | None = None,
    closed_loop_time_constant: float | None = None,
    fit_method: str = "ramp-asymptote",
    include_actuator_in_fit: bool = True,
    steps: Sequence[float] = DEFAULT_STEPS,
    t_end: float | None = None,
    settings: LoopSettings | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    require_agreement: bool = False,
    speeds: Sequence[float] | None = None,
    progress: Progress | None = None,
    **changes: Any,
) -> VerificationResult:
    """Design a depth autopilot with an IPDT rule and verify it on the linear and nonlinear
    models (see the module docstring).

    Parameters
    ----------
    vehicle : Vehicle or str
        A vehicle, preset name or TOML path.
    rule : str
        Tuning rule, one of :func:`auvdepth.design.tuning.rule_names`.
    convention : str, optional
        Model convention (default: the vehicle's; ``'paper'`` for ``kadam-tiwari``).
    speed : float, optional
        Design speed u0 [m/s], > 0 (default: the vehicle's).
    gain_margin : float, optional
        Am [-] for the rules that take one (``'paper'``, ``'gain-margin'``).
    phase_margin : float, optional
        Phase margin [rad] for ``'gain-margin'``.
    closed_loop_time_constant : float, optional
        tau_c [s] for the SIMC rules.
    fit_method : str
        IPDT identification, one of :data:`auvdepth.models.ipdt.IDENTIFICATION_METHODS`
        (``'paper'``: the printed K = 1.47, d = 0.5 s, i.e. the Table II gains).
    include_actuator_in_fit : bool
        Fit the IPDT to the stern-plane command -> depth response through the actuator lag
        (default; the lag adds its time constant to the ramp-asymptote dead time), or to
        the vehicle alone as :func:`auvdepth.studies.paper.run_paper_study` does.
    steps : sequence of float
        Depth changes to verify [m], each > 0 (default 1 m and 20 m).
    t_end : float, optional
        Length of every run [s]. Default: per step, twice the sum of the IPDT dead time,
        the settling estimate 4 (1 + K kd)/(K kp) and the saturated travel
        step / min(K limit, u0), at least 60 s, doubled (up to twice) while a run has not
        settled within three quarters of it.
    settings : LoopSettings, optional
        The runs (:class:`~auvdepth.simulation.inputs.LoopSettings`), the same for the
        linear and the nonlinear model: dt (the controller sample time and the
        integration step; default 0.02 s), the servo (``'vehicle'`` fields, the default,
        take the vehicle's: its travel limit, lag and ``actuator_limit_on``), the
        derivative, anti-windup and extra delay. Its ``reference`` and ``t_end`` are
        replaced by each step and ``t_end``.
    tolerance : float
        Agreement tolerance on max |z_nl - z_lin| / step [-] (default 0.02): reported.
    require_agreement : bool
        Make the agreement a criterion of the verdict too (default: reported only; the
        criteria are :data:`CRITERIA`).
    speeds : sequence of float, optional
        Other speeds [m/s] to check the same gains at (off-design).
    progress : callable, optional
        Called with one line per stage.
    **changes
        Fields of :class:`~auvdepth.simulation.inputs.LoopSettings` replacing those of
        ``settings`` (``dt=0.01``, ``saturation=None``, ...).

    Returns
    -------
    VerificationResult

    Raises
    ------
    InputError
        Unknown rule, fit method or convention; speed, steps, dt, t_end or tolerance out of
        range; a specification the rule does not take or needs.
    ModelError
        The vehicle is open-loop unstable or has no single integrator (IPDT inapplicable),
        or the IPDT fit fails.
    VehicleFileError
        Unknown preset.
    InfeasibleSpecificationError
        A phase margin the rule cannot meet.

    Notes
    -----
    Kadam & Tiwari eqs. (14)-(21): model, IPDT approximation (eq. 18), PD rule (eqs.
    20-21); the paper verifies its designs on the IPDT model only (Figs. 3-7).

    Examples
    --------
    >>> res = run_verification("kadam-tiwari", "paper", gain_margin=2.0, fit_method="paper",
    ...                        steps=(1.0,), t_end=60.0)
    >>> round(res.gains.kp, 4), res.steps[0].agrees, res.steps[0].depth_deviation < 1e-4
    (0.2236, True, True)
    """
    say = progress or (lambda _msg: None)
    base = LoopSettings(dt=0.02) if settings is None else settings
    if "t_end" in changes or "reference" in changes:
        raise InputError("give t_end= (default: per step) and steps=, not a loop t_end/reference")
    u0, step_list, t_end, tolerance, off = _check_inputs(
        rule, speed, steps, t_end, fit_method, tolerance, speeds
    )
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    run = LoopSettings.of(base, changes).with_servo(veh.servo)
    if t_end is not None:
        run = run.replace(t_end=t_end)  # checks dt <= t_end and the sample count
    dt, servo = run.dt, run.servo
    sat = math.inf if servo.travel_limit is None else servo.travel_limit
    rate_limit, tau = servo.rate_limit, servo.time_constant

    say("model: linear depth-plane model, transfer function, stability and phase")
    analysis = analyse_model(veh, convention, u0)
    _refuse_unsuitable(analysis)
    conv, u0 = analysis.model.convention, analysis.model.speed
    tf = analysis.transfer_function
    tf_act = with_lag(tf, tau, "actuator lag")
    notes: list[str] = []

    say(f"identify: IPDT model ({fit_method})")
    fit = identify(tf_act if include_actuator_in_fit else tf, fit_method)
    notes.extend(fit.notes)
    if include_actuator_in_fit and tau > 0.0 and fit_method != "paper":
        notes.append(
            f"the IPDT model is fitted through the actuator lag {tau:g} s (stern-plane "
            "command -> depth), which is part of the loop"
        )
    phase = _phase_note(analysis, fit)
    if phase:
        notes.append(phase)

    say(f"tune: rule {rule!r}")
    spec: dict[str, float | None] = {
        "gain_margin": gain_margin,
        "phase_margin": phase_margin,
        "closed_loop_time_constant": closed_loop_time_constant,
    }
    needed = [k for k in RULES[rule].required if spec[k] is None]
    if needed:
        raise InputError(
            f"rule {rule!r} needs {needed[0]} (e.g. gain_margin=2; CLI --gain-margin 2)"
        )
    tuning = tune(rule, fit.model, **{k: v for k, v in spec.items() if v is not None})
    notes.extend(f"tuning: {w}" for w in tuning.warnings)
    gains = tuning.gains

    say("margins: exact-delay margins on the full linear model")
    margins = {
        "ipdt": tuning.achieved,
        "linear_model": stability_margins(tf, gains),
        "linear_model_with_actuator": stability_margins(tf_act, gains),
    }
    loop = _Loop(gains, run, tolerance, bool(require_agreement))
    model = build_nonlinear_model(veh, conv, u0)
    jac = _jacobian_error(model, analysis)
    step_runs = _verify_steps(
        loop, analysis.model, model, step_list, t_end, fit.gain, fit.dead_time, say
    )

    checks = []
    for u in off:
        say(f"off-design: the same gains at u0 = {u:g} m/s")
        a_u = analyse_model(veh, conv, u)
        model_u = build_nonlinear_model(veh, conv, u)
        k_u = a_u.integrator_gain
        k_u = fit.gain if k_u is None or k_u <= 0.0 else k_u
        checks.append(
            OffDesignCheck(
                speed=u,
                open_loop_stable=a_u.open_loop_stable,
                minimum_phase=a_u.minimum_phase,
                margins=stability_margins(
                    with_lag(a_u.transfer_function, tau, "actuator lag"), gains
                ),
                jacobian_error=_jacobian_error(model_u, a_u),
                steps=_verify_steps(
                    loop, a_u.model, model_u, step_list, t_end, k_u, fit.dead_time, say
                ),
                notes=a_u.warnings,
            )
        )
    return VerificationResult(
        vehicle=veh,
        convention=conv,
        speed=u0,
        rule=rule,
        specification=dict(tuning.specification),
        analysis=analysis,
        fit=fit,
        tuning=tuning,
        margins=margins,
        saturation=None if math.isinf(sat) else sat,
        rate_limit=rate_limit,
        actuator_time_constant=tau,
        include_actuator_in_fit=include_actuator_in_fit,
        dt=dt,
        tolerance=tolerance,
        jacobian_error=jac,
        steps=step_runs,
        off_design=tuple(checks),
        notes=tuple(notes),
        require_agreement=bool(require_agreement),
    )


# ------------------------------------------------------------------------------ cascade


#: Length of a cascade's verification runs when no t_end is given [s].
CASCADE_T_END = 300.0


@dataclass(frozen=True)
class CascadeVerification:
    """A cascade autopilot (:mod:`auvdepth.design.cascade`) verified on the full linear and
    the nonlinear vehicle: the design, and one :class:`StepVerification` per depth change.

    ``verified``: the closed loop is stable (exact delay, at the stern plane) and every step
    passes (:attr:`StepVerification.passes`, :data:`CRITERIA`: settled, no sustained limit
    cycle at the travel limit; the agreement with the linear model reported beside it).
    """

    vehicle: Vehicle
    design: Any  # CascadeDesign
    steps: tuple[StepVerification, ...]
    require_agreement: bool = False

    @property
    def verified(self) -> bool:
        """Stable, and every step passes."""
        return self.design.margins.stable and all(s.passes for s in self.steps)

    def summary(self) -> list[str]:
        """The design, its margins at the stern plane, one line per step."""
        g, m = self.design.gains, self.design.margins.stern_plane
        lines = [
            f"{self.vehicle.name}: cascade, outer kp = {g.outer.kp:.4g} rad/m, kd = "
            f"{g.outer.kd:.4g} rad s/m; inner kp = {g.inner.kp:.4g}, kd = {g.inner.kd:.4g} s "
            f"on q ({self.design.inner_rule} / {self.design.outer_rule})",
            f"at the stern plane: GM = {_num(m.gain_margin)}, PM = {_num(m.phase_margin_deg)} "
            f"deg, delay margin {_num(m.delay_margin)} s, Ms {_num(m.max_sensitivity)}, "
            f"{'stable' if m.stable else 'UNSTABLE'}",
        ]
        lines += [s.verdict + "; " + _metric_text(s) for s in self.steps]
        tolerance = self.steps[0].tolerance if self.steps else DEFAULT_TOLERANCE
        lines.append(criteria_text(tolerance, self.require_agreement))
        lines.append("VERIFIED" if self.verified else "NOT VERIFIED")
        return lines

    def to_dict(self, include_series: bool = False) -> dict[str, Any]:
        """JSON-ready: the design and the steps."""
        return json_safe(
            {
                "vehicle": self.vehicle.name,
                "structure": "cascade",
                "design": self.design.to_dict(),
                "steps": [s.to_dict(include_series) for s in self.steps],
                "criteria": list(CRITERIA),
                "require_agreement": self.require_agreement,
                "deviation_measure": "max |z_nonlinear - z_linear| / step, same actuator",
                "stable": bool(self.design.margins.stable),
                "verified": self.verified,
            }
        )


def run_cascade_verification(
    vehicle: Vehicle | str,
    design: Any,
    *,
    steps: Sequence[float] = DEFAULT_STEPS,
    t_end: float | None = None,
    settings: LoopSettings | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    require_agreement: bool = False,
    convention: str | None = None,
    speed: float | None = None,
    progress: Progress | None = None,
) -> CascadeVerification:
    """Verify a cascade design on the vehicle's linear and nonlinear models.

    Parameters
    ----------
    vehicle : Vehicle or str
    design : CascadeDesign
        From :func:`auvdepth.design.cascade.design_cascade` on this vehicle's linear model.
    steps : sequence of float
        Depth changes [m], each > 0.
    t_end : float, optional
        Length of every run [s] (default :data:`CASCADE_T_END`).
    settings : LoopSettings, optional
        As for :func:`run_verification` (default dt 0.02 s, the vehicle's servo).
    tolerance : float
        Agreement tolerance on max |z_nl - z_lin| / step [-]: reported.
    require_agreement : bool
        Make the agreement a criterion of the verdict too (default: reported only).
    convention, speed
        Of the models (default: the vehicle's).
    progress : callable, optional
        Called with one line per step.
    """
    say = progress or (lambda _msg: None)
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    _, step_list, t_end, tolerance, _ = _check_inputs(
        "paper", speed, steps, t_end, "ramp-asymptote", tolerance, None
    )
    run = (LoopSettings(dt=0.02) if settings is None else settings).with_servo(veh.servo)
    t = CASCADE_T_END if t_end is None else t_end
    loop = _Loop(design.gains, run.replace(t_end=t), tolerance, bool(require_agreement))
    analysis = analyse_model(veh, convention, speed)
    model = build_nonlinear_model(veh, analysis.model.convention, analysis.model.speed)
    out = []
    for step in step_list:
        say(f"simulate: cascade, {step:g} m step, linear and nonlinear")
        out.append(_verify_step(loop, analysis.model, model, step, t))
    return CascadeVerification(veh, design, tuple(out), bool(require_agreement))


# ----------------------------------------------------------------------- Table II designs


def verify_paper_designs(
    cases: Sequence[tuple[str, str | None]] = PAPER_DESIGN_CASES,
    gain_margins: Sequence[float] = (1.0, 2.0, 3.0),
    *,
    fit_method: str = "paper",
    steps: Sequence[float] = DEFAULT_STEPS,
    dt: float = 0.02,
    tolerance: float = DEFAULT_TOLERANCE,
    require_agreement: bool = False,
    progress: Progress | None = None,
) -> PaperDesignVerification:
    """Verify Kadam & Tiwari's Table II designs (rule ``'paper'``) on vehicles.

    Parameters
    ----------
    cases : sequence of (vehicle, convention)
        Default: the paper's vehicle with its printed equations (``'paper'``) and the
        DSRV preset with the physically consistent ``'nondimensional'`` convention and
        DSRV.py's 1 s actuator lag.
    gain_margins : sequence of float
        Am of Table II [-].
    fit_method : str
        ``'paper'`` (default): the printed IPDT model K = 1.47, d = 0.5 s, so the gains are
        Table II's; another method re-tunes the rule on each vehicle's own fit.
    steps, dt, tolerance, require_agreement, progress
        As for :func:`run_verification`.

    Returns
    -------
    PaperDesignVerification

    Notes
    -----
    Kadam & Tiwari eqs. (20)-(21) and Table II; the paper simulates the designs on the
    IPDT model (Figs. 3-4) only.
    """
    say = progress or (lambda _msg: None)
    results = []
    for name, conv in cases:
        for am in gain_margins:
            say(f"paper design Am = {am:g} on {name} ({conv or 'default convention'})")
            results.append(
                run_verification(
                    name,
                    "paper",
                    convention=conv,
                    gain_margin=am,
                    fit_method=fit_method,
                    steps=steps,
                    dt=dt,
                    tolerance=tolerance,
                    require_agreement=require_agreement,
                )
            )
    return PaperDesignVerification(tuple(float(a) for a in gain_margins), tuple(results))
