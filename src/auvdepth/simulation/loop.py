"""The sampled-data depth loop: one per-sample law and one time loop for every simulator.

Per sample k, at t_k (the controller and the actuator run at the sample rate, their
output is held over [t_k, t_{k+1})):

1. measure y_k, the depth state of the plant at t_k;
2. :func:`control_step`: derivative (filtered, on the measurement or the error), the
   disturbance observer's estimate, the command u_k = kp e_k + I_k + D_k - d_hat_k, the
   stern-plane actuator (travel limit, rate limit, first-order lag) giving the applied angle
   a_k, and the integral update with anti-windup;
3. :func:`~auvdepth.simulation.metrics.metrics_update`: the step metrics, streamed
   (:func:`~auvdepth.simulation.metrics.metrics_finish` gives them at the end);
4. :func:`advance`: the plant from t_k to t_{k+1} driven by the delayed, held angle
   a_{k-n} (and a_{k-n-1} for a delay of n + f samples, 0 < f < 1): the exact ZOH step of
   a linear plant, or classical fourth-order Runge-Kutta of the nonlinear depth-plane
   equations (:func:`auvdepth.models.nonlinear.depth_plane_rhs`), split at the switching instant
   for a fractional delay;
5. stop when the state leaves the divergence bound.

:func:`run_loop` is this loop, plain Python that numba compiles as it stands
(:func:`auvdepth.jit.compiled`). Its loops over lanes take one lane per pass when compiled
and, interpreted, all the lanes at once as numpy arrays (:func:`auvdepth.jit.lanes`): the
numpy batch (:mod:`auvdepth.simulation.batch`) is the same function. Every simulator
(linear, with observer, nonlinear, batched) calls it; they differ only in the plant.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from auvdepth.jit import compiled, jitable, lane_columns, lanes, python_only, select
from auvdepth.models.nonlinear import depth_plane_rhs
from auvdepth.simulation.metrics import (
    N_ACCUMULATORS,
    MetricSettings,
    metrics_start,
    metrics_update,
)

__all__ = [
    "ANTI_WINDUP_CODES",
    "DiscretePlant",
    "LoopCoefficients",
    "advance",
    "control_step",
    "run_loop",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Anti-windup schemes and their codes in :class:`LoopCoefficients`.
ANTI_WINDUP_CODES = {"none": 0, "back_calculation": 1, "conditional": 2}
_BACK_CALCULATION, _CONDITIONAL = 1, 2

#: Most lanes of one :func:`run_loop` call. Its per-lane work arrays have this many
#: columns, a compile-time constant: the rows of a state array then lie at known distances,
#: and the compiler runs each loop over lanes several lanes at a time.
LANES = 64

#: Plant kinds of :class:`DiscretePlant`.
LINEAR, NONLINEAR, EXTERNAL = 0, 1, 2

# controller state: integral, derivative, previous derivative signal, previous applied
# angle, observer filter state v, previous measurement, observer z = Q e^{-ds} a, the
# inner (pitch) loop's integral and the pitch command of a cascade
_I, _D, _S, _A, _V, _Y, _Z, _J, _C = range(9)
N_CONTROLLER_STATES = 9


class LoopCoefficients(NamedTuple):
    """Per-sample coefficients of the discrete controller, actuator and observer.

    Built by :func:`auvdepth.simulation.inputs.loop_coefficients`; the equations are in
    the Notes of :func:`auvdepth.simulation.linear.simulate`.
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
    cascade: bool  # the depth law's output is a pitch command for an inner pitch loop
    pitch_limit: float  # |theta_c| limit [rad], inf for none
    pitch_kp: float  # inner loop [-]
    pitch_ki_dt: float  # inner ki dt [-]
    pitch_kd: float  # inner gain on the measured pitch rate [s]
    pitch_tracking_gain: float  # inner back-calculation dt / Tt [-]


