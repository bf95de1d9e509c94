"""The sampled-data depth loop: one per-sample law and one time loop for every simulator.

Per sample k, at t_k (the controller and the actuator run at the sample rate, their
output is held over [t_k, t_{k+1})):

1. measure y_k, the depth state of the plant at t_k;
2. :func:`control_step`: derivative (filtered, on the measurement or the error), the
   disturbance observer's estimate, the command u_k = kp e_k + I_k + D_k - d_hat_k, the
   stern-plane actuator (travel limit, rate limit, first-order lag) giving the applied angle
   a_k, and the integral update with anti-windup;
3. :func:`metrics_update`: the step metrics, streamed;
4. :func:`advance`: the plant from t_k to t_{k+1} driven by the delayed, held angle
   a_{k-n} (and a_{k-n-1} for a delay of n + f samples, 0 < f < 1): the exact ZOH step of
   a linear plant, or classical fourth-order Runge-Kutta of the nonlinear depth-plane
   equations (:func:`auvdepth.nonlinear.depth_plane_rhs`), split at the switching instant
   for a fractional delay;
5. stop when the state leaves the divergence bound.

:func:`run_loop` is this loop. It is plain Python over scalars; the same functions also
run, unchanged, over arrays of lanes (the numpy batch, :mod:`auvdepth.simulation.batch`),
and numba compiles them as they stand (:func:`auvdepth.jit.compiled`). Every simulator
(linear, with observer, nonlinear, batched) calls it; they differ only in the plant.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..controller import ControllerGains
from ..errors import InputError
from ..jit import compiled, jitable, prange, python_only, select
from ..nonlinear import depth_plane_rhs

__all__ = [
    "ANTI_WINDUP_CODES",
    "METRIC_NAMES",
    "DiscretePlant",
    "LoopCoefficients",
    "MetricSettings",
    "advance",
    "control_step",
    "loop_coefficients",
    "metrics_finish",
    "metrics_start",
    "metrics_update",
    "record_metrics",
    "run_lanes",
    "run_loop",
]

FloatArray = NDArray[np.float64]

#: Anti-windup schemes and their codes in :class:`LoopCoefficients`.
ANTI_WINDUP_CODES = {"none": 0, "back_calculation": 1, "conditional": 2}
_BACK_CALCULATION, _CONDITIONAL = 1, 2

#: Plant kinds of :class:`DiscretePlant`.
LINEAR, NONLINEAR, EXTERNAL = 0, 1, 2

# controller state: integral, derivative, previous derivative signal, previous applied
# angle, observer filter state v, previous measurement, observer z = Q e^{-ds} a
_I, _D, _S, _A, _V, _Y, _Z = range(7)
N_CONTROLLER_STATES = 7

#: Per-run metrics, in the order of :func:`metrics_finish`'s output.
METRIC_NAMES: tuple[str, ...] = (
    "rise_time",
    "settling_time",
    "overshoot_percent",
    "peak_stern_plane",
    "iae",
    "ise",
    "steady_state_error",
    "time_in_saturation",
)
_RISE, _SETTLE, _OVERSHOOT, _PEAK, _IAE, _ISE, _SSE, _SAT = range(8)
# streaming accumulators (beyond the ones named above)
_Y0, _SIZE, _PPREV, _T10, _T90, _PMAX, _JOUT, _DOUT, _DAFTER, _TOUT, _TAFTER = range(8, 19)
_AEPREV, _SEPREV, _ATLIMIT = range(19, 22)
N_ACCUMULATORS = 22


class LoopCoefficients(NamedTuple):
    """Per-sample coefficients of the discrete controller, actuator and observer.

    Built by :func:`loop_coefficients`; the equations are in
    the Notes of :func:`auvdepth.simulate.simulate`.
    """

    kp: float  # [rad/m]
    ki_dt: float  # ki dt [rad/m]
    d_alpha: float  # derivative filter pole e^{-dt/Tf} [-]
    d_gain: float  # kd (1 - alpha) / dt [rad/m]
    on_error: bool  # derivative of the error (else of -y)
    anti_windup: int  # ANTI_WINDUP_CODES
    tracking_gain: float  # dt / Tt, at most 1 [-]
    saturation: float  # travel limit [rad], inf for none
    rate_band: float  # reachable change per sample [rad], inf for none
    beta: float  # actuator lag 1 - e^{-dt/Ta}, 1 for none [-]
    limit_on_state: bool  # travel limit on the actuator state (else on the command)
    observer: bool  # disturbance observer on
    ob_y_pole: float  # e^{-dt/lambda}
    ob_y_prev: float  # weight of y_{k-1}
    ob_y_now: float  # weight of y_k
    ob_inv_gain_tc: float  # 1 / (K lambda) [rad s/m / s]
    ob_u_pole: float  # pole of Q e^{-ds} on the held applied angle
    ob_h0: float  # its input weights
    ob_h1: float
    ob_delay_steps: int  # whole samples of the observer's nominal delay


class DiscretePlant(NamedTuple):
    """The plant step of :func:`advance` (linear ZOH or nonlinear RK4)."""

    kind: int  # LINEAR, NONLINEAR or EXTERNAL (a Python-only reference step)
    output_index: int  # depth state
    delay_steps: int  # n
    delay_fraction: float  # f [-]
    dt: float  # [s]
    phi: FloatArray  # linear: e^{A dt}, (nx, nx)
    gamma0: FloatArray  # linear: input vectors, (nx,)
    gamma1: FloatArray
    load: FloatArray  # linear: per-step load response (K - 1, nx) or (0, nx)
    rhs: FloatArray  # nonlinear: coefficients of depth_plane_rhs
    load_step: FloatArray  # nonlinear: (start [s], magnitude [rad], rate [rad/s]) or empty
    bound: float  # divergence bound: |x| (linear), |w| (nonlinear)


class MetricSettings(NamedTuple):
    """What :func:`metrics_update` measures: the step at ``step_index`` to ``final``."""

    step_index: int
    initial: float  # depth before the step [m]; NaN: the depth at the step
    final: float  # target [m]
    band: float  # settling band, fraction of the step [-]
    saturation_threshold: float  # |a| at or above this counts as saturated [rad]


def loop_coefficients(
    gains: ControllerGains,
    dt: float,
    derivative_on: str = "measurement",
    saturation: float | None = None,
    rate_limit: float | None = None,
    actuator_time_constant: float = 0.0,
    anti_windup: str = "back_calculation",
    tracking_time: float | None = None,
    limit_on: str = "command",
    observer: Any = None,
) -> LoopCoefficients:
    """The discrete coefficients of the law for sample time ``dt`` [s].

    ``saturation`` [rad] and ``rate_limit`` [rad/s] are None for none;
    ``actuator_time_constant`` [s] is 0 for none; ``limit_on`` is ``'command'`` (the travel
    limit clips the command before the lag) or ``'state'`` (it clips the actuator's state,
    as MSS DSRV.py and remus100.py do); ``observer`` is a discretised disturbance observer
    (:func:`auvdepth.observer_simulation.discretize_observer`) or None.
    """
    tf = gains.derivative_filter_time
    alpha = math.exp(-dt / tf) if tf > 0.0 else 0.0
    beta = -math.expm1(-dt / actuator_time_constant) if actuator_time_constant > 0.0 else 1.0
    tracking_gain = 0.0
    if gains.ki != 0.0 and anti_windup == "back_calculation":
        if tracking_time is None:
            if gains.kp <= 0.0:
                raise InputError(
                    "give tracking_time [s] for back-calculation anti-windup; the default "
                    "(Ti = kp/ki, sqrt(Ti Td) with derivative action) needs kp > 0"
                )
            ti = abs(gains.kp / gains.ki)
            tracking_time = math.sqrt(ti * gains.kd / gains.kp) if gains.kd > 0.0 else ti
        tracking_gain = min(dt / tracking_time, 1.0)
    on_state = limit_on == "state"
    band = math.inf if rate_limit is None else rate_limit * dt / (1.0 if on_state else beta)
    ob = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) if observer is None else observer.coefficients
    return LoopCoefficients(
        kp=gains.kp,
        ki_dt=gains.ki * dt,
        d_alpha=alpha,
        d_gain=gains.kd * (1.0 - alpha) / dt,
        on_error=derivative_on == "error",
        anti_windup=ANTI_WINDUP_CODES[anti_windup if gains.ki != 0.0 else "none"],
        tracking_gain=tracking_gain,
        saturation=math.inf if saturation is None else saturation,
        rate_band=band,
        beta=beta,
        limit_on_state=on_state,
        observer=observer is not None,
        ob_y_pole=ob[0],
        ob_y_prev=ob[1],
        ob_y_now=ob[2],
        ob_inv_gain_tc=ob[3],
        ob_u_pole=ob[4],
        ob_h0=ob[5],
        ob_h1=ob[6],
        ob_delay_steps=0 if observer is None else observer.delay_steps,
    )


# --------------------------------------------------------------------------- the law


@jitable
def control_step(c: LoopCoefficients, st: Any, y: Any, r: Any) -> tuple[Any, Any]:
    """One sample of controller, observer and actuator; updates ``st`` in place.

    Returns the command u_k and the applied angle a_k [rad]. ``y`` and ``r`` are the
    measured and the (pre-filtered) commanded depth [m]: scalars, or arrays of lanes with
    ``st`` of shape (7, lanes).
    """
    e = r - y
    s = e if c.on_error else -y
    d = c.d_alpha * st[_D] + c.d_gain * (s - st[_S])
    st[_D] = d
    st[_S] = s
    u = c.kp * e + st[_I] + d
    if c.observer:
        v = c.ob_y_pole * st[_V] + c.ob_y_prev * st[_Y] + c.ob_y_now * y
        st[_V] = v
        st[_Y] = y
        u = u - ((y - v) * c.ob_inv_gain_tc - st[_Z])
    a_prev = st[_A]
    lo = np.maximum(a_prev - c.rate_band, -c.saturation)
    hi = np.minimum(a_prev + c.rate_band, c.saturation)
    if c.limit_on_state:  # the lag's state is limited: a_k = clip(lag(u_k))
        free = u if c.beta == 1.0 else a_prev + c.beta * (u - a_prev)
        a = np.minimum(np.maximum(free, lo), hi)
        w = select(a == free, u, a_prev + (a - a_prev) / c.beta)
    else:  # the command is limited, then lagged: a_k = lag(clip(u_k))
        w = np.minimum(np.maximum(u, lo), hi)
        a = w if c.beta == 1.0 else a_prev + c.beta * (w - a_prev)
    ie = c.ki_dt * e
    if c.anti_windup == _BACK_CALCULATION:
        st[_I] += ie + c.tracking_gain * (w - u)
    elif c.anti_windup == _CONDITIONAL:
        st[_I] += select((w != u) & (ie * (u - w) > 0.0), 0.0, ie)
    elif c.ki_dt != 0.0:
        st[_I] += ie
    st[_A] = a
    return u, a


# --------------------------------------------------------------------------- metrics


@jitable
def metrics_start(m: Any) -> None:
    """Reset the accumulators ``m`` (shape (N_ACCUMULATORS,) or (N_ACCUMULATORS, lanes))."""
    m[:] = 0.0
    m[_T10] = np.nan
    m[_T90] = np.nan
    m[_PMAX] = -np.inf
    m[_JOUT] = -1.0


@jitable
def _crossing(m: Any, slot: int, level: float, p: Any, first: bool, t: float, t0: float) -> None:
    # first time the progress p reaches ``level``, interpolated linearly between samples
    dp = p - m[_PPREV]
    at = t if first else t0 + (t - t0) * (level - m[_PPREV]) / select(dp == 0.0, 1.0, dp)
    m[slot] = select((m[slot] != m[slot]) & (p >= level), at, m[slot])


@jitable
def metrics_update(
    m: Any, ms: MetricSettings, k: int, t: float, t_prev: float, y: Any, e: Any, a: Any
) -> None:
    """Add sample k at time ``t`` [s] (the previous at ``t_prev``): depth ``y`` [m],
    error ``e`` = command - depth [m], applied angle ``a`` [rad]."""
    h = t - t_prev
    ae = np.abs(e)
    se = e * e
    m[_IAE] += h * (ae + m[_AEPREV])
    m[_ISE] += h * (se + m[_SEPREV])
    m[_AEPREV] = ae
    m[_SEPREV] = se
    m[_SSE] = e
    aa = np.abs(a)
    m[_PEAK] = np.maximum(m[_PEAK], aa)
    m[_SAT] += h * m[_ATLIMIT]
    m[_ATLIMIT] = select(aa >= ms.saturation_threshold, 1.0, 0.0)
    k0 = ms.step_index
    if k == k0:
        m[_Y0] = y if ms.initial != ms.initial else ms.initial + 0.0 * y
        m[_SIZE] = ms.final - m[_Y0]
    if k >= k0:
        size = m[_SIZE]
        p = (y - m[_Y0]) / select(size == 0.0, 1.0, size)  # 0 at the start, 1 at the target
        _crossing(m, _T10, 0.1, p, k == k0, t, t_prev)
        _crossing(m, _T90, 0.9, p, k == k0, t, t_prev)
        m[_PMAX] = np.maximum(m[_PMAX], p)
        dev = np.abs(p - 1.0)
        outside = dev > ms.band
        after = np.logical_not(outside) & (m[_JOUT] == k - 1)
        m[_DAFTER] = select(after, dev, m[_DAFTER])
        m[_TAFTER] = select(after, t, m[_TAFTER])
        m[_JOUT] = select(outside, k, m[_JOUT])
        m[_DOUT] = select(outside, dev, m[_DOUT])
        m[_TOUT] = select(outside, t, m[_TOUT])
        m[_PPREV] = p


@jitable
def metrics_finish(m: Any, ms: MetricSettings, n: int, t_step: float, out: Any) -> None:
    """The metrics of METRIC_NAMES into ``out`` after ``n`` samples (NaN: undefined).

    Rise time 10-90 %, 2 % settling time (from the step at ``t_step`` [s] until the depth
    stays in the band, interpolated), overshoot [%], peak |a| [rad], IAE [m s] and ISE
    [m^2 s] by the trapezoidal rule, final error [m], time at the travel limit [s].
    """
    defined = (m[_SIZE] != 0.0) & (n - ms.step_index >= 2)
    nan = np.nan
    out[_RISE] = select(defined, m[_T90] - m[_T10], nan)
    den = m[_DOUT] - m[_DAFTER]
    frac = (m[_DOUT] - ms.band) / select(den == 0.0, 1.0, den)
    s = m[_TOUT] + (m[_TAFTER] - m[_TOUT]) * frac
    settle = select(m[_JOUT] < 0.0, t_step, select(m[_JOUT] == n - 1, nan, s)) - t_step
    out[_SETTLE] = select(defined, settle, nan)
    out[_OVERSHOOT] = select(defined, 100.0 * np.maximum(0.0, m[_PMAX] - 1.0), nan)
    out[_PEAK] = m[_PEAK]
    out[_IAE] = m[_IAE] / 2.0
    out[_ISE] = m[_ISE] / 2.0
    out[_SSE] = m[_SSE]
    out[_SAT] = m[_SAT] if math.isfinite(ms.saturation_threshold) else nan + 0.0 * m[_SAT]


@jitable
def record_metrics(
    ms: MetricSettings, time: FloatArray, raw: FloatArray, y: FloatArray, a: FloatArray
) -> FloatArray:
    """:func:`metrics_finish` of a whole record (``a`` may be empty: peak 0)."""
    m = np.empty(N_ACCUMULATORS)
    metrics_start(m)
    n = time.shape[0]
    for k in range(n):
        ak = a[k] if a.shape[0] > 0 else 0.0
        metrics_update(
            m, ms, k, time[k], time[k - 1] if k > 0 else time[0], y[k], raw[k] - y[k], ak
        )
    out = np.empty(len(METRIC_NAMES))
    metrics_finish(m, ms, n, time[min(ms.step_index, n - 1)], out)
    return out


# --------------------------------------------------------------------------- the plant


@python_only
def _external_step(hook: Any, x: FloatArray, xn: FloatArray, d: float, t: float, h: float) -> None:
    hook(x, xn, d, t, h)  # a reference integrator written in Python (scipy)


@jitable
def _rk4(
    plant: DiscretePlant, hook: Any, x: FloatArray, xn: FloatArray, d: float, t: float, h: float
) -> None:
    # classical RK4 over [t, t + h] with the stern plane held at d (the load added)
    if plant.kind == EXTERNAL:
        _external_step(hook, x, xn, d, t, h)
        return
    c = plant.rhs
    ld = plant.load_step
    t_on = (plant.delay_steps + plant.delay_fraction) * plant.dt  # the load passes the delay
    w, q, th = x[0], x[1], x[2]
    k = np.zeros((4, 4))  # the stage derivatives; row -1 (still 0) makes stage 0 start at x
    for i in range(4):
        hi = 0.0 if i == 0 else (h if i == 3 else 0.5 * h)
        di = d
        if ld.shape[0] > 0 and t + hi - t_on >= ld[0]:
            di = d + ld[1] + ld[2] * (t + hi - t_on - ld[0])
        p = k[i - 1]
        f = depth_plane_rhs(c, w + hi * p[0], q + hi * p[1], th + hi * p[2], di)
        k[i, 0], k[i, 1], k[i, 2], k[i, 3] = f
    for j in range(4):
        xn[j] = x[j] + h / 6.0 * (k[0, j] + 2.0 * (k[1, j] + k[2, j]) + k[3, j])


@jitable
def advance(
    plant: DiscretePlant,
    hook: Any,
    x: FloatArray,
    xn: FloatArray,
    a0: float,
    a1: float,
    k: int,
    t: float,
) -> bool:
    """x_{k+1} into ``xn`` from x_k with the held inputs a_{k-n} = a0, a_{k-n-1} = a1.

    Returns False when the new state leaves the divergence bound (or is not finite).
    """
    nx = x.shape[0]
    if plant.kind == LINEAR:
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += plant.phi[i, j] * x[j]
            acc += plant.gamma0[i] * a0
            if plant.delay_fraction > 0.0:
                acc += plant.gamma1[i] * a1
            if plant.load.shape[0] > 0:
                acc += plant.load[k, i]
            xn[i] = acc
        norm2 = 0.0
        for i in range(nx):
            norm2 += xn[i] * xn[i]
        return norm2 < plant.bound * plant.bound  # also False for inf and nan
    dt = plant.dt
    if plant.delay_fraction > 0.0:  # a_{k-n-1} until t + f dt, then a_{k-n}
        early = plant.delay_fraction * dt
        mid = np.empty(4)
        _rk4(plant, hook, x, mid, a1, t, early)
        _rk4(plant, hook, mid, xn, a0, t + early, dt - early)
    else:
        _rk4(plant, hook, x, xn, a0, t, dt)
    w, q, th, z = xn[0], xn[1], xn[2], xn[3]
    return abs(th) < 0.5 * math.pi and abs(w) < plant.bound and abs(q) < 1e6 and abs(z) < 1e9


# --------------------------------------------------------------------------- the loop


@jitable
def run_loop(
    plant: DiscretePlant,
    c: LoopCoefficients,
    x0: FloatArray,
    reference: FloatArray,
    raw_reference: FloatArray,
    time: FloatArray,
    ms: MetricSettings,
    hook: Any,
    states: FloatArray,
    depth: FloatArray,
    command: FloatArray,
    applied: FloatArray,
    envelope: FloatArray,
    metrics: FloatArray,
) -> tuple[int, bool]:
    """The closed loop from x0 over the samples of ``time``; returns (samples run, diverged).

    Outputs are filled where given (an array of length 0 is not filled): ``states`` (K, nx),
    ``depth``, ``command`` u_k and ``applied`` a_k (K,), ``envelope`` (2, K) running minimum
    and maximum of the depth, ``metrics`` the streamed :data:`METRIC_NAMES`. A diverged run
    stops after the last sample inside the bound.
    """
    n_samples = reference.shape[0]
    out = plant.output_index
    n = plant.delay_steps
    nq = c.ob_delay_steps
    size = max(n, nq) + 2
    ring = np.zeros(size)  # a_{k - size + 1} ... a_k
    x = x0.copy()
    xn = np.empty_like(x0)
    st = np.zeros(N_CONTROLLER_STATES)
    st[_S] = -x[out]  # before t_0 the command is 0: both derivative signals are -y_0
    acc = np.empty(N_ACCUMULATORS)
    metrics_start(acc)
    last = n_samples - 1
    diverged = False
    for k in range(n_samples):
        y = x[out]
        u, a = control_step(c, st, y, reference[k])
        if states.shape[0] > 0:
            states[k, :] = x
        if depth.shape[0] > 0:
            depth[k] = y
        if command.shape[0] > 0:
            command[k] = u
        if applied.shape[0] > 0:
            applied[k] = a
        if envelope.shape[0] > 0:
            envelope[0, k] = min(envelope[0, k], y)
            envelope[1, k] = max(envelope[1, k], y)
        if metrics.shape[0] > 0:
            t_prev = time[k - 1] if k > 0 else time[0]
            metrics_update(acc, ms, k, time[k], t_prev, y, raw_reference[k] - y, a)
        ring[k % size] = a
        if k == last:
            break
        a0 = ring[(k - n) % size] if k >= n else 0.0
        a1 = ring[(k - n - 1) % size] if k >= n + 1 else 0.0
        if c.observer:  # z_{k+1} = q z_k + h0 a_{k-m} + h1 a_{k-m-1}
            z0 = ring[(k - nq) % size] if k >= nq else 0.0
            z1 = ring[(k - nq - 1) % size] if k >= nq + 1 else 0.0
            st[_Z] = c.ob_u_pole * st[_Z] + c.ob_h0 * z0 + c.ob_h1 * z1
        inside = advance(plant, hook, x, xn, a0, a1, k, time[k])
        x, xn = xn, x
        if not inside:
            diverged = True
            last = k
            break
    if metrics.shape[0] > 0:
        metrics_finish(acc, ms, last + 1, time[min(ms.step_index, last)], metrics)
    return last + 1, diverged


def run_lanes(
    phi: FloatArray,
    gamma0: FloatArray,
    gamma1: FloatArray,
    delay_steps: Any,
    delay_fraction: FloatArray,
    output_index: int,
    bound: float,
    dt: float,
    c: LoopCoefficients,
    reference: FloatArray,
    raw_reference: FloatArray,
    time: FloatArray,
    ms: MetricSettings,
    keep_slot: Any,
    depth: FloatArray,
    applied: FloatArray,
    envelope: FloatArray,
    metrics: FloatArray,
    samples: Any,
) -> None:
    """:func:`run_loop` for each of N linear plants (variant i: ``phi[i]``, ...), in blocks.

    Lane i fills ``metrics[i]``, ``samples[i]`` (samples run; fewer after a divergence) and,
    if ``keep_slot[i] >= 0``, the rows of ``depth`` and ``applied``; block b keeps the
    running depth envelope ``envelope[b]`` (2, K). Compiled with ``prange`` over the
    blocks: a lane's numbers do not depend on the blocks or the threads.
    """
    n_plants, nx = gamma0.shape
    n_blocks = envelope.shape[0]
    empty = np.zeros(0)
    no_load = np.zeros((0, nx))
    no_states = np.zeros((0, nx))
    for b in prange(n_blocks):
        for i in range(b * n_plants // n_blocks, (b + 1) * n_plants // n_blocks):
            plant = DiscretePlant(
                LINEAR, output_index, delay_steps[i], delay_fraction[i], dt,
                phi[i], gamma0[i], gamma1[i], no_load, empty, empty, bound,
            )  # fmt: skip
            slot = keep_slot[i]
            d = depth[slot] if slot >= 0 else empty
            a = applied[slot] if slot >= 0 else empty
            m, _ = run_loop(
                plant, c, np.zeros(nx), reference, raw_reference, time, ms, None, no_states,
                d, empty, a, envelope[b], metrics[i],
            )  # fmt: skip
            samples[i] = m


#: The compiled loop, record metrics and lanes (None without numba).
run_loop_compiled = compiled(run_loop)
record_metrics_compiled = compiled(record_metrics)
run_lanes_compiled = compiled(run_lanes, parallel=True)
