"""Batched closed-loop simulation: N sampled-data depth loops at once.

The same sampled-data loop as :func:`auvdepth.simulate.simulate` (exact ZOH, exact
fractional input delay, P/PI/PD/PID with the derivative on the measurement or the error,
travel and rate limits, first-order actuator lag, anti-windup, pre-filtered reference),
run for N plant variants that share the controller, actuator and reference. Each variant
has its own A, B and input delay; the per-variant exact discretisation is batched
(:func:`discretize_batch`).

The step metrics (rise time, 2 % settling time, overshoot, peak stern-plane angle, IAE,
ISE, steady-state error, time in saturation) are computed inside the loop in streaming
form, so no (N, samples) array is stored; full trajectories are kept only for the
variants asked for in ``keep``, and the envelope (minimum and maximum depth over the
variants at each sample) is accumulated on the fly. Memory is O(N + kept * samples).

A variant whose state leaves the divergence bound is stopped there and flagged
(``diverged``, ``divergence_time``); its other metrics are NaN. (The single-loop
simulator instead reports the metrics of the truncated record.)

Two kernels compute the same numbers (to rounding): ``'numba'`` (compiled, multi-threaded
over blocks of variants; used when numba is installed) and ``'numpy'`` (vector operations
over the batch, the time loop in Python). A given backend is bit-reproducible: every
variant's arithmetic is independent of the batch it is computed in.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _batch_kernels as kern
from . import _kernel_numba
from .batch_discretize import (
    BatchDiscretization,
    _discretize_split,
    _split_delays,
    discretize_batch,
)
from .batch_threads import _run_numba
from .controller import ControllerGains
from .errors import InputError, ModelError
from .metrics import StepMetrics
from .sampling import GRID_TOLERANCE
from .simulate import DEFAULT_SATURATION, Plant, Reference, _as_state_space, _setup_run

__all__ = [
    "BACKENDS",
    "METRIC_NAMES",
    "BatchDiscretization",
    "BatchMetrics",
    "BatchResult",
    "PlantBatch",
    "default_backend",
    "discretize_batch",
    "simulate_batch",
]

#: Kernels of :func:`simulate_batch`.
BACKENDS: tuple[str, ...] = ("numba", "numpy")

#: Per-variant metrics of :class:`BatchMetrics`, in the order of its array form.
METRIC_NAMES: tuple[str, ...] = kern.METRIC_NAMES

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_MAX_KEPT = 10_000


def default_backend() -> str:
    """``'numba'`` if numba is installed, else ``'numpy'``."""
    return "numba" if _kernel_numba.numba_available() else "numpy"


def _check_backend(backend: str) -> str:
    if backend == "auto":
        return default_backend()
    if backend not in BACKENDS:
        raise InputError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    if backend == "numba" and not _kernel_numba.numba_available():
        raise InputError("backend 'numba' needs the numba package; install it or use 'numpy'")
    return backend


def _default_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------- plants


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class PlantBatch:
    """N linear plants x' = A_i x + B_i u(t - d_i) with a common depth output.

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices [1/s].
    B : array_like, shape (N, n)
        Input vectors [state unit / (s rad)].
    input_delay : array_like, shape (N,) or float
        Input delays d_i [s], >= 0.
    output_index : int
        Index of the depth state z [m] in x.
    kind : str
        ``'ipdt'``, ``'linear'`` or ``'transfer_function'`` (for reports).

    Examples
    --------
    >>> b = PlantBatch.ipdt(gain=[1.47, 1.2], dead_time=[0.5, 0.6])
    >>> b.size, b.A.shape, b.input_delay.tolist()
    (2, (2, 1, 1), [0.5, 0.6])
    """

    A: FloatArray
    B: FloatArray
    input_delay: FloatArray
    output_index: int
    kind: str = "linear"

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float)
        B = np.array(self.B, dtype=float)
        if A.ndim != 3 or A.shape[1] != A.shape[2] or B.shape != A.shape[:2]:
            raise ModelError(
                f"a plant batch needs A of shape (N, n, n) and B of shape (N, n), "
                f"got A {A.shape} and B {B.shape}"
            )
        if A.shape[0] < 1:
            raise InputError("a plant batch needs at least one plant")
        delay = np.array(np.broadcast_to(np.asarray(self.input_delay, float), A.shape[:1]))
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            bad = np.flatnonzero(~(np.isfinite(A).all(axis=(1, 2)) & np.isfinite(B).all(axis=1)))
            raise ModelError(f"plant(s) {bad[:5].tolist()} of the batch have non-finite A or B")
        if not np.all(np.isfinite(delay)) or np.any(delay < 0.0):
            raise InputError(
                "input delays must be finite and >= 0 s (a negative one is non-causal)"
            )
        if not 0 <= int(self.output_index) < A.shape[1]:
            raise InputError(f"output_index {self.output_index} is not a state index")
        object.__setattr__(self, "A", _readonly(A))
        object.__setattr__(self, "B", _readonly(B))
        object.__setattr__(self, "input_delay", _readonly(delay))
        object.__setattr__(self, "output_index", int(self.output_index))

    @property
    def size(self) -> int:
        """Number of plants N."""
        return int(self.A.shape[0])

    @property
    def order(self) -> int:
        """State dimension n."""
        return int(self.A.shape[1])

    @classmethod
    def ipdt(cls, gain: ArrayLike, dead_time: ArrayLike) -> PlantBatch:
        """IPDT plants K_i e^{-d_i s}/s (Kadam & Tiwari eq. (18)); K [m/(s rad)], d [s]."""
        K = np.asarray(gain, dtype=float).reshape(-1)
        d = np.broadcast_to(np.asarray(dead_time, dtype=float), K.shape)
        if np.any(~np.isfinite(K)) or np.any(K <= 0.0):
            raise InputError("IPDT gains K must be finite and > 0")
        return cls(np.zeros((K.size, 1, 1)), K.reshape(-1, 1), d, 0, "ipdt")

    @classmethod
    def from_plants(cls, plants: Sequence[Plant], extra_delay: float = 0.0) -> PlantBatch:
        """Stack IPDT, linear or transfer-function models of one structure.

        ``extra_delay`` [s] is added to each plant's own input delay, as in
        :func:`auvdepth.simulate.simulate`.
        """
        if len(plants) == 0:
            raise InputError("give at least one plant")
        ss = [_as_state_space(p, extra_delay) for p in plants]
        first = ss[0]
        for i, s in enumerate(ss):
            if s.A.shape != first.A.shape or s.output_index != first.output_index:
                raise ModelError(
                    f"plant {i} has {s.A.shape[0]} states and output {s.output_index}, plant 0 "
                    f"{first.A.shape[0]} and {first.output_index}; a batch needs one structure"
                )
        return cls(
            np.stack([s.A for s in ss]),
            np.stack([s.B for s in ss]),
            np.array([s.delay for s in ss]),
            first.output_index,
            first.kind,
        )

    def take(self, indices: ArrayLike) -> PlantBatch:
        """The sub-batch of the plants at ``indices``."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        return PlantBatch(
            self.A[idx], self.B[idx], self.input_delay[idx], self.output_index, self.kind
        )