class DiscretePlant(NamedTuple):
    """The plants of :func:`advance`, one per lane (linear ZOH or nonlinear RK4)."""

    kind: int  # LINEAR, NONLINEAR or EXTERNAL (a Python-only reference step)
    output_index: int  # depth state
    pitch_index: int  # theta state (-1: none, a plant without pitch)
    rate_index: int  # q state (-1: none)
    delay_steps: IntArray  # n per lane
    delay_fraction: FloatArray  # f [-] per lane
    dt: float  # [s]
    phi: FloatArray  # linear: e^{A dt}, (nx, nx, lanes): lanes last, as every lane array
    gamma0: FloatArray  # linear: input vectors, (nx, lanes)
    gamma1: FloatArray
    load: FloatArray  # linear, one lane: per-step load response (K - 1, nx) or (0, nx)
    rhs: FloatArray  # nonlinear: coefficients of depth_plane_rhs, (lanes, 24)
    load_step: FloatArray  # nonlinear: (start [s], magnitude [rad], rate [rad/s]) or empty
    bound: float  # divergence bound: |x| (linear), |w| (nonlinear)


# --------------------------------------------------------------------------- the law


@jitable(inline=True)
def _integral_step(anti_windup: int, gain: float, ie: Any, w: Any, u: Any) -> Any:
    # the integral's increment: ie, less what anti-windup takes while w (the limited
    # output) differs from u (back-calculation with tracking gain dt/Tt, or conditional)
    back = ie + gain * (w - u)
    held = select((w != u) & (ie * (u - w) > 0.0), 0.0, ie)
    return select(
        anti_windup == _BACK_CALCULATION, back, select(anti_windup == _CONDITIONAL, held, ie)
    )


@jitable(inline=True)
def control_step(
    c: LoopCoefficients, st: Any, i: Any, y: Any, r: Any, pitch: Any, rate: Any
) -> tuple[Any, Any]:
    """One sample of controller, observer and actuator of lane ``i``; updates its state
    ``st[:, i]`` (``st`` of shape (9, lanes)) in place.

    Returns the command u_k and the applied angle a_k [rad]. ``y`` and ``r`` are the
    measured and the (pre-filtered) commanded depth [m], ``pitch`` and ``rate`` the
    measured theta [rad] and q [rad/s] (used by a cascade only): scalars, or arrays over
    the lanes with ``i = slice(None)`` (the same code, vectorised by numpy). Every state is
    read and written on every call and the options only pick values, so that the compiled
    loop over lanes runs several lanes at a time.
    """
    e = r - y
    s = select(c.on_error, e, -y)
    d = c.d_alpha * st[_D, i] + c.d_gain * (s - st[_S, i])
    st[_D, i] = d
    st[_S, i] = s
    u = c.kp * e + st[_I, i] + d
    ie = c.ki_dt * e
    # a cascade: u is the pitch command of the inner loop, limited to +-pitch_limit (the
    # states are read and written whatever the options, which pick values only)
    tc = np.minimum(np.maximum(u, -c.pitch_limit), c.pitch_limit)
    st[_C, i] = tc
    inner_integral, v_prev, y_prev, z = st[_J, i], st[_V, i], st[_Y, i], st[_Z, i]
    outer = ie
    if c.cascade:
        outer = _integral_step(c.anti_windup, c.tracking_gain, ie, tc, u)
        ep = tc - pitch
        u = c.pitch_kp * ep + inner_integral - c.pitch_kd * rate
        ie = c.pitch_ki_dt * ep
    # the disturbance observer (its filter stays at rest when it is off)
    v = c.ob_y_pole * v_prev + c.ob_y_prev * y_prev + c.ob_y_now * y
    st[_V, i] = v
    st[_Y, i] = y
    if c.observer:
        u = u - ((y - v) * c.ob_inv_gain_tc - z)
    # the stern-plane actuator: the travel limit on the lag's state, a_k = clip(lag(u_k)),
    # or on the command, a_k = lag(clip(u_k)); w is the limited command
    a_prev = st[_A, i]
    lo = np.maximum(a_prev - c.rate_band, -c.saturation)
    hi = np.minimum(a_prev + c.rate_band, c.saturation)
    if c.limit_on_state:
        free = select(c.beta == 1.0, u, a_prev + c.beta * (u - a_prev))
        a = np.minimum(np.maximum(free, lo), hi)
        w = select(a == free, u, a_prev + (a - a_prev) / c.beta)
    else:
        w = np.minimum(np.maximum(u, lo), hi)
        a = select(c.beta == 1.0, w, a_prev + c.beta * (w - a_prev))
    gain = select(c.cascade, c.pitch_tracking_gain, c.tracking_gain)
    inner = _integral_step(c.anti_windup, gain, ie, w, u)
    st[_I, i] += select(c.cascade, outer, inner)
    st[_J, i] += select(c.cascade, inner, 0.0)
    st[_A, i] = a
    return u, a


