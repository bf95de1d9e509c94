"""Batched closed-loop simulation: N sampled-data depth loops at once.

The loop of :func:`auvdepth.simulation.linear.simulate` (:func:`auvdepth.simulation.loop.run_loop`)
for N linear plant variants that share the controller, actuator and reference; each variant
has its own A, B and input delay, discretised exactly (:func:`discretize_batch`). The step
metrics are streamed inside the loop (no (N, samples) array is stored); full trajectories
are kept only for the variants in ``keep``, and the envelope (minimum and maximum depth over
the variants at each sample) is accumulated on the fly. Memory is O(N + kept * samples).

A variant whose state leaves the divergence bound is stopped there and flagged
(``diverged``, ``divergence_time``); its other metrics are NaN.

Two kernels of the one loop (:func:`auvdepth.simulation.loop.run_loop`): ``'numba'`` runs it
compiled on blocks of variants, the blocks on threads; ``'numpy'`` runs it interpreted, the
law over arrays of all the variants at once. One variant's numbers never depend on the rest
of the batch, the blocks or the threads.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auvdepth.design.observer import DisturbanceObserver
from auvdepth.errors import InputError
from auvdepth.jit import check_backend, default_threads, one_blas_thread
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.simulation import metrics as sm
from auvdepth.simulation.inputs import LoopSettings, setup_run
from auvdepth.simulation.linear import discretize_observer
from auvdepth.simulation.loop import LANES, LINEAR, DiscretePlant, run_loop, run_loop_compiled
from auvdepth.simulation.plants import Plant, PlantBatch
from auvdepth.simulation.results import BatchMetrics, BatchResult
from auvdepth.simulation.zoh import discretize_batch, split_delay
from auvdepth.validation import check_samples

__all__ = ["simulate_batch"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_MAX_KEPT = 10_000


def _run_blocks(
    batch: PlantBatch,
    delay: FloatArray,
    outputs: tuple[int, int, int],
    setup: Any,
    ms: sm.MetricSettings,
    keep_slot: IntArray,
    depth: FloatArray,
    applied: FloatArray,
    samples: IntArray,
    threads: int | None,
) -> tuple[FloatArray, FloatArray]:
    """:func:`~auvdepth.simulation.loop.run_loop` over blocks of variants; returns the
    envelopes of the blocks and the metrics of the variants.

    ``threads=None``: the interpreted loop over one block of every variant (numpy runs the
    lanes). Else the compiled loop over blocks of at most LANES variants (padded to whole
    blocks with copies of variant 0) on ``threads`` threads. The blocks' plants are
    discretised first (numpy holds the GIL: in the threads it stalls the others' Python
    parts, measured 10 % of the time on 2 threads); each plant's ZOH is its own.
    """
    from concurrent.futures import ThreadPoolExecutor

    N, n = batch.B.shape
    blocks = 1 if threads is None else max(1, -(-N // LANES))
    width = -(-N // blocks)
    flat = np.concatenate([np.arange(N), np.zeros(blocks * width - N, dtype=np.int64)])
    slots = np.where(np.arange(blocks * width) < N, keep_slot[flat], -1).reshape(blocks, width)
    lane = flat.reshape(blocks, width)
    K = setup.time.size
    envelope = np.empty((blocks, 2, K))
    envelope[:, 0], envelope[:, 1] = np.inf, -np.inf
    block_metrics = np.empty((blocks, sm.N_ACCUMULATORS, width))
    block_samples = np.empty((blocks, width), dtype=np.int64)
    no_states, no_rows = np.zeros((0, K, n)), np.zeros((0, K))
    loop = run_loop if threads is None else run_loop_compiled

    def block_plant(i: IntArray) -> DiscretePlant:
        d = discretize_batch(batch.A[i], batch.B[i], setup.dt, delay[i])
        phi, g0, g1 = (
            np.ascontiguousarray(np.moveaxis(v, 0, -1)) for v in (d.phi, d.gamma0, d.gamma1)
        )
        return DiscretePlant(
            LINEAR, *outputs, d.delay_steps, d.delay_fraction, setup.dt, phi, g0, g1,
            np.zeros((0, n)), np.zeros((0, 0)), np.zeros(0), setup.divergence_bound,
        )  # fmt: skip

    def run_block(b: int) -> None:
        kept = np.flatnonzero(slots[b] >= 0)
        loop(  # type: ignore[misc]
            plants[b], setup.coeffs, setup.reference, setup.raw_reference, setup.time, ms, None,
            np.zeros((n, width)), np.stack([kept, slots[b, kept]]), no_states, depth, no_rows,
            applied, no_rows, envelope[b], block_metrics[b], block_samples[b],
        )  # fmt: skip

    with one_blas_thread():
        plants = [block_plant(i) for i in lane]
        if threads is None:
            run_block(0)
        else:
            with ThreadPoolExecutor(max_workers=threads) as pool:
                list(pool.map(run_block, range(blocks)))
    samples[:] = block_samples.reshape(-1)[:N]
    acc = np.moveaxis(block_metrics, 0, 1).reshape(sm.N_ACCUMULATORS, -1)[:, :N]
    return envelope, sm.metrics_finish(acc, ms, K, setup.time)


def simulate_batch(
    plants: PlantBatch | Sequence[Plant],
    gains: ControllerGains | CascadeGains,
    settings: LoopSettings | None = None,
    *,
    observer: DisturbanceObserver | None = None,
    keep: Sequence[int] | NDArray[np.int64] = (),
    backend: str = "auto",
    threads: int | None = None,
    **changes: Any,
) -> BatchResult:
    """Simulate N sampled-data depth loops from rest at z = 0, metrics computed in the loop.

    Parameters
    ----------
    plants : PlantBatch or sequence of IPDTModel, LinearModel, TransferFunctionModel
        The plant variants (a sequence must share one structure).
    gains : ControllerGains
        Controller of every loop: kp [rad/m], ki [rad/(m s)], kd [rad s/m], Tf [s].
    settings : LoopSettings, optional
        The run of every variant, as for :func:`auvdepth.simulation.linear.simulate`
        (``extra_delay`` [s] is added to every plant's delay; ``'vehicle'`` servo fields
        take :data:`~auvdepth.models.actuator.DEFAULT_SERVO`); no load disturbance.
    observer : DisturbanceObserver, optional
        As for :func:`auvdepth.simulation.linear.simulate`.
    keep : sequence of int
        Variants whose depth and stern-plane series are kept (at most 10 000).
    backend : {'auto', 'numba', 'numpy'}
        ``'numba'``: :func:`~auvdepth.simulation.loop.run_loop` compiled, run on blocks of
        variants, the blocks on threads; ``'numpy'``: the same law over arrays of variants,
        the time loop in Python. ``'auto'`` takes numba when installed.
    threads : int, optional
        Threads of the numba kernel (default: the CPUs available); the numpy kernel is
        single-threaded. The result does not depend on it.
    **changes
        Fields of :class:`~auvdepth.simulation.inputs.LoopSettings` replacing those of
        ``settings``.

    Returns
    -------
    BatchResult

    Raises
    ------
    InputError
        As :func:`auvdepth.simulation.linear.simulate`, and for bad ``keep``, ``backend`` or
        ``threads``.

    Notes
    -----
    A variant is the loop of :func:`auvdepth.simulation.linear.simulate` with the same
    settings (the numba kernel runs the same compiled function: the same numbers; the numpy
    kernel agrees to rounding, the tests require 1e-12), except that a diverged variant's
    metrics are NaN. Load disturbances are not supported here.

    Examples
    --------
    >>> from auvdepth.models.ipdt import PAPER_IPDT
    >>> res = simulate_batch([PAPER_IPDT] * 3, ControllerGains(kp=0.2236, kd=0.3401),
    ...                      t_end=60.0, dt=0.01, backend="numpy")
    >>> res.size, [round(float(t), 2) for t in res.metrics.rise_time]
    (3, [9.25, 9.25, 9.25])
    """
    batch = plants if isinstance(plants, PlantBatch) else PlantBatch.from_plants(plants)
    loop = LoopSettings.of(settings, changes)
    if loop.disturbance is not None:
        raise InputError("simulate_batch takes no load disturbance; use simulate per variant")
    setup = setup_run(
        gains,
        loop,
        observer=None if observer is None else discretize_observer(observer, loop.dt),
    )
    chosen = check_backend(backend, "numpy")
    if threads is None:
        threads = default_threads() if chosen == "numba" else 1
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

    outputs = (batch.output_index, *batch.pitch_indices)
    if isinstance(gains, CascadeGains) and outputs[1] < 0:
        raise InputError("a cascade needs the pitch states: give vehicle models, not IPDT ones")
    delay = batch.input_delay + setup.extra_delay
    check_samples("the largest input delay / dt (the delay buffer)", float(delay.max()), setup.dt)
    delay = np.broadcast_to(np.asarray(delay, dtype=float), (batch.size,))
    time = setup.time
    K = time.size
    last = float(setup.raw_reference[-1])
    ms = sm.metric_settings(time, setup.commands[-1][0], last, setup.coeffs.saturation)
    samples = np.empty(N, dtype=np.int64)
    depth, stern = np.full((2, keep_idx.size, K), np.nan)
    with np.errstate(all="ignore"):  # diverged lanes give inf and nan until they stop
        envelope, metrics = _run_blocks(
            batch, delay, outputs, setup, ms, keep_slot, depth, stern, samples,
            None if chosen == "numpy" else int(threads),
        )  # fmt: skip
    diverged = samples < K
    metrics[diverged] = np.nan
    env_min = envelope[:, 0].min(axis=0)
    env_max = envelope[:, 1].max(axis=0)
    env_min[~np.isfinite(env_min)] = np.nan
    env_max[~np.isfinite(env_max)] = np.nan
    cols = {name: metrics[:, i].copy() for i, name in enumerate(sm.METRIC_NAMES)}
    messages = list(setup.messages)
    n_frac = int(np.count_nonzero(split_delay(delay, setup.dt)[1] > 0.0))
    if n_frac:
        messages.append(
            f"{n_frac} of {N} variants have a fractional input delay in samples; "
            "handled exactly (split ZOH step)"
        )
    return BatchResult(
        time=time,
        reference=setup.raw_reference,
        filtered_reference=setup.reference,
        metrics=BatchMetrics(
            **cols,
            diverged=diverged,
            divergence_time=np.where(diverged, samples * setup.dt, np.nan),
        ),
        kept=keep_idx,
        depth=depth,
        stern_plane=stern,
        envelope_min=env_min,
        envelope_max=env_max,
        backend=chosen,
        dt=setup.dt,
        messages=tuple(messages),
    )
