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
   (:func:`auvdepth.models.nonlinear.simulate_nonlinear`) with the same controller and actuator
   (travel limit, rate limit, lag), and the linear model without the travel and rate
   limits; their metrics side by side and a verdict;
6. optionally the same at other speeds (off-design).

The verdict measure is the largest depth difference relative to the step,
max_k |z_nl(t_k) - z_lin(t_k)| / step, against a tolerance (default 2 %, the settling
band: within it, the linear run's 2 % settling time carries over to the vehicle). Both runs
have the same actuator, so the difference is the vehicle's own nonlinearity (full
kinematics, sin(theta) restoring moment, drag); what the actuator limits do is shown by
the difference to the unlimited linear run.

:func:`verify_paper_designs` verifies Kadam & Tiwari's Table II designs on the paper's
vehicle and on the DSRV preset. :func:`write_verification` writes ``verification.json``,
``figures/`` and a self-contained ``verification.html`` (:mod:`auvdepth.report.verify`);
the checks and measures the pipeline uses are in :mod:`auvdepth.studies.verify_checks`. Every name
of both that this module held before they moved is re-exported here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvdepth.analysis.frequency import stability_margins
from auvdepth.analysis.model import analyse_model
from auvdepth.design.tuning import RULES, tune
from auvdepth.design.tuning import rule_names as rule_names  # re-exported
from auvdepth.errors import InputError
from auvdepth.errors import ModelError as ModelError  # re-exported
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import IDENTIFICATION_METHODS as IDENTIFICATION_METHODS  # re-exported
from auvdepth.models.ipdt import identify
from auvdepth.models.linear import LinearModel
from auvdepth.models.nonlinear import NonlinearModel, build_nonlinear_model
from auvdepth.models.transfer import TransferFunctionModel as TransferFunctionModel  # re-exported
from auvdepth.models.trim import find_trim as find_trim  # re-exported
from auvdepth.models.trim import jacobian_at_trim as jacobian_at_trim  # re-exported
from auvdepth.models.vehicle import Vehicle, load_vehicle
from auvdepth.report.verify import _html as _html  # re-exported
from auvdepth.report.verify import _margin_row as _margin_row  # re-exported
from auvdepth.report.verify import _metrics_rows as _metrics_rows  # re-exported
from auvdepth.report.verify import _stem as _stem  # re-exported
from auvdepth.report.verify import _write_series as _write_series  # re-exported
from auvdepth.report.verify import figure_verification, write_verification
from auvdepth.simulation.linear import simulate
from auvdepth.simulation.nonlinear import manoeuvre_metrics as manoeuvre_metrics  # re-exported
from auvdepth.simulation.nonlinear import simulate_nonlinear
from auvdepth.studies.verify_checks import _MIN_T_END as _MIN_T_END  # re-exported
from auvdepth.studies.verify_checks import FloatArray as FloatArray  # re-exported
from auvdepth.studies.verify_checks import (
    _check_inputs,
    _default_t_end,
    _jacobian_error,
    _metrics_of,
    _phase_note,
    _pitch,
    _refuse_unsuitable,
    _with_actuator,
)
from auvdepth.studies.verify_checks import _pair_text as _pair_text  # re-exported
from auvdepth.studies.verify_results import (
    OffDesignCheck,
    PaperDesignVerification,
    StepVerification,
    VerificationResult,
)
from auvdepth.validation import finite, positive

__all__ = [
    "DEFAULT_STEPS",
    "DEFAULT_TOLERANCE",
    "PAPER_DESIGN_CASES",
    "OffDesignCheck",
    "PaperDesignVerification",
    "StepVerification",
    "VerificationResult",
    "figure_verification",
    "run_verification",
    "verify_paper_designs",
    "write_verification",
]

#: Depth changes verified by default: a small and a large one [m].
DEFAULT_STEPS: tuple[float, ...] = (1.0, 20.0)
#: Largest depth difference nonlinear vs linear, relative to the step, that agrees [-].
DEFAULT_TOLERANCE: float = 0.02
#: (vehicle, convention) pairs of :func:`verify_paper_designs`.
PAPER_DESIGN_CASES: tuple[tuple[str, str], ...] = (
    ("kadam-tiwari", "paper"),
    ("dsrv", "nondimensional"),
)
_EXTENSIONS = 2  # doublings of the default t_end while a run has not settled

Progress = Callable[[str], None]


# ------------------------------------------------------------------------ the pipeline


@dataclass(frozen=True)
class _Loop:
    """The settings shared by every run of one verification."""

    gains: ControllerGains
    dt: float
    saturation: float  # math.inf for none
    rate_limit: float | None
    tau: float
    tolerance: float