# --------------------------------------------------------------------------- the plant


@jitable
def _rk4(
    plant: DiscretePlant,
    i: int,
    hook: Any,
    x: FloatArray,
    xn: FloatArray,
    li: int,
    d: float,
    t: float,
    h: float,
) -> None:
    # classical RK4 of lane i (column li of x, xn) over [t, t + h], stern plane held at d
    if plant.kind == EXTERNAL:
        _external_step(hook, x, xn, li, d, t, h)
        return
    c = plant.rhs[i]
    ld = plant.load_step
    t_on = (plant.delay_steps[i] + plant.delay_fraction[i]) * plant.dt  # the load's delay
    w, q, th = x[0, li], x[1, li], x[2, li]
    k = np.zeros((4, 4))  # the stage derivatives; row -1 (still 0) makes stage 0 start at x
    for j in range(4):
        hj = 0.0 if j == 0 else (h if j == 3 else 0.5 * h)
        dj = d
        if ld.shape[0] > 0 and t + hj - t_on >= ld[0]:  # the load, behind the input delay
            dj = d + ld[1] + ld[2] * (t + hj - t_on - ld[0])
        k[j, 0], k[j, 1], k[j, 2], k[j, 3] = depth_plane_rhs(
            c, w + hj * k[j - 1, 0], q + hj * k[j - 1, 1], th + hj * k[j - 1, 2], dj
        )
    for j in range(4):
        xn[j, li] = x[j, li] + h / 6.0 * (k[0, j] + 2.0 * (k[1, j] + k[2, j]) + k[3, j])


@python_only
def _external_step(hook: Any, x: Any, xn: Any, li: int, d: float, t: float, h: float) -> None:
    xn[:, li] = hook(x[:, li], d, t, h)  # a reference integrator written in Python (scipy)


@jitable
def advance(
    plant: DiscretePlant,
    hook: Any,
    x: FloatArray,
    xn: FloatArray,
    work: FloatArray,
    a0: FloatArray,
    a1: FloatArray,
    k: int,
    t: float,
    inside: Any,
) -> None:
    """x_{k+1} of every lane (columns of ``x``) into ``xn``, with the held inputs
    a_{k-n} = a0 and a_{k-n-1} = a1 of each lane; ``inside[i]`` becomes False for a lane
    that leaves the divergence bound (or whose state is not finite); ``work``: scratch."""
    nx, width = x.shape[0], min(inside.shape[0], x.shape[1])
    if plant.kind == LINEAR:  # x_{k+1} = phi x_k + gamma0 a_{k-n} + gamma1 a_{k-n-1} + load_k
        phi, g0, g1, load = plant.phi, plant.gamma0, plant.gamma1, plant.load  # (hoisted)
        norm2 = work[0]
        for li in lanes(width):
            norm2[li] = 0.0
        for r in range(nx):
            for li in lanes(width):
                xn[r, li] = phi[r, 0, li] * x[0, li]
            for j in range(1, nx):
                for li in lanes(width):
                    xn[r, li] += phi[r, j, li] * x[j, li]
            for li in lanes(width):  # (gamma1 = 0 for a lane without a fractional delay)
                xn[r, li] += g0[r, li] * a0[li]
                xn[r, li] += g1[r, li] * a1[li]
            if load.shape[0] > 0:
                for li in lanes(width):
                    xn[r, li] += load[k, r]
            for li in lanes(width):
                norm2[li] += xn[r, li] * xn[r, li]
        for li in lanes(width):
            inside[li] = norm2[li] < plant.bound * plant.bound  # also False for inf and nan
        return
    for li in range(width):
        frac = plant.delay_fraction[li]
        if frac > 0.0:  # a_{k-n-1} until t + f dt, then a_{k-n}
            early = frac * plant.dt
            _rk4(plant, li, hook, x, work, li, a1[li], t, early)
            _rk4(plant, li, hook, work, xn, li, a0[li], t + early, plant.dt - early)
        else:
            _rk4(plant, li, hook, x, xn, li, a0[li], t, plant.dt)
        w, q, th, z = xn[0, li], xn[1, li], xn[2, li], xn[3, li]
        inside[li] = (
            abs(th) < 0.5 * math.pi and abs(w) < plant.bound and abs(q) < 1e6 and abs(z) < 1e9
        )