# --------------------------------------------------------------------------- discretisation


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class BatchMetrics:
    """Step metrics of N loops, one array entry per variant (NaN: undefined).

    Attributes
    ----------
    rise_time, settling_time : ndarray
        10-90 % rise time and 2 % settling time of the last command step [s]; NaN if not
        reached within the record.
    overshoot_percent : ndarray
        Overshoot past the command [% of the step].
    peak_stern_plane : ndarray
        Largest applied stern-plane magnitude [rad].
    iae, ise : ndarray
        Integrals of |e| [m s] and e^2 [m^2 s] (trapezoidal rule).
    steady_state_error : ndarray
        Command minus depth at the end [m].
    time_in_saturation : ndarray
        Time at the travel limit [s]; NaN without a limit.
    diverged : ndarray of bool
        The state left the divergence bound (the variant was stopped; other metrics NaN).
    divergence_time : ndarray
        When it did [s]; NaN otherwise.

    See :class:`auvdepth.metrics.StepMetrics` for the definitions.
    """

    rise_time: FloatArray
    settling_time: FloatArray
    overshoot_percent: FloatArray
    peak_stern_plane: FloatArray
    iae: FloatArray
    ise: FloatArray
    steady_state_error: FloatArray
    time_in_saturation: FloatArray
    diverged: NDArray[np.bool_]
    divergence_time: FloatArray

    @classmethod
    def from_array(cls, values: FloatArray) -> BatchMetrics:
        """From the (len(METRIC_NAMES), N) array of the kernels."""
        cols = {name: np.array(values[i]) for i, name in enumerate(METRIC_NAMES)}
        cols["diverged"] = cols["diverged"] == 1.0
        return cls(**cols)

    @classmethod
    def concatenate(cls, parts: Sequence[BatchMetrics]) -> BatchMetrics:
        """The metrics of consecutive batches, in order."""
        return cls(
            **{name: np.concatenate([getattr(p, name) for p in parts]) for name in METRIC_NAMES}
        )

    def __len__(self) -> int:
        return int(self.iae.size)

    def columns(self) -> dict[str, NDArray[Any]]:
        """The arrays by name (``peak_stern_plane`` [rad]; see also :meth:`step_metrics`)."""
        return {name: getattr(self, name) for name in METRIC_NAMES}

    def step_metrics(self, index: int) -> StepMetrics:
        """Variant ``index`` as a :class:`~auvdepth.metrics.StepMetrics` (NaN -> None)."""

        def opt(name: str) -> float | None:
            v = float(getattr(self, name)[index])
            return None if math.isnan(v) else v

        return StepMetrics(
            rise_time=opt("rise_time"),
            settling_time=opt("settling_time"),
            overshoot_percent=opt("overshoot_percent"),
            peak_stern_plane=opt("peak_stern_plane"),
            iae=float(self.iae[index]),
            ise=float(self.ise[index]),
            steady_state_error=float(self.steady_state_error[index]),
            time_in_saturation=opt("time_in_saturation"),
        )


