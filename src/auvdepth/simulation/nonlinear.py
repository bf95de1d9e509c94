"""Sampled-data closed-loop simulation of the nonlinear depth-plane model.

The model itself (equations, trim, Jacobian) is :mod:`auvdepth.models.nonlinear`.

The closed loop (:func:`simulate_nonlinear`) is the loop of every simulator
(:func:`auvdepth.simulation.loop.run_loop`: P/PI/PD/PID with derivative filter and
anti-windup, stern-plane travel limit, rate limit and first-order lag, input delay of any
length, load disturbance, pre-filtered command sequence), with the vehicle integrated over
each sample by classical fourth-order Runge-Kutta (``method='rk4'``, split at the switching
instant of a fractional delay), or by ``scipy.integrate.solve_ivp`` (DOP853) as a reference
(``method='solve_ivp'``). The stern-plane servo is by default the vehicle's
(:class:`auvdepth.models.actuator.SternPlaneServo`): its limits, its lag and where the
limit acts, on the command or on the lag's state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auvdepth.errors import InputError, ModelError
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.models.nonlinear import NonlinearModel, build_nonlinear_model
from auvdepth.models.trim import find_trim
from auvdepth.models.vehicle import Vehicle
from auvdepth.simulation.inputs import LoopSettings, setup_run
from auvdepth.simulation.linear import run_record
from auvdepth.simulation.loop import EXTERNAL, NONLINEAR, DiscretePlant
from auvdepth.simulation.metrics import (
    last_change,
    metric_settings,
    nonlinear_metrics,
    step_result,
)
from auvdepth.simulation.results import NonlinearResult, readonly
from auvdepth.simulation.zoh import split_delay
from auvdepth.validation import finite, positive

__all__ = ["BACKENDS", "METHODS", "simulate_nonlinear"]

#: Integration methods of :func:`simulate_nonlinear`.
METHODS: dict[str, str] = {
    "rk4": "classical 4th-order Runge-Kutta, one step per sample, plain Python floats",
    "solve_ivp": "scipy.integrate.solve_ivp (DOP853) over each sample, to rtol/atol",
}

#: Backends of :func:`simulate_nonlinear` with ``method='rk4'`` (``'auto'`` takes numba
#: when it is installed).
BACKENDS: dict[str, str] = {
    "numba": "the loop compiled by numba (optional extra auvdepth[fast]); equal results",
    "python": "the same functions interpreted",
}

FloatArray = NDArray[np.float64]


def simulate_nonlinear(
    vehicle: Vehicle | str | NonlinearModel,
    gains: ControllerGains | CascadeGains,
    settings: LoopSettings | None = None,
    *,
    convention: str | None = None,
    speed: float | None = None,
    method: Literal["rk4", "solve_ivp"] = "rk4",
    backend: Literal["auto", "numba", "python"] = "auto",
    include_net_buoyancy: bool = False,
    initial_state: ArrayLike | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    **changes: Any,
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
    settings : LoopSettings, optional
        The run (:class:`~auvdepth.simulation.inputs.LoopSettings`): t_end [s], dt (the
        controller sample time and the integration step) [s], the depth command, the
        servo (``'vehicle'`` fields, the default, take the model's servo, ``model.servo``:
        the vehicle file's travel limit, lag and ``actuator_limit_on``), the extra input
        delay (a fractional number of samples splits the RK4 step at the instant the
        delayed input switches), the load, pre-filter and anti-windup. Its
        ``divergence_bound`` must be left unset: a nonlinear run stops at a non-finite
        state, |theta| >= 90 deg or |w| >= 10 u0.
    convention : str, optional
        Model convention (default: the vehicle's).
    speed : float, optional
        Surge speed u0 [m/s], > 0 (default: the vehicle's).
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
    **changes
        Fields of :class:`~auvdepth.simulation.inputs.LoopSettings` replacing those of
        ``settings``.

    Returns
    -------
    NonlinearResult

    Raises
    ------
    InputError
        Non-positive t_end, dt, limits; dt > t_end; malformed commands; unknown method
        or backend; backend 'numba' without numba or with ``method='solve_ivp'``;
        speed <= 0.
    ModelError
        Convention not applicable to the vehicle.

    Notes
    -----
    Per sample k, with e_k = r_k - z_k and s_k = -z_k (or e_k), the law of
    :func:`auvdepth.simulation.linear.simulate` (one definition,
    :func:`auvdepth.simulation.loop.control_step`)::

        D_k = alpha D_{k-1} + kd (1 - alpha)(s_k - s_{k-1}) / dt,   alpha = e^{-dt/Tf},
        u_k = kp e_k + I_k + D_k,
        w_k = u_k clipped to [max(-sat, a_{k-1} - R dt/beta), min(sat, a_{k-1} + R dt/beta)],
        a_k = a_{k-1} + beta (w_k - a_{k-1}),   beta = 1 - e^{-dt/Ta}     (limit_on='command'),
        a_k = a_{k-1} + beta (u_k - a_{k-1}) clipped to
              [max(-sat, a_{k-1} - R dt), min(sat, a_{k-1} + R dt)]     (limit_on='state'),
        I_{k+1} = I_k + ki dt e_k + (dt/Tt)(w_k - u_k)   (back-calculation, the default;
        or conditional integration, or none: ``anti_windup``).

    The vehicle is then integrated from t_k to t_{k+1} with delta_s = a_{k-n} held
    (extra_delay = n dt; zero before t_n; a fractional delay holds a_{k-n-1} over the first
    part of the sample). Kadam & Tiwari eq. (19) is ki = 0, Tf = 0.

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
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of: {', '.join(METHODS)}")
    if backend == "numba" and method != "rk4":
        raise InputError("backend 'numba' runs method 'rk4' only; use backend='python'")
    loop = LoopSettings.of(settings, changes)
    if loop.divergence_bound is not None:
        raise InputError(
            "divergence_bound applies to the linear simulators; a nonlinear run stops at a "
            "non-finite state, |theta| >= 90 deg or |w| >= 10 u0"
        )
    setup = setup_run(gains, loop, model.servo)
    disturbance = setup.settings.disturbance
    sat, rate_limit, tau = setup.saturation, setup.servo.rate_limit, setup.servo.time_constant
    x0 = np.zeros(4)
    if initial_state is not None:
        x0 = np.array(initial_state, dtype=float).reshape(-1)
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise InputError(
                "initial_state must be 4 finite numbers [w (m/s), q (rad/s), theta (rad), z (m)]"
            )
        if abs(x0[2]) >= 0.5 * math.pi:
            raise InputError("initial_state pitch must be within (-90, 90) deg")
    messages = list(setup.messages)
    if model.heave["cos(theta)"]:
        try:
            trim = find_trim(model, stern_plane_limit=math.inf if sat is None else sat)
            messages.append(
                f"net buoyancy acts from t = 0; level trim needs delta_s = "
                f"{math.degrees(trim.stern_plane):.4g} deg, theta = "
                f"{math.degrees(trim.pitch):.4g} deg, w = {trim.heave_velocity:.4g} m/s"
            )
        except ModelError as exc:
            messages.append(str(exc))
    steps, frac = (np.asarray(v).item() for v in split_delay(setup.extra_delay, setup.dt))
    load = np.zeros(0)
    if disturbance is not None:
        load = np.array([disturbance.start_time, disturbance.magnitude, disturbance.ramp_rate])
    hook = None
    label = "rk4"
    if method == "solve_ivp":
        label = f"solve_ivp(DOP853, rtol={rtol:g}, atol={atol:g})"
        hook = _ivp_step(model, positive("rtol", rtol), positive("atol", atol))
    plant = DiscretePlant(
        NONLINEAR if hook is None else EXTERNAL, 3, 2, 1, np.array([steps]), np.array([frac]),
        setup.dt, np.zeros((0, 0, 1)), np.zeros((0, 1)), np.zeros((0, 1)), np.zeros((0, 4)),
        model.coefficients[None], load, 10.0 * model.speed,
    )  # fmt: skip
    time, raw = setup.time, setup.raw_reference
    # the step metrics of the last command, streamed in the loop (as for the linear run)
    ms = metric_settings(time, last_change(time, raw), float(raw[-1]), math.inf)
    x, command, applied, pitch_command, diverged, used, values = run_record(
        plant, setup.coeffs, x0, setup.reference, time, backend, hook, (ms, raw)
    )
    m = command.size
    if diverged:
        messages.append(
            f"the run diverged after t = {time[m - 1]:g} s (non-finite state, |theta| >= 90 deg "
            f"or |w| >= 10 u0); the series stop there"
        )
    t = time[:m]
    ref = setup.raw_reference[:m]
    c = setup.coeffs
    step = None if values is None else step_result(values, t, ref, x[:, 3], ms, None, False)
    metrics = nonlinear_metrics(
        t, ref, x[:, 3], x[:, 0], x[:, 1], x[:, 2], applied, command, c.saturation, c.rate_band,
        step,
    )  # fmt: skip
    return NonlinearResult(
        time=readonly(t.copy()),
        reference=readonly(ref.copy()),
        depth=readonly(x[:, 3].copy()),
        stern_plane=readonly(applied),
        stern_plane_command=readonly(command),
        heave_velocity=readonly(x[:, 0].copy()),
        pitch=readonly(x[:, 2].copy()),
        pitch_rate=readonly(x[:, 1].copy()),
        method=label,
        diverged=diverged,
        messages=tuple(messages),
        metrics=metrics,
        vehicle=model.vehicle,
        convention=model.convention,
        speed=model.speed,
        dt=setup.dt,
        extra_delay=setup.extra_delay,
        saturation=sat,
        rate_limit=rate_limit,
        actuator_time_constant=tau,
        gains=gains,
        terms=model.terms,
        backend=used,
        pitch_command=None if pitch_command is None else readonly(pitch_command),
    )


def _ivp_step(model: NonlinearModel, rtol: float, atol: float) -> Callable[..., FloatArray]:
    """The reference integrator of ``method='solve_ivp'``: DOP853 over each sample."""
    from scipy.integrate import solve_ivp

    f = model.rhs

    def step(x: FloatArray, d: float, t: float, h: float) -> FloatArray:
        sol = solve_ivp(
            lambda _t, s: f(s[0], s[1], s[2], d), (0.0, h), x, method="DOP853",
            rtol=rtol, atol=atol,
        )  # fmt: skip
        return sol.y[:, -1] if sol.success else np.full(4, np.nan)

    return step
