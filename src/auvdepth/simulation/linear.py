"""Closed-loop, sampled-data time simulation of the depth loop.

The loop is the one Kadam & Tiwari simulate (Figs. 3, 4, 6, 7): a parallel P/PI/PD/PID
controller acting on the depth error, a stern-plane actuator, and either the IPDT
approximation K e^{-d s}/s (eq. (18)) or the full linear depth-plane model (eq. (14)),
optionally with an extra input delay.

Sampled-data model
------------------
The controller is evaluated at the samples t_k = k dt, and its output is held (zero-order
hold, ZOH) over [t_k, t_k + dt). The actuator is modelled at the same rate, so the applied
stern-plane angle is piecewise constant too. The rational part of the plant is discretised
exactly (the matrix exponential of the augmented matrix), and the input delay is a buffer of
past applied angles: a delay d = (n + f) dt with 0 < f < 1 is also exact (see
:func:`discretize_delayed_zoh`). Between samples nothing is approximated: at t_k the
simulated states equal the continuous-time states of the plant driven by the held input.

A load disturbance is added to the plant input after the actuator (input-referred, in
equivalent stern-plane angle [rad]); its response is precomputed exactly, also for ramps and
for steps between samples (superposition; the plant is linear).

All quantities are SI and radians; degrees appear only in CSV columns and ``*_deg`` names.

The per-sample law and the time loop are :mod:`auvdepth.simulation.loop` (shared with the
observer, nonlinear and batched simulators), the exact discretisation
:mod:`auvdepth.simulation.zoh`, the step metrics :mod:`auvdepth.simulation.metrics`, the commands,
load
disturbances and the validation of the settings :mod:`auvdepth.simulation.inputs`. The batched
version (many loops at once) is :func:`auvdepth.simulation.batch.simulate_batch`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from auvdepth.design.observer import DisturbanceObserver
from auvdepth.errors import InputError
from auvdepth.jit import check_backend
from auvdepth.models.actuator import DEFAULT_SERVO
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.simulation.inputs import (
    LoadDisturbance,
    LoopSettings,
    load_increments,
    setup_run,
)
from auvdepth.simulation.loop import (
    LINEAR,
    DiscretePlant,
    LoopCoefficients,
    run_loop,
    run_loop_compiled,
)
from auvdepth.simulation.metrics import (
    N_ACCUMULATORS,
    MetricSettings,
    last_change,
    metric_settings,
    metrics_finish,
    step_metrics,
    step_result,
)
from auvdepth.simulation.plants import Plant, as_state_space
from auvdepth.simulation.results import SimulationResult, readonly
from auvdepth.simulation.zoh import DelayedZOH, discretize_delayed_zoh
from auvdepth.validation import check_samples

__all__ = [
    "BACKENDS",
    "DEFAULT_SATURATION",
    "DiscreteObserver",
    "discretize_observer",
    "flag_saturation",
    "linear_plant",
    "loop_function",
    "loop_spectral_radius",
    "permanent_saturation",
    "run_record",
    "saturation_message",
    "simulate",
]

#: Default stern-plane travel limit, +-30 deg (:data:`~auvdepth.models.actuator.DEFAULT_SERVO`,
#: MSS DSRV.m's) [rad].
DEFAULT_SATURATION: float = float(DEFAULT_SERVO.travel_limit or math.inf)

#: Implementations of the loop (``'auto'`` takes numba when it is installed).
BACKENDS: dict[str, str] = {
    "numba": "the loop compiled by numba (optional extra auvdepth[fast]); equal results",
    "python": "the same functions interpreted",
}

FloatArray = NDArray[np.float64]
_EMPTY = np.zeros(0)
_MAX_STABILITY_STATES = 300


# --------------------------------------------------------------------------- plants


# --------------------------------------------------------------------------- results


# --------------------------------------------------------------------------- the loop


def loop_function(backend: str, hook: Any = None) -> Any:
    """:func:`~auvdepth.simulation.loop.run_loop`, compiled or interpreted per ``backend``
    (``'auto'``, ``'numba'`` or ``'python'``); a Python ``hook`` needs the interpreted one."""
    if backend == "numba" and hook is not None:
        raise InputError("backend 'numba' runs the built-in plants only; use backend='python'")
    if check_backend(backend, "python") == "python" or hook is not None:
        return run_loop
    return run_loop_compiled


def run_record(
    plant: DiscretePlant,
    c: LoopCoefficients,
    x0: FloatArray,
    reference: FloatArray,
    time: FloatArray,
    backend: str = "auto",
    hook: Any = None,
    metrics: tuple[MetricSettings, FloatArray] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None, bool, str, FloatArray | None]:
    """Run the loop of one lane and keep its record: (states, command, applied, pitch
    command (a cascade's theta_c, else None), diverged, backend used, metrics).

    ``metrics``: the settings and the (raw) command of the streamed METRIC_NAMES, returned
    as an array; None without them or for a diverged run (its metrics are those of its
    shorter record: :func:`~auvdepth.simulation.metrics.step_metrics`).
    """
    n, nx = reference.size, x0.size
    states, command, applied = np.zeros((1, n, nx)), np.zeros((1, n)), np.zeros((1, n))
    pitch = np.zeros((1 if c.cascade else 0, n))
    samples = np.zeros(1, dtype=np.int64)
    fn = loop_function(backend, hook)
    ms, raw = metrics or (MetricSettings(0, math.nan, 0.0, 0.02, math.inf), reference)
    acc = np.zeros((0 if metrics is None else N_ACCUMULATORS, 1))
    no_rows = np.zeros((0, n))
    with np.errstate(over="ignore", invalid="ignore"):
        fn(
            plant, c, reference, raw, time, ms, hook, x0.reshape(nx, 1),
            np.zeros((2, 1), dtype=np.int64), states, no_rows, command, applied, pitch, no_rows,
            acc, samples,
        )  # fmt: skip
    m = int(samples[0])
    used = "python" if fn is run_loop else "numba"
    theta_c = pitch[0, :m] if c.cascade else None
    values = metrics_finish(acc, ms, n, time)[0] if metrics and m == n else None
    return states[0, :m], command[0, :m], applied[0, :m], theta_c, m < n, used, values


def linear_plant(
    disc: DelayedZOH,
    output_index: int,
    load: FloatArray,
    bound: float,
    pitch_indices: tuple[int, int] = (-1, -1),
) -> DiscretePlant:
    """:class:`~auvdepth.simulation.loop.DiscretePlant` of one discretised linear plant
    (``pitch_indices``: its (theta, q) states, -1 for none)."""
    return DiscretePlant(
        LINEAR, output_index, *pitch_indices, np.array([disc.delay_steps]),
        np.array([disc.delay_fraction]),
        disc.dt, disc.phi[:, :, None].copy(), disc.gamma0[:, None].copy(),
        disc.gamma1[:, None].copy(), load, np.zeros((0, 0)), _EMPTY, bound,
    )  # fmt: skip


@dataclass(frozen=True)
class DiscreteObserver:
    """The disturbance observer at sample time dt (see :func:`discretize_observer`).

    ``coefficients`` are (e^{-dt/lambda}, weight of y_{k-1}, weight of y_k, 1/(K lambda),
    and the pole and the two input weights of Q e^{-ds} on the held applied angle);
    ``delay_steps`` the whole samples of the observer's delay.
    """

    coefficients: tuple[float, float, float, float, float, float, float]
    delay_steps: int
    delay_fraction: float


def discretize_observer(observer: DisturbanceObserver, dt: float) -> DiscreteObserver:
    """Discretise d_hat = Q(s) [(s/K) y - e^{-ds} a] for sample time ``dt`` [s].

    z = Q e^{-ds} a: a is held over each sample, so z is exact at the samples (delayed ZOH
    of 1/(lambda s + 1), fractional delays included). (s/K) Q y = (y - v)/(K lambda) with
    v = y/(lambda s + 1): v is updated from y_{k-1}, y_k as if y were linear between them
    (triangle hold), v_k = p v_{k-1} + (1 - p - b) y_{k-1} + b y_k with p = e^{-dt/lambda},
    b = 1 - (1 - p) lambda/dt; exact when y is piecewise linear, else second order in dt.
    """
    lam = observer.time_constant
    x = dt / lam
    one_minus = -math.expm1(-x)  # 1 - e^{-dt/lambda}
    slope = (x + math.expm1(-x)) / x if x > 1e-4 else x / 2.0 - x * x / 6.0 + x**3 / 24.0
    u = discretize_delayed_zoh([[-1.0 / lam]], [1.0 / lam], dt, observer.dead_time)
    coefficients = (
        1.0 - one_minus,
        one_minus - slope,
        slope,
        1.0 / (observer.gain * lam),
        float(u.phi[0, 0]),
        float(u.gamma0[0]),
        float(u.gamma1[0]),
    )
    return DiscreteObserver(coefficients, u.delay_steps, u.delay_fraction)


def loop_spectral_radius(
    disc: DelayedZOH, outputs: tuple[int, int, int], c: LoopCoefficients
) -> float | None:
    """Spectral radius of the linear sampled-data loop (limits inactive, r = 0, no load).

    ``outputs`` are the (z, theta, q) states (-1: none). State at t_k: x_k,
    a_{k-1} ... a_{k-M}, I_k (with integral action), D_{k-1}, s_{k-1}, with the observer
    v_{k-1}, y_{k-1}, z_k, and a cascade's inner integral J_k. None when the delay buffer
    makes the matrix larger than 300 (400 with the observer) states.
    """
    output_index, i_pitch, i_rate = outputs
    nx = disc.phi.shape[0]
    n, nq = disc.delay_steps, (c.ob_delay_steps if c.observer else 0)
    nb = max(n, nq) + 1
    ib, ii = nx, nx + nb
    has_integral = c.ki_dt != 0.0
    idd = ii + (1 if has_integral else 0)
    iv = idd + 2
    ij = iv + (3 if c.observer else 0)
    inner_integral = c.cascade and c.pitch_ki_dt != 0.0
    dim = ij + (1 if inner_integral else 0)
    if dim > _MAX_STABILITY_STATES + (100 if c.observer else 0):
        return None
    unit = np.eye(dim)
    y_row = unit[output_index]
    d_row = c.d_alpha * unit[idd] + c.d_gain * (-y_row - unit[idd + 1])
    u_row = -c.kp * y_row + d_row + (unit[ii] if has_integral else 0.0)
    if c.cascade:  # u_row is the pitch command
        ep_row = u_row - unit[i_pitch]
        u_row = c.pitch_kp * ep_row - c.pitch_kd * unit[i_rate]
        u_row = u_row + (unit[ij] if inner_integral else 0.0)
    if c.observer:
        v_row = c.ob_y_pole * unit[iv] + c.ob_y_prev * unit[iv + 1] + c.ob_y_now * y_row
        u_row = u_row - ((y_row - v_row) * c.ob_inv_gain_tc - unit[iv + 2])
    a_row = (1.0 - c.beta) * unit[ib] + c.beta * u_row

    def past(j: int) -> FloatArray:  # a_{k-j} in terms of the state at t_k
        return np.asarray(a_row if j == 0 else unit[ib + j - 1])

    m = np.zeros((dim, dim))
    m[:nx, :nx] = disc.phi
    m[:nx] += np.outer(disc.gamma0, past(n)) + np.outer(disc.gamma1, past(n + 1))
    m[ib] = a_row
    m[ib + 1 : ib + nb] = unit[ib : ib + nb - 1]
    if has_integral:
        m[ii] = unit[ii] - c.ki_dt * y_row
    if inner_integral:
        m[ij] = unit[ij] + c.pitch_ki_dt * ep_row
    m[idd] = d_row
    m[idd + 1] = -y_row
    if c.observer:
        m[iv] = v_row
        m[iv + 1] = y_row
        m[iv + 2] = c.ob_u_pole * unit[iv + 2] + c.ob_h0 * past(nq) + c.ob_h1 * past(nq + 1)
    return float(np.max(np.abs(np.linalg.eigvals(m))))


# --------------------------------------------------------------------------- public entry


def simulate(
    plant: Plant,
    gains: ControllerGains | CascadeGains,
    settings: LoopSettings | None = None,
    *,
    observer: DisturbanceObserver | None = None,
    saturation_window: float = 0.2,
    backend: Literal["auto", "numba", "python"] = "auto",
    **changes: Any,
) -> SimulationResult:
    """Simulate the sampled-data depth loop from rest at z = 0.

    Parameters
    ----------
    plant : IPDTModel, LinearModel, TransferFunctionModel or python-control LTI
        The IPDT model z' = K delta_s(t - d) (Kadam & Tiwari eq. (18)), the full linear
        depth-plane model (eq. (14)), or a strictly proper depth transfer function
        (eq. (15)) with its input delay.
    gains : ControllerGains or CascadeGains
        Parallel gains kp [rad/m], ki [rad/(m s)], kd [rad s/m] and the derivative filter
        time Tf [s] (Kadam & Tiwari eq. (19) is ki = 0, Tf = 0); or a cascade, whose inner
        pitch loop needs a plant with the pitch states (a :class:`LinearModel`).
    settings : LoopSettings, optional
        The run: t_end [s], dt [s], the depth command, the stern-plane servo (travel and
        rate limits, lag; ``'vehicle'`` fields take
        :data:`~auvdepth.models.actuator.DEFAULT_SERVO`, +-30 deg, since these plants
        carry no servo), the derivative, anti-windup, pre-filter, extra delay, load
        disturbance and divergence bound. Default ``LoopSettings()``.
    observer : DisturbanceObserver, optional
        A disturbance observer inside the loop, u_k = u_C,k - d_hat_k (see
        :func:`auvdepth.simulation.observer.simulate_with_observer`).
    saturation_window : float
        Final fraction of the run [-] examined for permanent saturation.
    backend : {'auto', 'numba', 'python'}
        The compiled loop (numba, when installed) or the same functions interpreted;
        equal results (to 1e-12).
    **changes
        Fields of :class:`LoopSettings` replacing those of ``settings``
        (``simulate(plant, gains, t_end=60.0, dt=0.01)``).

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        For non-positive t_end, dt, saturation, rate limit or pre-filter time, dt > t_end,
        too many samples, or malformed commands.
    ModelError
        For a transfer function with direct feedthrough.

    Notes
    -----
    Discrete controller at t_k, with e_k = r_k - z_k and s_k = -z_k (or e_k):

        D_k = alpha D_{k-1} + kd (1 - alpha) (s_k - s_{k-1}) / dt,   alpha = e^{-dt/Tf},
        u_k = kp e_k + I_k + D_k,
        I_{k+1} = I_k + ki dt e_k + (dt/Tt)(w_k - u_k)   (back-calculation).

    The derivative filter kd s / (Tf s + 1) is discretised exactly for a measurement that
    varies linearly between samples (ramp-invariant); with Tf = 0 this is the backward
    difference kd (s_k - s_{k-1}) / dt, which is what a sampled ideal derivative is. The
    integral is forward Euler, as in Åström & Hägglund's sampled PID. Conditional
    integration skips the increment while the actuator limits and the increment would push
    the command further past the limit.

    Actuator, per sample: the command is clipped to the angles reachable in one sample,
    [max(-sat, a_{k-1} - R dt / beta), min(sat, a_{k-1} + R dt / beta)], giving w_k, and
    a_k = a_{k-1} + beta (w_k - a_{k-1}), beta = 1 - e^{-dt/Ta} (the exact ZOH
    equivalent of the lag 1/(Ta s + 1)). Thus |a_k| <= sat and |a_k - a_{k-1}| <= R dt,
    and w_k = u_k exactly when no limit acts, so anti-windup is inert in the linear
    regime. a_k is held over the sample and enters the plant through the input delay.

    The pre-filter acts on the continuous command (steps at their true times) and is
    sampled exactly. A delay d = (n + f) dt is exact for any f (see
    :func:`discretize_delayed_zoh`).

    Examples
    --------
    >>> from auvdepth.models.ipdt import PAPER_IPDT
    >>> res = simulate(PAPER_IPDT, ControllerGains(kp=0.2236, kd=0.3401), t_end=60.0, dt=0.01)
    >>> round(float(res.depth[-1]), 4), res.diverged, round(res.metrics.rise_time, 2)
    (1.0, False, 9.25)
    """
    loop = LoopSettings.of(settings, changes)
    if observer is not None and not isinstance(observer, DisturbanceObserver):
        raise InputError(f"observer must be a DisturbanceObserver, got {type(observer).__name__}")
    if not 0.0 < saturation_window <= 1.0:
        raise InputError(f"saturation_window must be in (0, 1], got {saturation_window!r}")
    setup = setup_run(
        gains,
        loop,
        observer=None if observer is None else discretize_observer(observer, loop.dt),
    )
    disturbance = loop.disturbance
    dt, time, messages = setup.dt, setup.time, list(setup.messages)
    ss = as_state_space(plant, setup.extra_delay)
    vehicle = ss.vehicle_indices
    pitch = (-1, -1) if vehicle is None else (vehicle[2], vehicle[1])
    if isinstance(gains, CascadeGains):
        if vehicle is None:
            raise InputError(
                f"a cascade autopilot feeds back pitch and pitch rate, which a {ss.kind} "
                "plant does not have; give the vehicle's LinearModel"
            )
    check_samples("the plant's input delay / dt (the delay buffer)", ss.delay, dt)
    disc = discretize_delayed_zoh(ss.A, ss.B, dt, ss.delay)
    if disc.delay_fraction > 0.0:
        messages.append(
            f"input delay {ss.delay:g} s = {disc.delay_steps + disc.delay_fraction:.6g} "
            "samples; the fractional part is handled exactly (split ZOH step)"
        )
    if ss.delay >= time[-1]:
        messages.append("the input delay is not shorter than the run: the depth never responds")
    if observer is not None:
        messages.append(
            f"disturbance observer: lambda = {observer.time_constant:g} s on the nominal model "
            f"K = {observer.gain:g} m/(s rad), d = {observer.dead_time:g} s, fed the applied "
            "angle"
        )
    load = np.zeros((0, ss.A.shape[0]))
    load_values = np.zeros_like(time)
    if disturbance is not None:
        load = load_increments(
            ss.A, ss.B, dt, ss.delay, setup.n_steps, disturbance.start_time,
            disturbance.magnitude, disturbance.ramp_rate,
        )  # fmt: skip
        load_values = disturbance.value(time)
    c = setup.coeffs
    # the step metrics streamed in the loop; a diverged run's from its shorter record
    step_time = setup.commands[-1][0]
    measured = step_time if step_time <= time[-1] else last_change(time, setup.raw_reference)
    limit = math.inf if setup.saturation is None else setup.saturation
    start = None if disturbance is None else disturbance.start_time
    ms = metric_settings(time, measured, float(setup.raw_reference[-1]), limit, end_time=start)
    states, command, applied, pitch_command, diverged, _, values = run_record(
        linear_plant(disc, ss.output_index, load, setup.divergence_bound, pitch),
        c,
        np.zeros(ss.A.shape[0]),
        setup.reference,
        time,
        backend,
        metrics=(ms, setup.raw_reference),
    )
    m = command.size
    if diverged:
        messages.append(
            f"the loop diverged: the plant state exceeded {setup.divergence_bound:g} at "
            f"t = {m * dt:g} s; the series stop at t = {time[m - 1]:g} s"
        )
    rho = loop_spectral_radius(disc, (ss.output_index, *pitch), c)
    loop_stable = None if rho is None else rho < 1.0
    if rho is None:
        messages.append("stability of the linear loop not checked: the delay buffer is too long")
    elif not loop_stable:
        messages.append(
            f"the linear sampled-data loop is not asymptotically stable "
            f"(spectral radius {rho:.6g} >= 1)"
        )
    depth = states[:, ss.output_index].copy()
    if values is None:
        metrics = step_metrics(
            time[:m],
            setup.raw_reference[:m],
            depth,
            stern_plane=applied,
            saturation=setup.saturation,
            step_time=step_time if step_time <= time[m - 1] else None,
            disturbance_time=start,
        )
    else:
        metrics = step_result(values, time, setup.raw_reference, depth, ms, start, True)

    def series(i: int | None) -> FloatArray | None:
        return None if i is None else readonly(states[:, i].copy())

    result = SimulationResult(
        time=readonly(time[:m].copy()),
        reference=readonly(setup.raw_reference[:m].copy()),
        filtered_reference=readonly(setup.reference[:m].copy()),
        depth=readonly(depth),
        stern_plane=readonly(applied),
        stern_plane_command=readonly(command),
        disturbance=readonly(load_values[:m].copy()),
        heave_velocity=series(None if vehicle is None else vehicle[0]),
        pitch=series(None if vehicle is None else vehicle[2]),
        pitch_rate=series(None if vehicle is None else vehicle[1]),
        metrics=metrics,
        diverged=diverged,
        loop_stable=loop_stable,
        spectral_radius=rho,
        messages=tuple(messages),
        plant_kind=ss.kind,
        dt=dt,
        input_delay=ss.delay,
        gains=gains,
        pitch_command=None if pitch_command is None else readonly(pitch_command),
    )
    # a load beyond the stern plane's authority is reported, not hidden
    return flag_saturation(result, setup.saturation, disturbance, saturation_window)


# --------------------------------------------------------------------------- saturation


def permanent_saturation(
    result: SimulationResult,
    saturation: float | None = math.radians(30.0),
    *,
    window_fraction: float = 0.2,
) -> bool:
    """True if the stern plane ends the run stuck at its limit while the error persists.

    Parameters
    ----------
    result : SimulationResult
        A run of :func:`auvdepth.simulation.linear.simulate` or
        :func:`auvdepth.simulation.observer.simulate_with_observer`.
    saturation : float or None
        The travel limit the run used [rad]; None (no limit) gives False.
    window_fraction : float
        The final part of the run examined, in (0, 1] [-]; default the last 20 %.

    Returns
    -------
    bool
        The applied angle sits at the same limit (to 1e-9 relative) at every sample of the
        window, and |error| at the end is not smaller than at the start of the window: the
        load exceeds the control authority and no controller can hold the depth.
    """
    if not 0.0 < window_fraction <= 1.0:
        raise InputError(f"window_fraction must be in (0, 1], got {window_fraction!r}")
    if saturation is None or not math.isfinite(saturation):
        return False
    t = result.time
    if t.size < 2:
        return False
    k = int(np.searchsorted(t, t[-1] - window_fraction * (t[-1] - t[0]), side="left"))
    a = result.stern_plane[k:]
    at_limit = np.abs(a) >= saturation * (1.0 - 1e-9)
    same_side = bool(np.all(np.sign(a) == np.sign(a[0])))
    e = result.reference - result.depth
    return bool(np.all(at_limit) and same_side and abs(e[-1]) >= abs(e[k]))


def saturation_message(
    result: SimulationResult, saturation: float, load: LoadDisturbance | None, window: float
) -> str:
    e = result.reference - result.depth
    k = int(np.searchsorted(result.time, result.time[-1] * (1.0 - window)))
    side = "+" if result.stern_plane[-1] > 0 else "-"
    msg = (
        f"permanent saturation: the stern plane sits at its {side}"
        f"{math.degrees(saturation):.4g} deg limit for the last {100 * window:g} % of the run "
        f"and the depth error does not decay (|e| {abs(e[k]):.4g} m -> {abs(e[-1]):.4g} m)"
    )
    if load is not None:
        peak = float(np.max(np.abs(result.disturbance)))
        msg += f"; the load reaches {math.degrees(peak):.4g} deg equivalent stern-plane angle" + (
            f", beyond the {math.degrees(saturation):.4g} deg authority: no controller "
            "can hold the depth"
            if peak >= saturation
            else ""
        )
    return msg


def flag_saturation(
    result: SimulationResult,
    saturation: float | None,
    load: LoadDisturbance | None,
    window: float,
) -> SimulationResult:
    """The result with a 'permanent saturation' message appended if that is what happened."""
    if saturation is None or not permanent_saturation(result, saturation, window_fraction=window):
        return result
    msg = saturation_message(result, saturation, load, window)
    return replace(result, messages=(*result.messages, msg))