@dataclass(frozen=True)
class BatchResult:
    """Metrics of every variant, trajectories of the kept ones, and the depth envelope.

    Attributes
    ----------
    time : ndarray, shape (K,)
        Sample times [s].
    reference, filtered_reference : ndarray, shape (K,)
        Depth command and the tracked (pre-filtered) reference [m].
    metrics : BatchMetrics
        One entry per variant.
    kept : ndarray of int, shape (M,)
        Indices of the variants whose series are kept.
    depth, stern_plane : ndarray, shape (M, K)
        Depth [m] and applied stern-plane angle [rad] of the kept variants (NaN after a
        divergence).
    envelope_min, envelope_max : ndarray, shape (K,)
        Smallest and largest depth over the variants still inside the divergence bound
        at each sample [m] (NaN where none is).
    backend : str
        Kernel used.
    dt : float
        Sample time [s].
    messages : tuple of str
        Notes about the run.
    """

    time: FloatArray
    reference: FloatArray
    filtered_reference: FloatArray
    metrics: BatchMetrics
    kept: IntArray
    depth: FloatArray
    stern_plane: FloatArray
    envelope_min: FloatArray
    envelope_max: FloatArray
    backend: str
    dt: float
    messages: tuple[str, ...] = field(default=())

    @property
    def size(self) -> int:
        """Number of variants N."""
        return len(self.metrics)


# --------------------------------------------------------------------------- entry

#: Plants with fewer states run in the compiled 4-state SIMD pass, padded.
_SIMD_STATES = 4


def _padded_plants(A: FloatArray, B: FloatArray, n: int) -> tuple[FloatArray, FloatArray]:
    """A (N, m, m), B (N, m) as plants of ``n`` >= m states, C-contiguous: the extra states
    have no dynamics and no input (zero rows and columns), so they stay exactly 0 and add
    exact zeros to every sum (their ZOH is the identity with zero gamma).

    The numba kernel's 4-state pass keeps a group's whole state in registers; the pass for
    other sizes streams it through memory (IPDT variants with their delays run ~4x faster
    padded than in that pass).
    """
    m = A.shape[1]
    if m == n:
        return np.ascontiguousarray(A), np.ascontiguousarray(B)
    A_n = np.zeros((A.shape[0], n, n))
    A_n[:, :m, :m] = A
    B_n = np.zeros((B.shape[0], n))
    B_n[:, :m] = B
    return A_n, B_n