# --------------------------------------------------------------------------- the loop


@jitable
def run_loop(
    plant: DiscretePlant,
    c: LoopCoefficients,
    reference: FloatArray,
    raw_reference: FloatArray,
    time: FloatArray,
    ms: MetricSettings,
    hook: Any,
    x0: FloatArray,
    kept: IntArray,
    states: FloatArray,
    depth: FloatArray,
    command: FloatArray,
    applied: FloatArray,
    pitch_command: FloatArray,
    envelope: FloatArray,
    metrics: FloatArray,
    samples: IntArray,
) -> None:
    """The closed loop of every lane i of ``plant`` (a column of its arrays; compiled, at
    most :data:`LANES` of them).

    Each lane starts from ``x0[:, i]`` (nx, lanes) and runs the same arithmetic whatever
    the other lanes (the samples are the outer loop, the lanes the inner one); it stops
    after its last sample inside the divergence bound, and ``samples[i]`` is the number of
    samples it ran. Outputs with no rows are not filled: kept lane ``kept[0, j]`` fills row
    ``kept[1, j]`` of ``states`` (rows, K, nx), ``depth``, ``command`` u_k, ``applied`` a_k
    and ``pitch_command`` (a cascade's theta_c) (rows, K); ``envelope`` (2, K) takes the
    running minimum and maximum of the depth over the lanes, ``metrics[:, i]`` the streamed
    metrics' accumulators (:func:`~auvdepth.simulation.metrics.metrics_finish`)."""
    n_samples = reference.shape[0]
    nx, width = x0.shape
    cols = lane_columns(width, LANES)
    if width > cols:
        raise ValueError("run_loop takes at most LANES lanes per call")
    width = min(width, cols)  # (so the compiler knows the bound too)
    out = plant.output_index
    nq = c.ob_delay_steps
    size = max(max(plant.delay_steps), nq) + 2
    ring = np.zeros((size, cols))  # a_{k - size + 1} ... a_k of each lane
    column = np.arange(cols)
    x = np.zeros((nx, cols))
    for j in range(nx):  # (a loop: a slice assignment compiles a shape check's message)
        for li in lanes(width):
            x[j, li] = x0[j, li]
    xn, work = np.zeros((nx, cols)), np.zeros((nx, cols))
    a0, a1 = np.zeros(cols), np.zeros(cols)
    y_k, u_k, a_k = np.zeros(cols), np.zeros(cols), np.zeros(cols)  # this sample's
    st = np.zeros((N_CONTROLLER_STATES, cols))
    acc = np.empty((N_ACCUMULATORS, cols))
    metrics_start(acc)
    alive = np.ones(width, dtype=np.bool_)
    all_alive = True
    inside = np.ones(width, dtype=np.bool_)
    steps = plant.delay_steps
    for li in lanes(width):
        st[_S, li] = -x[out, li]  # before t_0 the command is 0: both derivative signals -y_0
        samples[li] = n_samples
    slot = -1  # ring[slot] holds a_k
    for k in range(n_samples):
        t = time[k]
        t_prev = time[k - 1] if k > 0 else t
        slot = slot + 1 if slot + 1 < size else 0
        for li in lanes(width):  # measure, the law
            y_k[li] = x[out, li]
            pitch = x[plant.pitch_index, li] if plant.pitch_index >= 0 else 0.0
            rate = x[plant.rate_index, li] if plant.rate_index >= 0 else 0.0
            u_k[li], a_k[li] = control_step(c, st, li, y_k[li], reference[k], pitch, rate)
            ring[slot, li] = a_k[li]
        if metrics.shape[0] > 0:
            e = raw_reference[k]
            for li in lanes(width):
                metrics_update(acc, li, ms, k, t, t_prev, y_k[li], e - y_k[li], a_k[li])
        if envelope.shape[0] > 0:  # (a stopped lane's depth is held at 0: left out)
            lo, hi = envelope[0, k], envelope[1, k]
            for li in lanes(width):
                lo = np.minimum(lo, select(alive[li], y_k[li], lo))
                hi = np.maximum(hi, select(alive[li], y_k[li], hi))
            envelope[0, k], envelope[1, k] = np.min(lo), np.max(hi)
        for lane in lanes(kept.shape[1]):  # the kept series, while the lane is alive
            i, row = kept[0, lane], kept[1, lane]
            if states.shape[0] > 0:
                for j in range(nx):
                    states[row, k, j] = select(alive[i], x[j, i], states[row, k, j])
            if depth.shape[0] > 0:
                depth[row, k] = select(alive[i], y_k[i], depth[row, k])
            if command.shape[0] > 0:
                command[row, k] = select(alive[i], u_k[i], command[row, k])
            if applied.shape[0] > 0:
                applied[row, k] = select(alive[i], a_k[i], applied[row, k])
            if pitch_command.shape[0] > 0:  # a cascade's theta_c
                pitch_command[row, k] = select(alive[i], st[_C, i], pitch_command[row, k])
        if k == n_samples - 1:
            break
        # the delayed input a_{k-n} from the ring (holding 0 where not yet written: it is
        # longer than every delay by 2), a_{k-n-1} the previous sample's, and the
        # observer's z_{k+1} = q z_k + h0 a_{k-m} + h1 a_{k-m-1}
        for li in lanes(width):
            j0 = slot - steps[li]
            a1[li] = a0[li]
            a0[li] = ring[select(j0 < 0, j0 + size, j0), column[li]]
        if c.observer:
            j0 = slot - nq
            j0 = select(j0 < 0, j0 + size, j0)
            j1 = select(j0 > 0, j0 - 1, size - 1)
            for li in lanes(width):
                st[_Z, li] = (
                    c.ob_u_pole * st[_Z, li] + c.ob_h0 * ring[j0, li] + c.ob_h1 * ring[j1, li]
                )
        advance(plant, hook, x, xn, work, a0, a1, k, t, inside)
        if not inside.all():  # a lane that left the bound stops
            for li in lanes(width):
                samples[li] = select(alive[li] & np.logical_not(inside[li]), k + 1, samples[li])
                alive[li] = alive[li] & inside[li]
            if not alive.any():
                break
            all_alive = False
        if not all_alive:  # (a stopped lane's state is held at 0)
            for li in lanes(width):
                for j in range(nx):
                    xn[j, li] = select(alive[li], xn[j, li], 0.0)
        x, xn = xn, x
    for r in range(metrics.shape[0]):  # (a lane that stopped early: NaN in the batch)
        for li in lanes(width):
            metrics[r, li] = acc[r, li]


#: The compiled loop (None without numba); it releases the GIL, so threads run it in parallel.
run_loop_compiled = compiled(run_loop)
