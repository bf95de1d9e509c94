"""Robustness of a depth-autopilot design over uncertain plants (Monte Carlo).

How does a design tuned on the nominal model hold when the hydrodynamic coefficients are
off by +-20-50 % and the speed varies? :func:`robustness_study` draws N plant variants
(:mod:`auvdepth.models.uncertainty`), simulates the closed loop of each with the nominal design
(:func:`auvdepth.simulation.batch.simulate_batch`, exact ZOH per variant, actuator limits), and
reduces them to distributions of rise time, settling time, overshoot, peak stern-plane
angle, IAE, time in saturation, the fractions that diverge or do not settle, and, on a
subsample, the gain, phase and delay margins with the exact delay
(:func:`auvdepth.analysis.frequency.stability_margins`).

The variants are processed in chunks (memory O(chunk) plus ~10 floats per variant for the
per-variant metrics, which are kept: 80 MB at 10^6 variants), locally or as tasks on a
dask.distributed scheduler (``dask='local'`` starts a LocalCluster on loopback). The
result depends only on the settings and the seed: not on the chunk size, the threads or
where the chunks run (see :mod:`auvdepth.models.uncertainty` for the random streams and
:mod:`auvdepth.simulation.batch` for the per-variant determinism).

:func:`run_robustness` is the command-line entry: study, then the output folder (summary
JSON, per-variant metrics, histograms, envelope plot), written atomically.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from auvdepth.errors import InputError, OutputError
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import IPDTModel, identify
from auvdepth.models.linear import build_linear_model
from auvdepth.models.transfer import depth_transfer_function
from auvdepth.models.uncertainty import Uncertainty
from auvdepth.models.vehicle import Vehicle, load_vehicle
from auvdepth.report.robustness import RobustnessResult, format_robustness
from auvdepth.simulation.batch import BatchMetrics, check_backend
from auvdepth.simulation.linear import simulate
from auvdepth.studies.robustness_chunk import (
    _MARGIN_FIELDS,
    ChunkResult,
    RobustnessSettings,
    _margins_available,
    run_chunk,
)
from auvdepth.studies.scaleout import Progress, execute, resolve_progress
from auvdepth.validation import non_negative, positive

__all__ = [
    "MAX_SAMPLES",
    "RobustnessResult",
    "RobustnessSettings",
    "format_robustness",
    "robustness_study",
    "run_chunk",
    "run_robustness",
]

#: Largest number of variants of one study (memory: ~100 bytes per variant) [-].
MAX_SAMPLES: int = 20_000_000
# --------------------------------------------------------------------------- study


def _design(
    veh: Vehicle,
    convention: str,
    rule: str | None,
    gain_margin: float | None,
    fit_method: str,
    gains: ControllerGains | None,
) -> tuple[ControllerGains, IPDTModel, list[str]]:
    model = build_linear_model(veh, convention)
    fitted = identify(depth_transfer_function(model), fit_method).model
    if gains is not None:
        return gains, fitted, [f"gains given explicitly: {gains.to_dict()}"]
    if rule is None:
        raise InputError("give a tuning rule or explicit gains")
    try:
        from auvdepth.design.tuning import tune
    except ImportError:
        raise InputError("tuning rules are not available in this installation") from None
    res = tune(rule, fitted, gain_margin=gain_margin)
    notes = [
        f"design: rule {rule!r} on the nominal IPDT ({fit_method}) K = "
        f"{fitted.gain:.6g}, d = {fitted.dead_time:.6g} s"
    ]
    return res.gains, fitted, notes + [f"tuning: {w}" for w in getattr(res, "warnings", ())]


def robustness_study(
    vehicle: Vehicle | str = "kadam-tiwari",
    rule: str | None = "paper",
    *,
    samples: int = 1000,
    spread: float = 0.2,
    speed_spread: float = 0.0,
    seed: int = 0,
    model: Literal["linear", "ipdt"] = "linear",
    convention: str | None = None,
    gain_margin: float | None = 2.0,
    fit_method: str = "ramp-asymptote",
    gains: ControllerGains | None = None,
    t_end: float = 60.0,
    dt: float = 0.01,
    step: float = 1.0,
    saturation: float | Literal["vehicle"] | None = "vehicle",
    rate_limit: float | None = None,
    actuator_time_constant: float | None = None,
    extra_delay: float = 0.0,
    chunk_size: int = 10_000,
    keep: int = 100,
    margin_samples: int = 1000,
    backend: str = "auto",
    threads: int | None = None,
    dask: str | None = None,
    dask_timeout: float = 10.0,
    progress: bool | Progress | None = False,
) -> RobustnessResult:
    """Monte Carlo robustness of a design over perturbed plants.

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle, preset name or TOML path.
    rule : str, optional
        Tuning rule (see :func:`auvdepth.design.tuning.rule_names`) applied to the nominal IPDT
        model; ignored when ``gains`` is given.
    samples : int
        Number of variants N, 1 .. MAX_SAMPLES.
    spread : float
        Relative spread of each perturbed parameter [-], 0 <= spread < 1 (0.2: +-20 %).
    speed_spread : float
        Relative spread of the forward speed [-] (linear study).
    seed : int
        Seed; the same seed gives the same numbers, bit for bit.
    model : {'linear', 'ipdt'}
        Perturb the vehicle's coefficients (linear depth-plane model, eq. (14)) or the
        IPDT model's K and d (eq. (18)).
    convention : str, optional
        Modelling convention (default: the vehicle's).
    gain_margin : float, optional
        A_m [-] for rules that take it (Kadam & Tiwari eqs. (20)-(21)).
    fit_method : str
        IPDT identification method of the nominal design model.
    gains : ControllerGains, optional
        Test these gains instead of tuning.
    t_end, dt : float
        Duration and sample time [s].
    step : float
        Depth step [m].
    saturation : float, None or 'vehicle'
        Stern-plane limit [rad]; 'vehicle' (default) uses the vehicle's.
    rate_limit : float, optional
        Stern-plane rate limit [rad/s].
    actuator_time_constant : float, optional
        Actuator lag [s] (default: the vehicle's).
    extra_delay : float
        Extra input delay of every variant [s].
    chunk_size : int
        Variants per chunk (memory per chunk ~ 1 kB per variant plus kept series).
    keep : int
        Trajectories kept (variants 0 .. keep - 1) for the envelope plot.
    margin_samples : int
        Variants (0 .. margin_samples - 1) whose stability margins are computed
        (~1 ms each); 0 for none.
    backend : {'auto', 'numba', 'numpy'}
        Batch kernel.
    threads : int, optional
        Kernel threads for a local run (default: all CPUs).
    dask : str, optional
        None: run locally; 'local': a LocalCluster on 127.0.0.1 (2 workers); otherwise
        the address of a dask.distributed scheduler.
    dask_timeout : float
        Seconds to wait for the scheduler and its workers [s].
    progress : bool or callable, optional
        A progress line on stderr (None: when stderr is a terminal), or a callable
        ``(done, total)``.

    Returns
    -------
    RobustnessResult

    Raises
    ------
    InputError
        Bad numbers, an unknown rule, Dask unavailable or unreachable.

    Examples
    --------
    >>> r = robustness_study("kadam-tiwari", "paper", samples=50, spread=0.3, t_end=20.0,
    ...                      dt=0.05, margin_samples=0, backend="numpy")
    >>> r.samples, r.metrics.iae.shape, r.fractions()["diverged"]
    (50, (50,), 0.0)
    """
    t_start = time.perf_counter()
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)):
        raise InputError(f"samples must be an integer, got {samples!r}")
    if not 1 <= samples <= MAX_SAMPLES:
        raise InputError(f"samples must be in 1 .. {MAX_SAMPLES}, got {samples}")
    for name, val in (
        ("chunk_size", chunk_size),
        ("keep", keep),
        ("margin_samples", margin_samples),
    ):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 0:
            raise InputError(f"{name} must be a non-negative integer, got {val!r}")
    if chunk_size < 1:
        raise InputError("chunk_size must be >= 1")
    if keep > 10_000:
        raise InputError(f"keep at most 10000 trajectories, got {keep}")
    if dask is not None and not isinstance(dask, str):
        raise InputError("dask must be 'local' or a scheduler address")
    dask_timeout = positive("dask_timeout", dask_timeout)
    uncertainty = Uncertainty(spread, speed_spread, model)
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    conv = veh.default_convention if convention is None else convention
    design, nominal_ipdt, notes = _design(veh, conv, rule, gain_margin, fit_method, gains)
    sat = veh.stern_plane_limit if saturation == "vehicle" else saturation
    tau = veh.actuator_time_constant if actuator_time_constant is None else actuator_time_constant
    chosen = check_backend(backend)
    settings = RobustnessSettings(
        vehicle=veh,
        convention=conv,
        uncertainty=uncertainty,
        seed=int(seed),
        gains=design,
        nominal_ipdt=nominal_ipdt,
        t_end=positive("t_end", t_end),
        dt=positive("dt", dt),
        step=float(step),
        saturation=sat,
        rate_limit=rate_limit,
        actuator_time_constant=non_negative("actuator_time_constant", tau),
        extra_delay=non_negative("extra_delay", extra_delay),
        keep=min(int(keep), int(samples)),
        margin_samples=min(int(margin_samples), int(samples)),
        backend=chosen,
        threads=_resolve_threads(threads, chosen),
    )
    settings.factors(0, 0)  # validates the seed
    nominal_plant: Any = nominal_ipdt if model == "ipdt" else build_linear_model(veh, conv)
    nominal = simulate(
        nominal_plant,
        design,
        t_end=settings.t_end,
        dt=settings.dt,
        reference=settings.step,
        saturation=sat,
        rate_limit=rate_limit,
        actuator_time_constant=settings.actuator_time_constant,
        extra_delay=settings.extra_delay,
    )

    K = nominal.time.size
    metric_parts: dict[int, BatchMetrics] = {}
    margins = {k: np.full(settings.margin_samples, np.nan) for k in _MARGIN_FIELDS}
    kept_depth = np.full((settings.keep, K), np.nan)
    kept_stern = np.full((settings.keep, K), np.nan)
    env_min = np.full(K, np.inf)
    env_max = np.full(K, -np.inf)
    failures = 0
    done = 0
    show = resolve_progress(progress)

    def on_chunk(c: ChunkResult) -> None:
        nonlocal done, failures
        metric_parts[c.start] = c.metrics
        kept_depth[c.kept] = c.depth
        kept_stern[c.kept] = c.stern_plane
        np.fmin(env_min, c.envelope_min, out=env_min)
        np.fmax(env_max, c.envelope_max, out=env_max)
        n = next(iter(c.margins.values())).size
        for k, v in c.margins.items():
            margins[k][c.start : c.start + n] = v
        failures += c.margin_failures
        done += c.stop - c.start
        if show is not None:
            show(done, samples)

    if show is not None:
        show(0, samples)
    spans = [(a, min(samples, a + chunk_size)) for a in range(0, samples, chunk_size)]
    task_settings = settings if dask is None else replace(settings, threads=1)
    calls = [(task_settings, a, b) for a, b in spans]  # one kernel thread per Dask worker
    executor = execute(run_chunk, calls, on_chunk, dask=dask, timeout=dask_timeout)
    metrics = BatchMetrics.concatenate([metric_parts[a] for a in sorted(metric_parts)])
    env_min[~np.isfinite(env_min)] = np.nan
    env_max[~np.isfinite(env_max)] = np.nan
    messages = list(notes)
    if settings.margin_samples and not _margins_available():
        messages.append("margins not computed: auvdepth.analysis.frequency is not available")
    elif failures:
        messages.append(f"margins could not be computed for {failures} variant(s)")
    return RobustnessResult(
        settings=settings,
        samples=int(samples),
        parameters=settings.factors(0, samples),
        metrics=metrics,
        margins=margins,
        time=nominal.time,
        kept_depth=kept_depth,
        kept_stern_plane=kept_stern,
        envelope_min=env_min,
        envelope_max=env_max,
        nominal=nominal,
        executor=executor,
        elapsed=time.perf_counter() - t_start,
        messages=tuple(messages),
    )


def _resolve_threads(threads: int | None, backend: str) -> int:
    from auvdepth.simulation.batch import default_threads

    if threads is None:
        return default_threads() if backend == "numba" else 1
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InputError(f"threads must be a positive integer, got {threads!r}")
    return int(threads)


# --------------------------------------------------------------------------- CLI entry


def run_robustness(
    vehicle: Vehicle | str = "kadam-tiwari",
    rule: str | None = "paper",
    *,
    samples: int = 1000,
    spread_percent: float = 20.0,
    speed_spread_percent: float = 0.0,
    out: str | Path | None = None,
    force: bool = False,
    progress: bool | Progress | None = None,
    **options: Any,
) -> RobustnessResult:
    """The ``auvdepth robustness`` command: :func:`robustness_study`, then the output folder.

    Parameters
    ----------
    vehicle, rule, samples
        As :func:`robustness_study`.
    spread_percent, speed_spread_percent : float
        Spreads in percent [%] (the CLI's ``--spread``, ``--speed-spread``), 0 <= x < 100.
    out : str or Path, optional
        Output folder: ``summary.json``, ``variants.npz`` (per-variant parameters,
        metrics, margins), ``variants.csv`` (up to 100 000 variants),
        ``trajectories.npz``, ``histograms.png``, ``envelope.png``. Written into a
        temporary folder and renamed when complete, so an interrupted or failed run
        leaves none. Checked before the run.
    force : bool
        Replace an existing ``out``.
    progress : bool or callable, optional
        As :func:`robustness_study`; default: a progress line when stderr is a terminal.
    **options
        Further keywords of :func:`robustness_study` (seed, model, convention,
        gain_margin, dask, dask_timeout, margin_samples, chunk_size, t_end, dt, ...).

    Returns
    -------
    RobustnessResult
        ``result.to_dict()`` is the JSON summary, :func:`format_robustness` the table.

    Raises
    ------
    InputError
        Bad numbers (messages in the CLI's terms), Dask unavailable or unreachable.
    OutputError
        ``out`` exists (without ``force``), is a file, or cannot be written.
    """
    pct = {}
    for flag, value in (("--spread", spread_percent), ("--speed-spread", speed_spread_percent)):
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise InputError(f"{flag} must be a number of percent, got {value!r}") from None
        if not math.isfinite(x) or x < 0.0:
            raise InputError(f"{flag} must be >= 0 %, got {value!r}")
        if x >= 100.0:
            raise InputError(
                f"{flag} {x:g} % is absurd: a factor 1 +- {x:g} % can flip a coefficient's "
                "sign or make it zero; give less than 100 (e.g. 20-50)"
            )
        pct[flag] = x / 100.0
    if out is not None:
        target = Path(out)
        if target.exists() and not target.is_dir():
            raise OutputError(f"--out {str(target)!r} is a file, not a folder; give a folder path")
        if target.exists() and not force:
            raise OutputError(
                f"output folder {str(target)!r} already exists; use --force to replace it or "
                "choose another --out"
            )
    result = robustness_study(
        vehicle,
        rule,
        samples=samples,
        spread=pct["--spread"],
        speed_spread=pct["--speed-spread"],
        progress=progress,
        **options,
    )
    if out is not None:
        from auvdepth.report.robustness import write_output

        write_output(result, Path(out), force=force)
    return result