def _verify_step(
    loop: _Loop,
    linear: LinearModel,
    model: NonlinearModel,
    step: float,
    t_end: float,
) -> StepVerification:
    sat = loop.saturation
    kw: dict[str, Any] = {
        "t_end": t_end,
        "dt": loop.dt,
        "reference": step,
        "actuator_time_constant": loop.tau,
    }
    lin = simulate(
        linear,
        loop.gains,
        saturation=None if math.isinf(sat) else sat,
        rate_limit=loop.rate_limit,
        anti_windup="conditional",  # simulate_nonlinear's law
        **kw,
    )
    unlimited = simulate(linear, loop.gains, saturation=None, **kw)
    nl = simulate_nonlinear(model, loop.gains, saturation=sat, rate_limit=loop.rate_limit, **kw)
    n = min(lin.time.size, nl.time.size)
    m = min(n, unlimited.time.size)
    limit = None if math.isinf(sat) else sat
    return StepVerification(
        step=step,
        speed=model.speed,
        t_end=t_end,
        tolerance=loop.tolerance,
        saturation=limit,
        linear=lin,
        linear_unlimited=unlimited,
        nonlinear=nl,
        linear_metrics=_metrics_of(lin, limit, loop.rate_limit, loop.tau),
        linear_unlimited_metrics=_metrics_of(unlimited, None, None, loop.tau),
        nonlinear_metrics=_metrics_of(nl, limit, loop.rate_limit, loop.tau),
        depth_deviation=float(np.max(np.abs(nl.depth[:n] - lin.depth[:n]))) / step,
        unlimited_deviation=float(np.max(np.abs(nl.depth[:m] - unlimited.depth[:m]))) / step,
        stern_plane_deviation=float(np.max(np.abs(nl.stern_plane[:n] - lin.stern_plane[:n]))),
        pitch_deviation=float(np.max(np.abs(nl.pitch[:n] - _pitch(lin)[:n]))),
        messages=tuple(
            [f"linear: {msg}" for msg in lin.messages]
            + [f"nonlinear: {msg}" for msg in nl.messages]
        ),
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
    dt: float = 0.02,
    saturation: float | None = None,
    rate_limit: float | None = None,
    actuator_time_constant: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    speeds: Sequence[float] | None = None,
    progress: Progress | None = None,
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
    dt : float
        Controller sample time and integration step [s], > 0.
    saturation : float, optional
        Stern-plane travel limit [rad] (default: the vehicle's; ``math.inf``: none).
    rate_limit : float, optional
        Stern-plane rate limit [rad/s]; None for none.
    actuator_time_constant : float, optional
        First-order actuator lag [s] (default: the vehicle's).
    tolerance : float
        Agreement tolerance on max |z_nl - z_lin| / step [-] (default 0.02).
    speeds : sequence of float, optional
        Other speeds [m/s] to check the same gains at (off-design).
    progress : callable, optional
        Called with one line per stage.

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
    u0, step_list, dt, t_end, tolerance, off = _check_inputs(
        rule, speed, steps, dt, t_end, fit_method, tolerance, speeds
    )
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    if saturation is None:
        sat = veh.stern_plane_limit
    elif isinstance(saturation, (int, float)) and saturation == math.inf:
        sat = math.inf
    else:
        sat = positive("saturation", saturation, "give the travel limit in rad, math.inf for none")
    if rate_limit is not None:
        rate_limit = positive("rate_limit", rate_limit, "give it in rad/s, or None for none")
    tau = veh.actuator_time_constant if actuator_time_constant is None else actuator_time_constant
    tau = finite("actuator_time_constant", tau)
    if tau < 0.0:
        raise InputError(f"actuator_time_constant must be >= 0 s, got {tau:g}")

    say("model: linear depth-plane model, transfer function, stability and phase")
    analysis = analyse_model(veh, convention, u0)
    _refuse_unsuitable(analysis)
    conv, u0 = analysis.model.convention, analysis.model.speed
    tf = analysis.transfer_function
    tf_act = _with_actuator(tf, tau)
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
        "linear_model": stability_margins(gains, tf),
        "linear_model_with_actuator": stability_margins(gains, tf_act),
    }
    loop = _Loop(gains, dt, sat, rate_limit, tau, tolerance)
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
                margins=stability_margins(gains, _with_actuator(a_u.transfer_function, tau)),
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
    )


# ----------------------------------------------------------------------- Table II designs


def verify_paper_designs(
    cases: Sequence[tuple[str, str | None]] = PAPER_DESIGN_CASES,
    gain_margins: Sequence[float] = (1.0, 2.0, 3.0),
    *,
    fit_method: str = "paper",
    steps: Sequence[float] = DEFAULT_STEPS,
    dt: float = 0.02,
    tolerance: float = DEFAULT_TOLERANCE,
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
    steps, dt, tolerance, progress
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
                )
            )
    return PaperDesignVerification(tuple(float(a) for a in gain_margins), tuple(results))