def simulate_batch(
    plants: PlantBatch | Sequence[Plant],
    gains: ControllerGains,
    *,
    t_end: float,
    dt: float,
    reference: Reference = 1.0,
    saturation: float | None = DEFAULT_SATURATION,
    rate_limit: float | None = None,
    actuator_time_constant: float = 0.0,
    derivative_on: Literal["measurement", "error"] = "measurement",
    extra_delay: float = 0.0,
    prefilter_time: float | None = None,
    prefilter_order: Literal[1, 2] = 1,
    anti_windup: Literal["back_calculation", "conditional", "none"] = "back_calculation",
    tracking_time: float | None = None,
    divergence_bound: float | None = None,
    keep: Sequence[int] | NDArray[np.int64] = (),
    backend: str = "auto",
    threads: int | None = None,
) -> BatchResult:
    """Simulate N sampled-data depth loops from rest at z = 0, metrics computed in the loop.

    Parameters
    ----------
    plants : PlantBatch or sequence of IPDTModel, LinearModel, TransferFunctionModel
        The plant variants (a sequence must share one structure).
    gains : ControllerGains
        Controller of every loop: kp [rad/m], ki [rad/(m s)], kd [rad s/m], Tf [s].
    t_end, dt, reference, saturation, rate_limit, actuator_time_constant, derivative_on, \
extra_delay, prefilter_time, prefilter_order, anti_windup, tracking_time, divergence_bound
        As for :func:`auvdepth.simulate.simulate` (the same validation and defaults;
        ``extra_delay`` [s] is added to every plant's delay).
    keep : sequence of int
        Variants whose depth and stern-plane series are kept (at most 10 000).
    backend : {'auto', 'numba', 'numpy'}
        Kernel; ``'auto'`` takes numba when installed.
    threads : int, optional
        Threads of the numba kernel (default: the CPUs available); the numpy kernel is
        single-threaded. The result does not depend on it.

    Returns
    -------
    BatchResult

    Raises
    ------
    InputError
        As :func:`auvdepth.simulate.simulate`, and for bad ``keep``, ``backend`` or
        ``threads``.

    Notes
    -----
    Per variant the numbers equal those of :func:`auvdepth.simulate.simulate` with the
    same settings to rounding (about 1e-15 relative; the tests require 1e-12), except
    that a diverged variant's metrics are NaN. Disturbances are not supported here.

    Examples
    --------
    >>> from auvdepth.ipdt import PAPER_IPDT
    >>> res = simulate_batch([PAPER_IPDT] * 3, ControllerGains(kp=0.2236, kd=0.3401),
    ...                      t_end=60.0, dt=0.01, backend="numpy")
    >>> res.size, [round(float(t), 2) for t in res.metrics.rise_time]
    (3, [9.25, 9.25, 9.25])
    """
    batch = plants if isinstance(plants, PlantBatch) else PlantBatch.from_plants(plants)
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
    chosen = _check_backend(backend)
    if threads is None:
        threads = _default_threads() if chosen == "numba" else 1
    elif isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InputError(f"threads must be a positive integer, got {threads!r}")
    N = batch.size
    keep_idx = np.asarray(keep, dtype=np.int64).reshape(-1)
    if keep_idx.size > _MAX_KEPT:
        raise InputError(f"keep at most {_MAX_KEPT} trajectories, got {keep_idx.size}")
    if keep_idx.size and (keep_idx.min() < 0 or keep_idx.max() >= N):
        raise InputError(f"keep indices must lie in 0 .. {N - 1}")
    keep_idx = np.unique(keep_idx)
    keep_slot = np.full(N, -1, dtype=np.int64)
    keep_slot[keep_idx] = np.arange(keep_idx.size)

    delay = batch.input_delay + setup.extra_delay
    steps, frac, h_late = _split_delays(N, delay, setup.dt)
    time = setup.time
    K = time.size
    c = setup.coeffs
    sat = c.saturation
    t_tol = GRID_TOLERANCE * (time[1] - time[0]) if K > 1 else 0.0
    step_index = min(int(np.searchsorted(time, setup.commands[-1][0] - t_tol)), K - 1)
    cf = np.zeros(kern.N_CF)
    cf[kern.CF_DT] = setup.dt
    cf[kern.CF_KP] = c.kp
    cf[kern.CF_KI_DT] = c.ki_dt
    cf[kern.CF_ALPHA] = c.d_alpha
    cf[kern.CF_D_GAIN] = c.d_gain
    cf[kern.CF_AW_GAIN] = c.tracking_gain
    cf[kern.CF_SAT] = sat
    cf[kern.CF_BAND] = c.rate_band
    cf[kern.CF_BETA] = c.beta
    cf[kern.CF_BOUND2] = setup.divergence_bound**2
    cf[kern.CF_FINAL] = setup.raw_reference[-1]
    cf[kern.CF_SETTLE_BAND] = 0.02
    cf[kern.CF_SAT_THRESHOLD] = sat * (1.0 - 1e-9) if math.isfinite(sat) else math.inf
    ci = np.zeros(kern.N_CI, dtype=np.int64)
    ci[kern.CI_OUTPUT] = batch.output_index
    ci[kern.CI_ON_ERROR] = int(c.derivative_on_error)
    ci[kern.CI_ANTI_WINDUP] = kern.ANTI_WINDUP_CODES[c.anti_windup]
    ci[kern.CI_STEP_INDEX] = step_index
    ci[kern.CI_SATURATED] = int(math.isfinite(sat))

    n = batch.A.shape[1]
    if chosen == "numpy":
        disc = _discretize_split(batch.A, batch.B, setup.dt, steps, frac, h_late)
        phi = np.ascontiguousarray(np.moveaxis(disc.phi, 0, 2))
        g0 = np.ascontiguousarray(disc.gamma0.T)
        g1 = np.ascontiguousarray(disc.gamma1.T)
    else:  # discretised by the kernel threads (_run_numba)
        n = max(n, _SIMD_STATES)  # smaller plants padded (_padded_plants)
        phi = np.empty((n, n, N))
        g0 = np.empty((n, N))
        g1 = np.empty((n, N))
    metrics = np.empty((kern.N_METRICS, N))
    # one allocation for both (4x faster to fill when large: transparent huge pages)
    depth, stern = np.full((2, keep_idx.size, K), np.nan)
    env_min = np.full(K, np.inf)
    env_max = np.full(K, -np.inf)
    args = (phi, g0, g1, steps, setup.reference, setup.raw_reference, cf, ci, keep_slot)
    if chosen == "numpy":
        kern.run_numpy(*args, metrics, depth, stern, env_min, env_max)
    else:
        h_early = frac * setup.dt  # 0 without a split sample
        zoh = (*_padded_plants(batch.A, batch.B, n), h_late, h_early)
        _run_numba(args, zoh, N, int(threads), metrics, depth, stern, env_min, env_max)
    with np.errstate(invalid="ignore"):
        env_min[~np.isfinite(env_min)] = np.nan
        env_max[~np.isfinite(env_max)] = np.nan
    messages = list(setup.messages)
    n_frac = int(np.count_nonzero(frac > 0.0))
    if n_frac:
        messages.append(
            f"{n_frac} of {N} variants have a fractional input delay in samples; "
            "handled exactly (split ZOH step)"
        )
    return BatchResult(
        time=time,
        reference=setup.raw_reference,
        filtered_reference=setup.reference,
        metrics=BatchMetrics.from_array(metrics),
        kept=keep_idx,
        depth=depth,
        stern_plane=stern,
        envelope_min=env_min,
        envelope_max=env_max,
        backend=chosen,
        dt=setup.dt,
        messages=tuple(messages),
    )
