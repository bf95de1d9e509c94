"""Sampled-data simulation of the depth loop with PD/PID plus disturbance observer.

The observer d_hat = Q(s) [(s/K) y - e^{-ds} u] of :class:`auvdepth.observer.DisturbanceObserver`
runs inside the sampled-data loop of :func:`auvdepth.simulate.simulate`: Q e^{-ds} acts on the
applied, held stern-plane angle and is discretised exactly (delayed ZOH); (s/K) Q y acts on the
samples of y, exactly for y linear between samples (triangle hold). :func:`permanent_saturation`
tells a run that ends with the stern plane stuck at its limit; :func:`disturbance_estimate`
recomputes the observer's load estimate from a run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .controller import ControllerGains
from .errors import InputError
from .ipdt import IPDTModel
from .metrics import _flag_saturation, step_metrics
from .metrics import _saturation_message as _saturation_message  # re-exported
from .metrics import permanent_saturation as permanent_saturation  # re-exported
from .observer import DisturbanceObserver, FloatArray, _check_observer
from .sampling import DelayedZOH, _LoopCoefficients, _LoopOutput, discretize_delayed_zoh
from .simulate import (
    DEFAULT_SATURATION,
    LoadDisturbance,
    Reference,
    SimulationResult,
    _as_state_space,
    _disturbance_increments,
    _readonly,
    _setup_run,
)
from .statespace import LinearModel
from .transfer import TransferFunctionModel

__all__ = ["disturbance_estimate", "permanent_saturation", "simulate_with_observer"]

_MAX_STABILITY_STATES = 400


@dataclass(frozen=True)
class _DiscreteObserver:
    """Per-sample coefficients of the observer (see :func:`simulate_with_observer`)."""

    y_pole: float  # e^{-dt/lambda}
    y_prev: float  # weight of y_{k-1}
    y_now: float  # weight of y_k
    inv_gain_tc: float  # 1/(K lambda)
    u_zoh: DelayedZOH  # Q e^{-ds} on the held applied angle

    @property
    def u_pole(self) -> float:
        return float(self.u_zoh.phi[0, 0])


def _discretize_observer(observer: DisturbanceObserver, dt: float) -> _DiscreteObserver:
    lam = observer.time_constant
    x = dt / lam
    one_minus = -math.expm1(-x)  # 1 - e^{-dt/lambda}
    # first-order filter v' = (y - v)/lambda, y linear between samples (triangle hold):
    # v_k = e^{-x} v_{k-1} + (1 - e^{-x}) y_{k-1} + (1 - (1 - e^{-x})/x)(y_k - y_{k-1})
    slope = (x + math.expm1(-x)) / x if x > 1e-4 else x / 2.0 - x * x / 6.0 + x**3 / 24.0
    return _DiscreteObserver(
        y_pole=1.0 - one_minus,
        y_prev=one_minus - slope,
        y_now=slope,
        inv_gain_tc=1.0 / (observer.gain * lam),
        u_zoh=discretize_delayed_zoh([[-1.0 / lam]], [1.0 / lam], dt, observer.dead_time),
    )


def _run_observer_loop(
    disc: DelayedZOH,
    output_index: int,
    c: _LoopCoefficients,
    reference: FloatArray,
    delta: FloatArray | None,
    bound: float,
    ob: _DiscreteObserver,
) -> _LoopOutput:
    """The sampled-data loop of :func:`auvdepth.sampling._run_loop` with the observer.

    Per sample k: measure y_k; v_k = p v_{k-1} + b0 y_{k-1} + b1 y_k;
    d_hat_k = (y_k - v_k)/(K lambda) - z_k; u_k = u_C,k - d_hat_k; actuator -> a_k;
    then z_{k+1} = q z_k + h0 a_{k-m} + h1 a_{k-m-1} (Q e^{-ds} on the applied angle) and the
    plant step with a_{k-n}, a_{k-n-1}.
    """
    n_samples = reference.size
    nx = disc.phi.shape[0]
    n, nq = disc.delay_steps, ob.u_zoh.delay_steps
    offset = max(n, nq) + 1  # applied[offset + k] = a_k, zeros before t_0
    states = np.zeros((n_samples, nx))
    command = [0.0] * n_samples
    applied = [0.0] * (n_samples + offset)
    phi, g0, g1 = disc.phi, disc.gamma0, disc.gamma1
    use_g1 = disc.delay_fraction > 0.0
    kp, ki_dt, alpha, d_gain = c.kp, c.ki_dt, c.d_alpha, c.d_gain
    on_error, aw, aw_gain = c.derivative_on_error, c.anti_windup, c.tracking_gain
    sat, band, beta = c.saturation, c.rate_band, c.beta
    vp, vb0, vb1, inv_kl = ob.y_pole, ob.y_prev, ob.y_now, ob.inv_gain_tc
    zq = ob.u_pole
    zh0, zh1 = float(ob.u_zoh.gamma0[0]), float(ob.u_zoh.gamma1[0])
    bound2 = bound * bound
    x = np.zeros(nx)
    integral = derivative = a_prev = v = z = y_prev = 0.0
    s_prev: float | None = None
    diverged = False
    last = n_samples - 1
    ref = reference.tolist()
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n_samples):
            states[k] = x
            y = x.item(output_index)
            e = ref[k] - y
            s = e if on_error else -y
            if s_prev is None:
                s_prev = -y
            derivative = alpha * derivative + d_gain * (s - s_prev)
            s_prev = s
            v = vp * v + vb0 * y_prev + vb1 * y
            y_prev = y
            u = kp * e + integral + derivative - ((y - v) * inv_kl - z)
            lo = max(a_prev - band, -sat)
            hi = min(a_prev + band, sat)
            w = lo if u < lo else (hi if u > hi else u)
            a = w if beta == 1.0 else a_prev + beta * (w - a_prev)  # 1: no lag
            if aw == "back_calculation":
                integral += ki_dt * e + aw_gain * (w - u)
            elif aw == "conditional":
                if not (w != u and ki_dt * e * (u - w) > 0.0):
                    integral += ki_dt * e
            elif ki_dt != 0.0:
                integral += ki_dt * e
            command[k] = u
            applied[offset + k] = a
            a_prev = a
            if k == last:
                break
            z = zq * z + zh0 * applied[offset + k - nq] + zh1 * applied[offset + k - nq - 1]
            x = phi @ x + g0 * applied[offset + k - n]
            if use_g1:
                x += g1 * applied[offset + k - n - 1]
            if delta is not None:
                x += delta[k]
            if not (x @ x < bound2):
                diverged = True
                last = k
                break
    m = last + 1
    return _LoopOutput(
        states[:m], np.array(command[:m]), np.array(applied[offset : offset + m]), last, diverged
    )


def _observer_loop_spectral_radius(
    disc: DelayedZOH,
    output_index: int,
    c: _LoopCoefficients,
    has_integral: bool,
    ob: _DiscreteObserver,
) -> float | None:
    """Spectral radius of the linear sampled-data loop with the observer (r = 0, no limits).

    State at t_k: x_k, a_{k-1} ... a_{k-M}, I_k, D_{k-1}, s_{k-1}, v_{k-1}, y_{k-1}, z_k.
    """
    nx = disc.phi.shape[0]
    n, nq = disc.delay_steps, ob.u_zoh.delay_steps
    nb = max(n, nq) + 1
    ib, ii = nx, nx + nb
    idd = ii + (1 if has_integral else 0)
    iv, iz = idd + 2, idd + 4
    dim = iz + 1
    if dim > _MAX_STABILITY_STATES:
        return None
    unit = np.eye(dim)
    y_row = unit[output_index]
    d_row = c.d_alpha * unit[idd] + c.d_gain * (-y_row - unit[idd + 1])
    v_row = ob.y_pole * unit[iv] + ob.y_prev * unit[iv + 1] + ob.y_now * y_row
    dhat_row = (y_row - v_row) * ob.inv_gain_tc - unit[iz]
    u_row = -c.kp * y_row + d_row - dhat_row + (unit[ii] if has_integral else 0.0)
    a_row = (1.0 - c.beta) * unit[ib] + c.beta * u_row

    def past(j: int) -> NDArray[np.float64]:  # a_{k-j} in terms of the state at t_k
        return np.asarray(a_row if j == 0 else unit[ib + j - 1])

    m = np.zeros((dim, dim))
    m[:nx, :nx] = disc.phi
    m[:nx] += np.outer(disc.gamma0, past(n)) + np.outer(disc.gamma1, past(n + 1))
    m[ib] = a_row
    m[ib + 1 : ib + nb] = unit[ib : ib + nb - 1]
    if has_integral:
        m[ii] = unit[ii] - c.ki_dt * y_row
    m[idd] = d_row
    m[idd + 1] = -y_row
    m[iv] = v_row
    m[iv + 1] = y_row
    m[iz] = (
        ob.u_pole * unit[iz]
        + float(ob.u_zoh.gamma0[0]) * past(nq)
        + float(ob.u_zoh.gamma1[0]) * past(nq + 1)
    )
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def simulate_with_observer(
    plant: IPDTModel | LinearModel | TransferFunctionModel,
    gains: ControllerGains,
    observer: DisturbanceObserver,
    *,
    t_end: float,
    dt: float,
    reference: Reference = 1.0,
    saturation: float | None = DEFAULT_SATURATION,
    rate_limit: float | None = None,
    actuator_time_constant: float = 0.0,
    derivative_on: Literal["measurement", "error"] = "measurement",
    extra_delay: float = 0.0,
    disturbance: LoadDisturbance | None = None,
    prefilter_time: float | None = None,
    prefilter_order: Literal[1, 2] = 1,
    anti_windup: Literal["back_calculation", "conditional", "none"] = "back_calculation",
    tracking_time: float | None = None,
    divergence_bound: float | None = None,
    saturation_window: float = 0.2,
) -> SimulationResult:
    """Simulate the sampled-data depth loop with PD/PID plus disturbance observer.

    The settings and the plant discretisation are those of :func:`auvdepth.simulate.simulate`
    (same keywords, same exact ZOH and fractional delays); the command becomes
    u_k = u_C,k - d_hat_k before the actuator.

    Parameters
    ----------
    plant : IPDTModel, LinearModel or TransferFunctionModel
        The simulated process; the observer keeps its own nominal K, d regardless.
    gains : ControllerGains
        PD (or PID) gains of u_C.
    observer : DisturbanceObserver
        lambda [s], nominal K [m/(s rad)] and d [s].
    t_end, dt, reference, saturation, rate_limit, actuator_time_constant, derivative_on,
    extra_delay, disturbance, prefilter_time, prefilter_order, anti_windup, tracking_time,
    divergence_bound
        As in :func:`auvdepth.simulate.simulate` ([s], [m], [rad], [rad/s], ...).
    saturation_window : float
        Final fraction of the run [-] examined for permanent saturation
        (:func:`permanent_saturation`).

    Returns
    -------
    SimulationResult
        ``stern_plane_command`` is u_k (the observer's correction included); a run that ends
        in permanent saturation says so in ``messages`` (``'permanent saturation: ...'``).

    Raises
    ------
    InputError
        Bad settings (see :func:`auvdepth.simulate.simulate`), an observer that is not a
        :class:`DisturbanceObserver`.

    Notes
    -----
    *Which u the observer sees.* The observer is fed the applied angle a_k (after travel and
    rate limits and the actuator lag), not the command. With the command, a saturated plane
    makes the observer read the excess u - a as a load, e^{-ds}(a - u), and its estimate
    integrates it through the positive feedback u -> Q e^{-ds} u -> -d_hat -> u, which is the
    loop that forms C_eq's integrator (1 - Q e^{-ds}): observer windup. With the applied angle
    that loop opens at the limit, (s/K) y - e^{-ds} a is still the load on the nominal plant,
    and d_hat stays a bounded estimate (the DOB analogue of back-calculation with tracking
    gain 1). In the linear regime a_k = u_k and both are the same.

    *Discretisation.* z = Q e^{-ds} a: a is held over each sample, so z is exact at the
    samples (delayed ZOH of 1/(lambda s + 1), fractional delays included,
    :func:`auvdepth.sampling.discretize_delayed_zoh`). (s/K) Q y = (y - v)/(K lambda) with
    v = y/(lambda s + 1): v is updated from the samples y_{k-1}, y_k as if y were linear
    between them (triangle hold), v_k = p v_{k-1} + (1 - p - b) y_{k-1} + b y_k with
    p = e^{-dt/lambda}, b = 1 - (1 - p) lambda/dt. This is exact when y is piecewise linear
    (the IPDT plant with its delay on the sample grid) and otherwise second order in dt.

    Examples
    --------
    >>> from auvdepth import ControllerGains, PAPER_IPDT
    >>> obs = DisturbanceObserver.from_ipdt(PAPER_IPDT, 1.0)
    >>> res = simulate_with_observer(PAPER_IPDT, ControllerGains(kp=0.2236, kd=0.3401), obs,
    ...     t_end=80.0, dt=0.01, reference=0.0, disturbance=LoadDisturbance.constant(0.035))
    >>> abs(res.metrics.steady_state_error) < 1e-6
    True
    """
    _check_observer(observer)
    setup = _setup_run(
        gains,
        t_end=t_end,
        dt=dt,
        reference=reference,
        saturation=saturation,
        rate_limit=rate_limit,
        actuator_time_constant=actuator_time_constant,
        derivative_on=derivative_on,
        extra_delay=extra_delay,
        prefilter_time=prefilter_time,
        prefilter_order=prefilter_order,
        anti_windup=anti_windup,
        tracking_time=tracking_time,
        divergence_bound=divergence_bound,
    )
    if disturbance is not None and not isinstance(disturbance, LoadDisturbance):
        raise InputError(
            f"disturbance must be a LoadDisturbance, got {type(disturbance).__name__}"
        )
    if not 0.0 < saturation_window <= 1.0:
        raise InputError(f"saturation_window must be in (0, 1], got {saturation_window!r}")
    time = setup.time
    messages = list(setup.messages)
    ss = _as_state_space(plant, setup.extra_delay)
    disc = discretize_delayed_zoh(ss.A, ss.B, setup.dt, ss.delay)
    ob = _discretize_observer(observer, setup.dt)
    if disc.delay_fraction > 0.0 or ob.u_zoh.delay_fraction > 0.0:
        messages.append(
            "a delay is a fractional number of samples (plant "
            f"{disc.delay_steps + disc.delay_fraction:.6g}, observer "
            f"{ob.u_zoh.delay_steps + ob.u_zoh.delay_fraction:.6g}); handled exactly "
            "(split ZOH step)"
        )
    messages.append(
        f"disturbance observer: lambda = {observer.time_constant:g} s on the nominal model "
        f"K = {observer.gain:g} m/(s rad), d = {observer.dead_time:g} s, fed the applied angle"
    )
    delta = None
    load = np.zeros_like(time)
    if disturbance is not None:
        delta = _disturbance_increments(disturbance, ss.A, ss.B, setup.dt, ss.delay, setup.n_steps)
        load = disturbance.value(time)
    out = _run_observer_loop(
        disc, ss.output_index, setup.coeffs, setup.reference, delta, setup.divergence_bound, ob
    )
    m = out.last_sample + 1
    if out.diverged:
        messages.append(
            f"the loop diverged: the plant state exceeded {setup.divergence_bound:g} at "
            f"t = {(out.last_sample + 1) * setup.dt:g} s; the series stop at t = {time[m - 1]:g} s"
        )
    rho = _observer_loop_spectral_radius(disc, ss.output_index, setup.coeffs, gains.ki != 0.0, ob)
    loop_stable = None if rho is None else rho < 1.0
    if rho is None:
        messages.append("stability of the linear loop not checked: the delay buffer is too long")
    elif not loop_stable:
        messages.append(
            f"the linear sampled-data loop is not asymptotically stable "
            f"(spectral radius {rho:.6g} >= 1)"
        )
    states = out.states
    depth = states[:, ss.output_index].copy()
    vehicle = ss.vehicle_indices
    step_time = setup.commands[-1][0]
    metrics = step_metrics(
        time[:m],
        setup.raw_reference[:m],
        depth,
        stern_plane=out.applied,
        saturation=setup.saturation,
        step_time=step_time if step_time <= time[m - 1] else None,
        disturbance_time=None if disturbance is None else disturbance.start_time,
    )
    result = SimulationResult(
        time=_readonly(time[:m].copy()),
        reference=_readonly(setup.raw_reference[:m].copy()),
        filtered_reference=_readonly(setup.reference[:m].copy()),
        depth=_readonly(depth),
        stern_plane=_readonly(out.applied),
        stern_plane_command=_readonly(out.command),
        disturbance=_readonly(load[:m].copy()),
        heave_velocity=None if vehicle is None else _readonly(states[:, vehicle[0]].copy()),
        pitch=None if vehicle is None else _readonly(states[:, vehicle[2]].copy()),
        pitch_rate=None if vehicle is None else _readonly(states[:, vehicle[1]].copy()),
        metrics=metrics,
        diverged=out.diverged,
        loop_stable=loop_stable,
        spectral_radius=rho,
        messages=tuple(messages),
        plant_kind=ss.kind,
        dt=setup.dt,
        input_delay=ss.delay,
        gains=gains,
    )
    return _flag_saturation(result, setup.saturation, disturbance, saturation_window)


def disturbance_estimate(observer: DisturbanceObserver, result: SimulationResult) -> FloatArray:
    """The observer's load estimate d_hat_k [rad] recomputed from a run's depth and angle.

    Parameters
    ----------
    observer : DisturbanceObserver
        The observer of the run.
    result : SimulationResult
        A run of :func:`simulate_with_observer` (its depth and applied angle feed the
        observer; the same discrete filters as in the simulation).

    Returns
    -------
    ndarray
        d_hat at the samples [rad], comparable with ``result.disturbance``.
    """
    from scipy.signal import lfilter

    _check_observer(observer)
    ob = _discretize_observer(observer, result.dt)
    y = np.asarray(result.depth, dtype=float)
    a = np.asarray(result.stern_plane, dtype=float)
    v = lfilter([ob.y_now, ob.y_prev], [1.0, -ob.y_pole], y)
    nq = ob.u_zoh.delay_steps
    b = np.zeros(nq + 3)
    b[nq + 1] = ob.u_zoh.gamma0[0]
    b[nq + 2] = ob.u_zoh.gamma1[0]
    z = lfilter(b, [1.0, -ob.u_pole], a)
    return np.asarray((y - v) * ob.inv_gain_tc - z, dtype=float)
