"""The checks and measures behind :func:`auvdepth.studies.verify.run_verification` (pure
functions).

Input validation, the refusal of vehicles an IPDT model cannot describe, the note on a
non-minimum-phase response, the consistency of the nonlinear model's Jacobian with the
linear model, the actuator lag in the transfer function, the default run length, and the
metrics of a run with their one-line text. :mod:`auvdepth.studies.verify` runs the pipeline and
holds the results; every name here is re-exported from it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from auvdepth.analysis.model import ModelAnalysis
from auvdepth.design.tuning import RULES, rule_names
from auvdepth.errors import InputError, ModelError
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import IDENTIFICATION_METHODS, IPDTFit
from auvdepth.models.nonlinear import NonlinearModel
from auvdepth.models.transfer import TransferFunctionModel
from auvdepth.models.trim import find_trim, jacobian_at_trim
from auvdepth.simulation.linear import SimulationResult
from auvdepth.simulation.nonlinear import NonlinearMetrics, NonlinearResult, manoeuvre_metrics
from auvdepth.validation import finite, positive

if TYPE_CHECKING:
    from auvdepth.studies.verify_results import StepVerification

_MIN_T_END = 60.0  # [s]

FloatArray = NDArray[np.float64]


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


def _pitch(res: SimulationResult) -> FloatArray:
    return res.pitch if res.pitch is not None else np.zeros_like(res.time)


def _num(x: float | None, digits: int = 4) -> str:
    if x is None or math.isnan(x):
        return "-"
    return "inf" if math.isinf(x) else f"{x:.{digits}g}"


def _pair_text(a: float | None, b: float | None) -> str:
    return f"{_num(a, 3)} / {_num(b, 3)}"


def _metric_text(s: StepVerification) -> str:
    lin, nl = s.linear_metrics, s.nonlinear_metrics

    def pair(a: float | None, b: float | None, unit: str) -> str:
        return _pair_text(a, b) + unit

    deg = math.degrees
    return (
        "linear / nonlinear: settling "
        + pair(lin.settling_time, nl.settling_time, " s")
        + ", overshoot "
        + pair(lin.overshoot_percent, nl.overshoot_percent, " %")
        + ", peak pitch "
        + pair(deg(lin.peak_pitch), deg(nl.peak_pitch), " deg")
        + ", time in saturation "
        + pair(lin.time_in_saturation, nl.time_in_saturation, " s")
    )


# ------------------------------------------------------------------------------ checks


def _check_inputs(
    rule: str,
    speed: float | None,
    steps: Sequence[float],
    dt: float,
    t_end: float | None,
    fit_method: str,
    tolerance: float,
    speeds: Sequence[float] | None,
) -> tuple[float | None, tuple[float, ...], float, float | None, float, tuple[float, ...]]:
    if not isinstance(rule, str) or rule not in RULES:
        raise InputError(f"unknown tuning rule {rule!r}; available: {', '.join(rule_names())}")
    if fit_method not in IDENTIFICATION_METHODS:
        raise InputError(
            f"unknown fit method {fit_method!r}; choose one of: "
            f"{', '.join(IDENTIFICATION_METHODS)}"
        )

    def check_speed(name: str, u: float) -> float:
        u = finite(name, u)
        if u <= 0.0:
            raise InputError(
                f"{name} must be > 0 m/s (the model is linearised about forward motion), got {u:g}"
            )
        return u

    u0 = None if speed is None else check_speed("speed", speed)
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
                f"each step must be a depth change > 0 m (a dive from z = 0), got {s:g}"
            )
    dt = positive("dt", dt, "the sample time must be positive [s]")
    if t_end is not None:
        t_end = positive("t_end", t_end, "the simulation end time must be positive [s]")
        if dt > t_end:
            raise InputError(f"dt = {dt:g} s is longer than t_end = {t_end:g} s")
    tolerance = positive("tolerance", tolerance, "give it as a fraction of the step, e.g. 0.02")
    off = tuple(check_speed("off-design speed", u) for u in (speeds or ()))
    return u0, step_list, dt, t_end, tolerance, off


def _with_actuator(tf: TransferFunctionModel, tau: float) -> TransferFunctionModel:
    """Z/delta_command: the depth transfer function behind a first-order lag 1/(tau s + 1)."""
    if tau <= 0.0:
        return tf
    return TransferFunctionModel(
        tf.num,
        np.asarray(np.polymul(tf.den, [tau, 1.0]), dtype=np.float64),
        tf.input_delay,
        label=f"{tf.label} with actuator lag {tau:g} s".strip(),
    )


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
            "design the depth loop on the stabilised vehicle"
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
    gain: float, dead_time: float, gains: ControllerGains, step: float, sat: float, speed: float
) -> float:
    """A run long enough to settle: twice the dead time, the closed-loop settling estimate
    4 (1 + K kd)/(K kp) of PD on K/s, and the saturated travel step / min(K sat, u0)."""
    settle = 4.0 * (1.0 + gain * max(gains.kd, 0.0)) / (gain * gains.kp) if gains.kp > 0 else 300.0
    rate = min(gain * sat, speed) if math.isfinite(sat) else speed
    return max(_MIN_T_END, 2.0 * (dead_time + settle + step / rate))
