"""Robustness of a depth-autopilot design over uncertain plants (Monte Carlo).

How does a design tuned on the nominal model hold when the hydrodynamic coefficients are
off by +-20-50 % and the speed varies? :func:`robustness_study` draws N plant variants
(:mod:`auvdepth.models.uncertainty`), simulates the closed loop of each with the nominal design
(:func:`auvdepth.simulation.batch.simulate_batch`, exact ZOH per variant, actuator limits), and
reduces them to distributions of rise time, settling time, overshoot, peak stern-plane
angle, IAE, time in saturation, the fractions that diverge or do not settle, and the gain,
phase and delay margins with the exact delay of every variant (or of the first
``margin_samples``), all variants of a chunk at once
(:func:`auvdepth.analysis.frequency.batch_stability_margins`).

The variants are processed in chunks (memory O(chunk) plus ~10 floats per variant for the
per-variant metrics, which are kept: 80 MB at 10^6 variants), locally or as tasks on a
dask.distributed scheduler (``dask='local'`` starts a LocalCluster on loopback). A chunk's
settings are a :class:`RobustnessSettings` (what a Dask task receives), :func:`run_chunk`
is the task and :class:`ChunkResult` its result. The result depends only on the settings and
the seed: not on the chunk size, the threads or where the chunks run (see
:mod:`auvdepth.models.uncertainty` for the random streams and :mod:`auvdepth.simulation.batch`
for the per-variant determinism).

:class:`RobustnessResult` holds the per-variant arrays; :meth:`RobustnessResult.summary`
reduces them to percentiles. The text report, the figures and the output folder are in
:mod:`auvdepth.report.robustness` (:func:`auvdepth.report.robustness.run_robustness` is the
command-line entry: study, then the output folder).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from auvdepth.design.nominal import nominal_model
from auvdepth.errors import AuvdepthError, InputError
from auvdepth.jit import check_backend, default_threads
from auvdepth.models.controller import CascadeGains, ControllerGains
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import build_linear_model
from auvdepth.models.transfer import state_space_coefficients
from auvdepth.models.uncertainty import (
    Uncertainty,
    ipdt_variants,
    linear_model_variants,
    perturbation_factors,
)
from auvdepth.models.vehicle import Vehicle, load_vehicle
from auvdepth.simulation.batch import simulate_batch
from auvdepth.simulation.inputs import LoopSettings
from auvdepth.simulation.linear import simulate
from auvdepth.simulation.plants import PlantBatch
from auvdepth.simulation.results import METRIC_NAMES, BatchMetrics, SimulationResult
from auvdepth.studies.scaleout import Progress, execute, resolve_progress
from auvdepth.validation import (
    positive,
    shorten,
)

__all__ = [
    "KEPT_TRAJECTORY_BYTES",
    "MAX_SAMPLES",
    "PERCENTILES",
    "ChunkResult",
    "RobustnessResult",
    "RobustnessSettings",
    "robustness_study",
    "run_chunk",
]

#: Largest number of variants of one study [-]. A study keeps about 75 bytes per variant
#: (its step metrics; the perturbation factors are drawn again from the seed when asked
#: for), besides a chunk's working memory and the kept trajectories.
MAX_SAMPLES: int = 20_000_000
#: Memory the kept trajectories may take [B] (256 MiB): depth and stern plane of each kept
#: variant, 16 B per sample, held twice while a chunk hands them over. With longer runs
#: fewer trajectories are kept (none beyond 8 million samples per run), with a message.
KEPT_TRAJECTORY_BYTES: int = 256 * 2**20
#: Percentiles of the summary [%].
PERCENTILES: tuple[float, ...] = (1.0, 5.0, 25.0, 50.0, 75.0, 95.0, 99.0)

_MARGIN_FIELDS = ("gain_margin", "phase_margin", "delay_margin", "stable")

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class RobustnessSettings:
    """Everything one chunk of a study needs (picklable; sent to Dask workers).

    Attributes
    ----------
    vehicle : Vehicle
        Nominal vehicle.
    convention : str
        Modelling convention of its linear model.
    uncertainty : Uncertainty
        How variants are drawn.
    seed : int
        Seed of the variant streams.
    gains : ControllerGains
        The design under test (kp [rad/m], ki [rad/(m s)], kd [rad s/m], Tf [s]).
    nominal_ipdt : IPDTModel or None
        Nominal IPDT model (the design model; perturbed in an ``'ipdt'`` study).
    loop : LoopSettings
        The run of every variant (t_end, dt [s], the depth command, the servo with the
        vehicle's values filled in, the extra input delay of every variant [s]).
    keep : int
        Trajectories kept: variants 0 .. keep - 1.
    margin_samples : int
        Margins computed for variants 0 .. margin_samples - 1 (all, by default).
    backend : str
        Batch kernel (resolved, ``'numba'`` or ``'numpy'``).
    threads : int
        Kernel threads per chunk.
    """

    vehicle: Vehicle
    convention: str
    uncertainty: Uncertainty
    seed: int
    gains: ControllerGains | CascadeGains
    nominal_ipdt: IPDTModel | None
    loop: LoopSettings
    keep: int
    margin_samples: int
    backend: str
    threads: int

    def factors(self, start: int, stop: int) -> FloatArray:
        """Perturbation factors of variants start .. stop - 1 [-]."""
        return perturbation_factors(self.uncertainty, self.seed, start, stop)

    def plants(self, start: int, stop: int) -> tuple[PlantBatch, FloatArray]:
        """The plant variants start .. stop - 1 and their speeds [m/s]."""
        f = self.factors(start, stop)
        if self.uncertainty.model == "ipdt":
            assert self.nominal_ipdt is not None  # robustness_study requires it for 'ipdt'
            K, d = ipdt_variants(self.nominal_ipdt, f)
            return PlantBatch.ipdt(K, d), np.full(stop - start, self.vehicle.speed)
        A, B, speed = linear_model_variants(self.vehicle, self.convention, self.uncertainty, f)
        return PlantBatch(A, B, np.zeros(stop - start), 3, "linear"), speed

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings (angles in degrees with ``_deg``)."""
        return {
            "vehicle": self.vehicle.name,
            "convention": self.convention,
            "uncertainty": self.uncertainty.to_dict(),
            "seed": self.seed,
            "gains": self.gains.to_dict(),
            "nominal_ipdt": None if self.nominal_ipdt is None else self.nominal_ipdt.to_dict(),
            "t_end": self.loop.t_end,
            "dt": self.loop.dt,
            "step": self.loop.to_dict()["reference"],
            "saturation_deg": self.loop.to_dict()["saturation_deg"],
            "rate_limit_deg_s": self.loop.to_dict()["rate_limit_deg_s"],
            "actuator_time_constant": self.loop.actuator_time_constant,
            "limit_on": self.loop.limit_on,
            "extra_delay": self.loop.extra_delay,
            "kept_trajectories": self.keep,
            "margin_samples": self.margin_samples,
            "backend": self.backend,
        }


# --------------------------------------------------------------------------- one chunk


@dataclass(frozen=True)
class ChunkResult:
    """Result of variants start .. stop - 1 (see :func:`run_chunk`)."""

    start: int
    stop: int
    metrics: BatchMetrics
    kept: NDArray[np.int64]
    depth: FloatArray
    stern_plane: FloatArray
    envelope_min: FloatArray
    envelope_max: FloatArray
    margins: dict[str, FloatArray]
    margin_failures: int


def _margins_available() -> bool:
    try:
        from auvdepth.analysis.frequency import stability_margins  # noqa: F401
    except ImportError:
        return False
    return True


def _variant_margins(
    s: RobustnessSettings, plants: PlantBatch, count: int
) -> tuple[dict[str, FloatArray], int]:
    """Margins of the first ``count`` variants of a chunk (exact delay), all at once; NaN
    where they cannot be computed (counted). A cascade's are those at the stern plane, both
    loops closed (:func:`auvdepth.analysis.cascade.stern_plane_loop`)."""
    out = {name: np.full(count, np.nan) for name in _MARGIN_FIELDS}
    if count == 0 or not _margins_available():
        return out, 0
    from auvdepth.analysis.frequency import MIN_COMPILED_LOOPS, batch_stability_margins

    gains: Any = s.gains
    tau = float(s.loop.servo.time_constant)
    if isinstance(s.gains, CascadeGains):
        from auvdepth.analysis.cascade import stern_plane_loop_coefficients

        num, den = stern_plane_loop_coefficients(
            plants.A[:count], plants.B[:count], s.gains, actuator_time_constant=tau
        )
        gains, tau = ControllerGains(kp=1.0), 0.0  # the loop has the controller and the lag
    elif plants.kind == "ipdt":  # K e^{-ds}/s
        num, den = plants.B[:count, :1], np.tile([1.0, 0.0], (count, 1))
    else:  # the depth transfer functions, as depth_transfer_function gives them
        output = np.zeros(plants.A.shape[1])
        output[plants.output_index] = 1.0
        num, den = state_space_coefficients(plants.A[:count], plants.B[:count], output)
    if tau > 0.0:  # the servo's lag 1/(tau s + 1) is part of the loop
        lagged = np.zeros((den.shape[0], den.shape[1] + 1))
        lagged[:, :-1] += tau * den
        lagged[:, 1:] += den
        num = np.hstack([np.zeros((num.shape[0], 1)), num])
        den = lagged
    # compiled or not by the size of the study, not of the chunk (the same choice for
    # every chunk, wherever it runs)
    big = s.backend == "numba" and s.margin_samples >= MIN_COMPILED_LOOPS
    try:
        m = batch_stability_margins(
            num, den, gains, plants.input_delay[:count] + s.loop.extra_delay,
            threads=s.threads, backend="numba" if big else "python",
        )  # fmt: skip
    except (AuvdepthError, ArithmeticError, ValueError):
        return out, count
    for name in ("gain_margin", "phase_margin", "delay_margin"):
        out[name] = getattr(m, name)
    out["stable"] = np.where(m.failed, np.nan, m.stable.astype(float))
    return out, int(np.sum(m.failed))


def run_chunk(settings: RobustnessSettings, start: int, stop: int) -> ChunkResult:
    """Simulate variants start .. stop - 1 and reduce them (a pure function of its input).

    This is the task run locally or on a Dask worker.
    """
    s = settings
    plants, _ = s.plants(start, stop)
    keep = np.arange(start, min(stop, s.keep)) - start
    res = simulate_batch(plants, s.gains, s.loop, keep=keep, backend=s.backend, threads=s.threads)
    n_margins = max(0, min(stop, s.margin_samples) - start)
    margins, failures = _variant_margins(s, plants, n_margins)
    return ChunkResult(
        start=start,
        stop=stop,
        metrics=res.metrics,
        kept=res.kept + start,
        depth=res.depth,
        stern_plane=res.stern_plane,
        envelope_min=res.envelope_min,
        envelope_max=res.envelope_max,
        margins=margins,
        margin_failures=failures,
    )


# --------------------------------------------------------------------------- result


def _stats(x: FloatArray) -> dict[str, Any]:
    """Count, mean, std, min, percentiles, max of the finite values; infinite and
    undefined (NaN) values are counted apart (an infinite gain margin is common)."""
    finite = np.isfinite(x)
    v = x[finite]
    out: dict[str, Any] = {
        "count": int(v.size),
        "infinite": int(np.sum(np.isinf(x))),
        "undefined": int(np.sum(np.isnan(x))),
    }
    if v.size == 0:
        return out
    out |= {"mean": float(np.mean(v)), "std": float(np.std(v)), "min": float(v.min())}
    q = np.percentile(v, PERCENTILES)
    out |= {f"p{p:g}": float(val) for p, val in zip(PERCENTILES, q, strict=True)}
    out["max"] = float(v.max())
    return out


def _histogram(x: FloatArray, bins: int = 40) -> dict[str, Any]:
    v = x[np.isfinite(x)]
    if v.size == 0:
        return {"counts": [], "edges": []}
    lo, hi = np.percentile(v, [0.5, 99.5])
    if hi <= lo:
        lo, hi = lo - 0.5, hi + 0.5
    counts, edges = np.histogram(np.clip(v, lo, hi), bins=bins, range=(lo, hi))
    return {
        "counts": counts.tolist(),
        "edges": edges.tolist(),
        "below": int(np.sum(v < lo)),
        "above": int(np.sum(v > hi)),
        "note": "values outside [edges[0], edges[-1]] are counted in the first or last bin",
    }


@dataclass(frozen=True)
class RobustnessResult:
    """Outcome of a robustness study.

    Attributes
    ----------
    settings : RobustnessSettings
    samples : int
        Number of variants N.
    parameters : ndarray, shape (N, P)
        Perturbation factors of each variant [-] (columns: ``settings.uncertainty.
        parameter_names``), drawn again from the seed on first use (the same numbers, bit
        for bit: a study does not hold them while it runs).
    metrics : BatchMetrics
        Per-variant step metrics (NaN where undefined; diverged variants NaN).
    margins : dict of ndarray
        ``gain_margin`` [-], ``phase_margin`` [rad], ``delay_margin`` [s], ``stable``
        (1/0) of variants 0 .. len - 1 (continuous-time loop, exact delay).
    time : ndarray
        Sample times [s].
    kept_depth, kept_stern_plane : ndarray, shape (keep, K)
        Depth [m] and stern-plane angle [rad] of variants 0 .. keep - 1 (fewer than asked
        when they would take more than :data:`KEPT_TRAJECTORY_BYTES`; see ``messages``).
    envelope_min, envelope_max : ndarray
        Pointwise depth range over all (not diverged) variants [m].
    nominal : SimulationResult
        The nominal plant with the same design and settings.
    executor : str
        Where the chunks ran.
    elapsed : float
        Wall time of the study [s].
    messages : tuple of str
    """

    settings: RobustnessSettings
    samples: int
    metrics: BatchMetrics
    margins: dict[str, FloatArray]
    time: FloatArray
    kept_depth: FloatArray
    kept_stern_plane: FloatArray
    envelope_min: FloatArray
    envelope_max: FloatArray
    nominal: SimulationResult
    executor: str
    elapsed: float
    messages: tuple[str, ...] = field(default=())

    @functools.cached_property
    def parameters(self) -> FloatArray:
        """Perturbation factors of every variant [-], shape (N, P) (see the class)."""
        return self.settings.factors(0, self.samples)

    def fractions(self) -> dict[str, Any]:
        """Fractions of the variants that diverged, did not settle, saturated, or are
        unstable by their margins (of the variants with margins) [-]."""
        m = self.metrics
        out: dict[str, Any] = {
            "diverged": float(np.mean(m.diverged)),
            "not_settled": float(np.mean(~np.isfinite(m.settling_time))),
            "saturated": float(np.mean(np.nan_to_num(m.time_in_saturation) > 0.0)),
        }
        stable = self.margins["stable"]
        known = stable[np.isfinite(stable)]
        out["unstable_by_margins"] = float(np.mean(known == 0.0)) if known.size else None
        out["margin_sample_size"] = int(known.size)
        return out

    def summary(self) -> dict[str, Any]:
        """Percentiles of each metric over the variants where it is defined."""
        m = self.metrics
        return {
            "rise_time": _stats(m.rise_time),
            "settling_time": _stats(m.settling_time),
            "overshoot_percent": _stats(m.overshoot_percent),
            "peak_stern_plane_deg": _stats(np.degrees(m.peak_stern_plane)),
            "iae": _stats(m.iae),
            "ise": _stats(m.ise),
            "steady_state_error": _stats(m.steady_state_error),
            "time_in_saturation": _stats(m.time_in_saturation),
            "gain_margin": _stats(self.margins["gain_margin"]),
            "phase_margin_deg": _stats(np.degrees(self.margins["phase_margin"])),
            "delay_margin": _stats(self.margins["delay_margin"]),
        }

    def histograms(self) -> dict[str, Any]:
        """Histograms (counts, edges) of the main distributions."""
        m = self.metrics
        data = {
            "overshoot_percent": m.overshoot_percent,
            "settling_time": m.settling_time,
            "rise_time": m.rise_time,
            "peak_stern_plane_deg": np.degrees(m.peak_stern_plane),
            "iae": m.iae,
            "time_in_saturation": m.time_in_saturation,
            "gain_margin": self.margins["gain_margin"],
            "phase_margin_deg": np.degrees(self.margins["phase_margin"]),
        }
        return {k: _histogram(v) for k, v in data.items()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no per-variant arrays)."""
        return {
            "samples": self.samples,
            "settings": self.settings.to_dict(),
            "nominal": self.nominal.metrics.to_dict(),
            "fractions": self.fractions(),
            "summary": self.summary(),
            "executor": self.executor,
            "elapsed_s": self.elapsed,
            "messages": list(self.messages),
        }


# --------------------------------------------------------------------------- study


def _design(
    veh: Vehicle,
    convention: str,
    rule: str | None,
    gain_margin: float | None,
    fit_method: str,
    gains: ControllerGains | CascadeGains | None,
    model: str = "linear",
) -> tuple[ControllerGains | CascadeGains, IPDTModel | None, list[str]]:
    if gains is not None and model == "linear":
        # no IPDT model is needed (nor possible for a vehicle unstable in pitch)
        return gains, None, [f"gains given explicitly ({gains.form})"]
    nominal = nominal_model(veh, convention, fit_method=fit_method)
    fitted = replace(nominal.ipdt, label=nominal.name)  # the design model, named
    if gains is not None:
        return gains, fitted, [f"gains given explicitly ({gains.form})"]
    if rule is None:
        raise InputError("give a tuning rule or explicit gains")
    try:
        from auvdepth.design.rules import get_rule
        from auvdepth.design.tuning import tune
    except ImportError:
        raise InputError("tuning rules are not available in this installation") from None
    if gain_margin is None and "gain_margin" in get_rule(rule).parameters:
        gain_margin = 2.0  # the default specification of the rules that take one
    res = tune(rule, fitted, gain_margin=gain_margin)
    notes = [f"design: rule {rule!r} on the {nominal.name}"]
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
    gain_margin: float | None = None,
    fit_method: str = "ramp-asymptote",
    gains: ControllerGains | CascadeGains | None = None,
    settings: LoopSettings | None = None,
    chunk_size: int = 10_000,
    keep: int = 100,
    margin_samples: int | None = None,
    backend: str = "auto",
    threads: int | None = None,
    dask: str | None = None,
    dask_timeout: float = 10.0,
    progress: bool | Progress | None = False,
    **changes: Any,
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
        A_m [-] for the rules that take one (``'paper'``, Kadam & Tiwari eqs. (20)-(21),
        and ``'gain-margin'``); default 2 for them. The other rules refuse it.
    fit_method : str
        IPDT identification method of the nominal design model.
    gains : ControllerGains, optional
        Test these gains instead of tuning.
    settings : LoopSettings, optional
        The run of every variant (:class:`~auvdepth.simulation.inputs.LoopSettings`;
        default 60 s at dt = 0.01 s, a 1 m step, the vehicle's servo: ``'vehicle'``
        fields take ``vehicle.servo``); ``extra_delay`` [s] is added to every variant; no
        load disturbance.
    chunk_size : int
        Variants per chunk (memory per chunk ~ 1 kB per variant plus kept series).
    keep : int
        Trajectories kept (variants 0 .. keep - 1) for the envelope plot.
    margin_samples : int, optional
        Variants (0 .. margin_samples - 1) whose stability margins are computed; all of
        them by default, 0 for none. About 0.3 ms each, or 25 us compiled by numba,
        which the numba backend does from
        :data:`~auvdepth.analysis.frequency.MIN_COMPILED_LOOPS` of them on.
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
    **changes
        Fields of :class:`~auvdepth.simulation.inputs.LoopSettings` replacing those of
        ``settings``.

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
        raise InputError(f"samples must be an integer, got {shorten(samples)}")
    if not 1 <= samples <= MAX_SAMPLES:
        raise InputError(f"samples must be in 1 .. {MAX_SAMPLES}, got {shorten(int(samples))}")
    if margin_samples is None:
        margin_samples = int(samples)
    for name, val in (
        ("chunk_size", chunk_size),
        ("keep", keep),
        ("margin_samples", margin_samples),
    ):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 0:
            raise InputError(f"{name} must be a non-negative integer, got {shorten(val)}")
    if chunk_size < 1:
        raise InputError("chunk_size must be >= 1")
    if keep > 10_000:
        raise InputError(f"keep at most 10000 trajectories, got {shorten(keep)}")
    if dask is not None and not isinstance(dask, str):
        raise InputError("dask must be 'local' or a scheduler address")
    dask_timeout = positive("dask_timeout", dask_timeout)
    uncertainty = Uncertainty(spread, speed_spread, model)
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    conv = veh.default_convention if convention is None else convention
    design, nominal_ipdt, notes = _design(veh, conv, rule, gain_margin, fit_method, gains, model)
    loop = LoopSettings.of(settings, changes).with_servo(veh.servo)
    if loop.disturbance is not None:
        raise InputError("a robustness study takes no load disturbance")
    chosen = check_backend(backend, "numpy")
    plan = RobustnessSettings(
        vehicle=veh,
        convention=conv,
        uncertainty=uncertainty,
        seed=int(seed),
        gains=design,
        nominal_ipdt=nominal_ipdt,
        loop=loop,
        keep=_kept(min(int(keep), int(samples)), loop.t_end, loop.dt, notes),
        margin_samples=min(int(margin_samples), int(samples)),
        backend=chosen,
        threads=_resolve_threads(threads, chosen),
    )
    plan.factors(0, 0)  # validates the seed
    nominal_plant: Any = nominal_ipdt if model == "ipdt" else build_linear_model(veh, conv)
    nominal = simulate(nominal_plant, design, loop)

    K = nominal.time.size
    metric_arrays = {
        name: np.empty(samples, dtype=bool if name == "diverged" else np.float64)
        for name in METRIC_NAMES
    }  # filled chunk by chunk: no list of parts to concatenate
    margins = {k: np.full(plan.margin_samples, np.nan) for k in _MARGIN_FIELDS}
    kept_depth = np.full((plan.keep, K), np.nan)
    kept_stern = np.full((plan.keep, K), np.nan)
    env_min = np.full(K, np.inf)
    env_max = np.full(K, -np.inf)
    failures = 0
    done = 0
    show = resolve_progress(progress)

    def on_chunk(c: ChunkResult) -> None:
        nonlocal done, failures
        for name in METRIC_NAMES:
            metric_arrays[name][c.start : c.stop] = getattr(c.metrics, name)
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
    task_settings = plan if dask is None else replace(plan, threads=1)
    calls = [(task_settings, a, b) for a, b in spans]  # one kernel thread per Dask worker
    executor = execute(run_chunk, calls, on_chunk, dask=dask, timeout=dask_timeout)
    metrics = BatchMetrics(**metric_arrays)
    env_min[~np.isfinite(env_min)] = np.nan
    env_max[~np.isfinite(env_max)] = np.nan
    messages = list(notes)
    if plan.margin_samples and not _margins_available():
        messages.append("margins not computed: auvdepth.analysis.frequency is not available")
    elif failures:
        messages.append(f"margins could not be computed for {failures} variant(s)")
    return RobustnessResult(
        settings=plan,
        samples=int(samples),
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


def _kept(keep: int, t_end: float, dt: float, notes: list[str]) -> int:
    """The trajectories kept within :data:`KEPT_TRAJECTORY_BYTES` (a note when fewer)."""
    per_run = 32.0 * (math.floor(t_end / dt + 1e-9) + 1)  # depth + stern plane, twice [B]
    fits = int(KEPT_TRAJECTORY_BYTES // per_run)
    if keep > fits:
        notes.append(
            f"kept {fits} of the {keep} trajectories asked for: {keep} of "
            f"{shorten(per_run / 32.0)} samples would need {shorten(keep * per_run / 2**30)} GiB "
            f"(the kept trajectories may take {KEPT_TRAJECTORY_BYTES // 2**20} MiB)"
        )
        return fits
    return keep


def _resolve_threads(threads: int | None, backend: str) -> int:
    if threads is None:
        return default_threads() if backend == "numba" else 1
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InputError(f"threads must be a positive integer, got {threads!r}")
    return int(threads)
