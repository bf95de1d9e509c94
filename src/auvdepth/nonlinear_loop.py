"""Sampled-data closed-loop simulation of the nonlinear depth-plane model.

The model itself (equations, trim, Jacobian) is :mod:`auvdepth.nonlinear`.

The closed loop (:func:`simulate_nonlinear`) is sampled at dt: a parallel P/PI/PD/PID
controller with zero-order hold, derivative on the measurement (backward difference, or the
exact discretisation of Kd s/(Tf s + 1)), conditional integration as anti-windup, a
stern-plane actuator with travel limit, rate limit and first-order lag discretised per
sample as in :func:`auvdepth.simulate.simulate`, and an input delay of whole samples. The
vehicle is integrated over each sample by classical fourth-order Runge-Kutta with plain
Python floats (``method='rk4'``), or by ``scipy.integrate.solve_ivp`` (DOP853) as a
reference (``method='solve_ivp'``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import finite, non_negative, positive
from .controller import ControllerGains
from .errors import InputError, ModelError
from .nonlinear import NonlinearModel, Rhs, build_nonlinear_model
from .nonlinear_results import (
    NonlinearMetrics,
    NonlinearResult,
    _metrics,
    manoeuvre_metrics,
)
from .nonlinear_trim import find_trim
from .sampling import GRID_TOLERANCE
from .simulate import _commands as _linear_commands
from .vehicle import Vehicle

__all__ = [
    "BACKENDS",
    "GRID_TOLERANCE",
    "METHODS",
    "NonlinearMetrics",
    "NonlinearResult",
    "manoeuvre_metrics",
    "simulate_nonlinear",
]

#: Integration methods of :func:`simulate_nonlinear`.
METHODS: dict[str, str] = {
    "rk4": "classical 4th-order Runge-Kutta, one step per sample, plain Python floats",
    "solve_ivp": "scipy.integrate.solve_ivp (DOP853) over each sample, to rtol/atol",
}

#: Backends of :func:`simulate_nonlinear` with ``method='rk4'`` (``'auto'`` picks the first
#: available that supports the model).
BACKENDS: dict[str, str] = {
    "numba": "the same loop compiled by numba (optional extra auvdepth[fast]); equal results",
    "python": "plain Python floats",
}

_MAX_STEPS = 5_000_000

FloatArray = NDArray[np.float64]
Reference = float | Sequence[tuple[float, float]]


def _commands(reference: Reference) -> list[tuple[float, float]]:
    if isinstance(reference, bool):  # not a depth; auvdepth.simulate would take it as 1 m
        raise InputError(
            "reference must be a step size [m] or a sequence of (time [s], depth [m]) pairs"
        )
    return _linear_commands(reference)


def _whole_samples(name: str, value: float, dt: float) -> int:
    ratio = value / dt
    n = round(ratio)
    if abs(ratio - n) > GRID_TOLERANCE * max(1.0, ratio):
        raise InputError(
            f"{name} = {value:g} s is not a multiple of dt = {dt:g} s ({ratio:.6g} samples); "
            "use a multiple of dt (auvdepth.simulate.simulate handles fractional delays "
            "exactly for linear models)"
        )
    return int(n)


def simulate_nonlinear(
    vehicle: Vehicle | str | NonlinearModel,
    gains: ControllerGains,
    *,
    t_end: float,
    dt: float,
    convention: str | None = None,
    speed: float | None = None,
    reference: Reference = 1.0,
    extra_delay: float = 0.0,
    saturation: float | None = None,
    rate_limit: float | None = None,
    actuator_time_constant: float | None = None,
    derivative_on: Literal["measurement", "error"] = "measurement",
    method: Literal["rk4", "solve_ivp"] = "rk4",
    backend: Literal["auto", "numba", "python"] = "auto",
    include_net_buoyancy: bool = False,
    initial_state: ArrayLike | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> NonlinearResult:
    """Simulate the sampled depth autopilot on the nonlinear vehicle model.

    Parameters
    ----------
    vehicle : Vehicle, str or NonlinearModel
        A vehicle (or preset name / TOML path), or a model from
        :func:`build_nonlinear_model` (then ``convention``, ``speed`` and
        ``include_net_buoyancy`` must be left at their defaults).
    gains : ControllerGains
        kp [rad/m], ki [rad/(m s)], kd [rad s/m], derivative filter Tf [s].
    t_end : float
        End time [s], > 0; the grid ends at the last multiple of dt not after it.
    dt : float
        Controller sample time and integration step [s], > 0.
    convention : str, optional
        Model convention (default: the vehicle's).
    speed : float, optional
        Surge speed u0 [m/s], > 0 (default: the vehicle's).
    reference : float or sequence of (float, float)
        A depth step [m] at t = 0, or (time [s], depth [m]) commands; 0 before the first.
    extra_delay : float
        Input delay [s], a multiple of dt (whole samples), >= 0.
    saturation : float, optional
        Stern-plane travel limit [rad], > 0 (default: the vehicle's; ``math.inf``: none).
    rate_limit : float, optional
        Stern-plane rate limit [rad/s], > 0; None for none.
    actuator_time_constant : float, optional
        First-order lag [s], >= 0 (default: the vehicle's).
    derivative_on : {'measurement', 'error'}
        Derivative of -z (default; no kick on command steps) or of the error.
    method : {'rk4', 'solve_ivp'}
        See :data:`METHODS`.
    backend : {'auto', 'numba', 'python'}
        Implementation of the ``'rk4'`` loop (see :data:`BACKENDS`): ``'auto'`` uses the
        numba-compiled loop when numba is installed (compiled on the first call, then cached
        on disk), else plain Python; both give the same numbers (to 1e-12). ``'numba'``
        insists on it. ``method='solve_ivp'`` always runs in Python.
    include_net_buoyancy : bool
        Add the vehicle's net buoyancy (W - B) cos(theta) (see
        :func:`build_nonlinear_model`).
    initial_state : array_like, optional
        x(0) = [w [m/s], q [rad/s], theta [rad], z [m]]; default: at rest, level, at z = 0.
        With zero gains this gives the open-loop (free) response.
    rtol, atol : float
        Tolerances of ``method='solve_ivp'``.

    Returns
    -------
    NonlinearResult

    Raises
    ------
    InputError
        Non-positive t_end, dt, limits; dt > t_end; a delay that is not a multiple of dt;
        malformed commands; unknown method or backend; backend 'numba' without numba or
        with ``method='solve_ivp'``; speed <= 0.
    ModelError
        Convention not applicable to the vehicle.

    Notes
    -----
    Per sample k, with e_k = r_k - z_k and s_k = -z_k (or e_k), exactly as
    :func:`auvdepth.simulate.simulate`:

        D_k = alpha D_{k-1} + kd (1 - alpha)(s_k - s_{k-1}) / dt,   alpha = e^{-dt/Tf},
        u_k = kp e_k + I_k + D_k,
        w_k = u_k clipped to [max(-sat, a_{k-1} - R dt/beta), min(sat, a_{k-1} + R dt/beta)],
        a_k = a_{k-1} + beta (w_k - a_{k-1}),   beta = 1 - e^{-dt/Ta},
        I_{k+1} = I_k + ki dt e_k unless w_k != u_k and the increment pushes u further out.

    The vehicle is then integrated from t_k to t_{k+1} with delta_s = a_{k-n} held
    (n = extra_delay/dt; zero before t_n). Kadam & Tiwari eq. (19) is ki = 0, Tf = 0.

    Examples
    --------
    >>> res = simulate_nonlinear("kadam-tiwari", ControllerGains(kp=0.2236, kd=0.3401),
    ...                          t_end=40.0, dt=0.02)
    >>> res.method, res.diverged, bool(abs(res.depth[-1] - 1.0) < 0.01)
    ('rk4', False, True)
    """
    if isinstance(vehicle, NonlinearModel):
        if convention is not None or speed is not None or include_net_buoyancy:
            raise InputError(
                "give convention, speed and include_net_buoyancy to build_nonlinear_model, "
                "not together with a NonlinearModel"
            )
        model = vehicle
    else:
        if speed is not None:
            speed = finite("speed", speed)
            if speed <= 0:
                raise InputError(
                    f"speed must be > 0 m/s (the model is linearised about forward motion), "
                    f"got {speed:g}"
                )
        model = build_nonlinear_model(
            vehicle, convention, speed, include_net_buoyancy=include_net_buoyancy
        )
    if not isinstance(gains, ControllerGains):
        raise InputError(f"gains must be a ControllerGains, got {type(gains).__name__}")
    t_end = positive("t_end", t_end, "the simulation end time must be positive [s]")
    dt = positive("dt", dt, "the sample time must be positive [s]")
    if dt > t_end * (1.0 + GRID_TOLERANCE):
        raise InputError(f"dt = {dt:g} s is longer than t_end = {t_end:g} s; nothing to simulate")
    if saturation is None:
        sat = model.stern_plane_limit
    elif isinstance(saturation, (int, float)) and saturation == math.inf:
        sat = math.inf  # no travel limit
    else:
        sat = positive("saturation", saturation, "give the travel limit in rad, math.inf for none")
    if rate_limit is not None:
        rate_limit = positive("rate_limit", rate_limit, "give it in rad/s, or None for none")
    tau = (
        model.actuator_time_constant
        if actuator_time_constant is None
        else non_negative("actuator_time_constant", actuator_time_constant)
    )
    extra_delay = non_negative("extra_delay", extra_delay, "a negative delay is non-causal")
    n_delay = _whole_samples("extra_delay", extra_delay, dt)
    if derivative_on not in ("measurement", "error"):
        raise InputError(f"derivative_on must be 'measurement' or 'error', got {derivative_on!r}")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of: {', '.join(METHODS)}")
    compiled = _compiled_model(model, method, backend)
    x0 = (0.0, 0.0, 0.0, 0.0)
    if initial_state is not None:
        arr = np.asarray(initial_state, dtype=float).reshape(-1)
        if arr.shape != (4,) or not np.all(np.isfinite(arr)):
            raise InputError(
                "initial_state must be 4 finite numbers [w (m/s), q (rad/s), theta (rad), z (m)]"
            )
        if abs(arr[2]) >= 0.5 * math.pi:
            raise InputError("initial_state pitch must be within (-90, 90) deg")
        x0 = (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))

    messages: list[str] = []
    ratio = t_end / dt
    n_steps = round(ratio)
    if abs(ratio - n_steps) > GRID_TOLERANCE * max(1.0, ratio):
        n_steps = math.floor(ratio)
        messages.append(
            f"t_end = {t_end:g} s is not a multiple of dt = {dt:g} s; the grid ends at "
            f"{n_steps * dt:g} s"
        )
    if n_steps > _MAX_STEPS:
        raise InputError(f"t_end / dt = {n_steps} steps exceeds {_MAX_STEPS}; increase dt")
    time = np.arange(n_steps + 1, dtype=float) * dt
    commands = _commands(reference)
    late = [t for t, _ in commands if t > time[-1] * (1.0 + GRID_TOLERANCE)]
    if late:
        messages.append(f"{len(late)} depth command(s) after the end of the run are ignored")
    ref = np.zeros_like(time)
    previous = 0.0
    for t_i, z_i in commands:
        first = math.ceil(t_i / dt - GRID_TOLERANCE)
        ref[first:] += z_i - previous
        previous = z_i
    if model.heave["cos(theta)"]:
        try:
            trim = find_trim(model, stern_plane_limit=sat)
            messages.append(
                f"net buoyancy acts from t = 0; level trim needs delta_s = "
                f"{math.degrees(trim.stern_plane):.4g} deg, theta = "
                f"{math.degrees(trim.pitch):.4g} deg, w = {trim.heave_velocity:.4g} m/s"
            )
        except ModelError as exc:
            messages.append(str(exc))

    tf = gains.derivative_filter_time
    alpha = math.exp(-dt / tf) if tf > 0.0 else 0.0
    beta = -math.expm1(-dt / tau) if tau > 0.0 else 1.0
    band = math.inf if rate_limit is None else rate_limit * dt / beta
    if method == "rk4":
        label = "rk4"
        step = None
    else:
        label = f"solve_ivp(DOP853, rtol={rtol:g}, atol={atol:g})"
        step = _ivp_step(model, dt, positive("rtol", rtol), positive("atol", atol))
    loop_args = (
        dt,
        n_delay,
        gains.kp,
        gains.ki * dt,
        alpha,
        gains.kd * (1.0 - alpha) / dt,
        derivative_on == "error",
        sat,
        band,
        beta,
        10.0 * model.speed,
    )
    x: FloatArray
    command: Sequence[float] | FloatArray
    applied: Sequence[float] | FloatArray
    if compiled is None:
        x, command, applied, diverged = _loop(model.rhs, ref.tolist(), *loop_args, step, x0)
    else:
        from . import _nonlinear_numba

        form, coef = compiled
        x, command, applied, diverged = _nonlinear_numba.run(form, coef, ref, *loop_args, x0)
    m = len(command)
    if diverged:
        messages.append(
            f"the run diverged after t = {time[m - 1]:g} s (non-finite state, |theta| >= 90 deg "
            f"or |w| >= 10 u0); the series stop there"
        )
    a = np.array(applied, dtype=float)
    t = time[:m]
    u = np.array(command, dtype=float)
    metrics = _metrics(t, ref[:m], x[:, 3], x[:, 0], x[:, 1], x[:, 2], a, u, sat, band)
    ro = _readonly
    return NonlinearResult(
        time=ro(t.copy()),
        reference=ro(ref[:m].copy()),
        depth=ro(x[:, 3].copy()),
        stern_plane=ro(a),
        stern_plane_command=ro(u),
        heave_velocity=ro(x[:, 0].copy()),
        pitch=ro(x[:, 2].copy()),
        pitch_rate=ro(x[:, 1].copy()),
        method=label,
        diverged=diverged,
        messages=tuple(messages),
        metrics=metrics,
        vehicle=model.vehicle,
        convention=model.convention,
        speed=model.speed,
        dt=dt,
        extra_delay=extra_delay,
        saturation=None if math.isinf(sat) else sat,
        rate_limit=rate_limit,
        actuator_time_constant=tau,
        gains=gains,
        terms=model.terms,
        backend="python" if compiled is None else "numba",
    )


def _compiled_model(model: NonlinearModel, method: str, backend: str) -> tuple[int, Any] | None:
    """(form, coefficients) for the numba loop, or None for the Python loop."""
    if backend not in ("auto", *BACKENDS):
        raise InputError(f"backend must be 'auto', 'numba' or 'python', got {backend!r}")
    if backend == "python":
        return None
    from . import _nonlinear_numba

    if backend == "numba":
        if method != "rk4":
            raise InputError("backend 'numba' runs method 'rk4' only; use backend='python'")
        if not _nonlinear_numba.numba_available():
            raise InputError("backend 'numba' needs the numba package; install it or use 'python'")
    elif method != "rk4" or not _nonlinear_numba.numba_available():
        return None
    found = _nonlinear_numba.coefficients(model)
    if found is None and backend == "numba":
        raise InputError(
            "backend 'numba' supports the models of build_nonlinear_model only (this model's "
            "rhs was replaced); use backend='python'"
        )
    return found


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


Step = Callable[[float, float, float, float, float], tuple[float, float, float, float]]


def _ivp_step(model: NonlinearModel, dt: float, rtol: float, atol: float) -> Step:
    from scipy.integrate import solve_ivp

    f = model.rhs

    def step(
        w: float, q: float, th: float, z: float, d: float
    ) -> tuple[float, float, float, float]:
        sol = solve_ivp(
            lambda _t, x: f(x[0], x[1], x[2], d),
            (0.0, dt),
            [w, q, th, z],
            method="DOP853",
            rtol=rtol,
            atol=atol,
        )
        if not sol.success:
            nan = math.nan
            return nan, nan, nan, nan
        y = sol.y[:, -1]
        return float(y[0]), float(y[1]), float(y[2]), float(y[3])

    return step


def _loop(
    f: Rhs,
    ref: list[float],
    h: float,
    n_delay: int,
    kp: float,
    ki_dt: float,
    alpha: float,
    d_gain: float,
    on_error: bool,
    sat: float,
    band: float,
    beta: float,
    w_bound: float,
    step: Step | None,
    x0: tuple[float, float, float, float],
) -> tuple[FloatArray, list[float], list[float], bool]:
    """The sequential sampled-data loop: controller, actuator, delay, one step per sample.

    Returns the states (shape (m, 4)), the commands u_k, the actuator outputs a_k and the
    divergence flag; m = len(ref) unless the run diverged.
    """
    n = len(ref)
    ws = [0.0] * n
    qs = [0.0] * n
    ths = [0.0] * n
    zs = [0.0] * n
    command = [0.0] * n
    buffer = [0.0] * (n + n_delay)  # buffer[k + n_delay] = a_k; a_{k - n_delay} = buffer[k]
    w, q, th, z = x0
    integral = deriv = a = 0.0
    s_prev = -z  # the measurement before t_0 is taken equal to the first one
    h2, h6 = 0.5 * h, h / 6.0
    pitch_bound = 0.5 * math.pi
    m = n
    diverged = False
    for k in range(n):
        ws[k] = w
        qs[k] = q
        ths[k] = th
        zs[k] = z
        e = ref[k] - z
        sk = e if on_error else -z
        deriv = alpha * deriv + d_gain * (sk - s_prev)
        s_prev = sk
        u = kp * e + integral + deriv
        lo = a - band
        if lo < -sat:
            lo = -sat
        hi = a + band
        if hi > sat:
            hi = sat
        v = lo if u < lo else (hi if u > hi else u)
        a = v if beta == 1.0 else a + beta * (v - a)  # 1: no lag
        if ki_dt != 0.0 and not (v != u and ki_dt * e * (u - v) > 0.0):
            integral += ki_dt * e
        command[k] = u
        buffer[k + n_delay] = a
        d = buffer[k]
        if step is None:
            k1w, k1q, k1t, k1z = f(w, q, th, d)
            k2w, k2q, k2t, k2z = f(w + h2 * k1w, q + h2 * k1q, th + h2 * k1t, d)
            k3w, k3q, k3t, k3z = f(w + h2 * k2w, q + h2 * k2q, th + h2 * k2t, d)
            k4w, k4q, k4t, k4z = f(w + h * k3w, q + h * k3q, th + h * k3t, d)
            w += h6 * (k1w + 2.0 * (k2w + k3w) + k4w)
            q += h6 * (k1q + 2.0 * (k2q + k3q) + k4q)
            th += h6 * (k1t + 2.0 * (k2t + k3t) + k4t)
            z += h6 * (k1z + 2.0 * (k2z + k3z) + k4z)
        elif k < n - 1:
            w, q, th, z = step(w, q, th, z, d)
        # the comparisons are also false for nan
        if not (abs(th) < pitch_bound and abs(w) < w_bound and abs(q) < 1e6 and abs(z) < 1e9):
            if k < n - 1:
                diverged = True
                m = k + 1
            break
    states = np.column_stack([ws[:m], qs[:m], ths[:m], zs[:m]])
    return states, command[:m], buffer[n_delay : n_delay + m], diverged
