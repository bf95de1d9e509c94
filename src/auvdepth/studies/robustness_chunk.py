"""One chunk of a robustness study: its settings (:class:`RobustnessSettings`, what a
Dask task receives), its variants' simulation and margins (:func:`run_chunk`) and result
(:class:`ChunkResult`). :mod:`auvdepth.studies.robustness` runs the chunks and re-exports these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auvdepth.errors import AuvdepthError
from auvdepth.models.controller import ControllerGains
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import LinearModel
from auvdepth.models.transfer import depth_transfer_function
from auvdepth.models.uncertainty import (
    Uncertainty,
    ipdt_variants,
    linear_model_variants,
    perturbation_factors,
)
from auvdepth.models.vehicle import Vehicle
from auvdepth.simulation.batch import BatchMetrics, PlantBatch, simulate_batch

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
    nominal_ipdt : IPDTModel
        Nominal IPDT model (the design model; perturbed in an ``'ipdt'`` study).
    t_end, dt : float
        Duration and sample time [s].
    step : float
        Depth step commanded at t = 0 [m].
    saturation, rate_limit : float or None
        Stern-plane travel [rad] and rate [rad/s] limits.
    actuator_time_constant : float
        Stern-plane lag [s].
    extra_delay : float
        Input delay added to every variant [s].
    keep : int
        Trajectories kept: variants 0 .. keep - 1.
    margin_samples : int
        Margins computed for variants 0 .. margin_samples - 1.
    backend : str
        Batch kernel (resolved, ``'numba'`` or ``'numpy'``).
    threads : int
        Kernel threads per chunk.
    """

    vehicle: Vehicle
    convention: str
    uncertainty: Uncertainty
    seed: int
    gains: ControllerGains
    nominal_ipdt: IPDTModel
    t_end: float
    dt: float
    step: float
    saturation: float | None
    rate_limit: float | None
    actuator_time_constant: float
    extra_delay: float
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
            "nominal_ipdt": self.nominal_ipdt.to_dict(),
            "t_end": self.t_end,
            "dt": self.dt,
            "step": self.step,
            "saturation_deg": None if self.saturation is None else math.degrees(self.saturation),
            "rate_limit_deg_s": None if self.rate_limit is None else math.degrees(self.rate_limit),
            "actuator_time_constant": self.actuator_time_constant,
            "extra_delay": self.extra_delay,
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
    s: RobustnessSettings, plants: PlantBatch, speed: FloatArray, count: int
) -> tuple[dict[str, FloatArray], int]:
    """Margins of the first ``count`` variants of a chunk (exact delay), NaN on failure."""
    out = {name: np.full(count, np.nan) for name in _MARGIN_FIELDS}
    if count == 0 or not _margins_available():
        return out, 0
    from auvdepth.analysis.frequency import stability_margins

    failures = 0
    for i in range(count):
        plant: Any
        if plants.kind == "ipdt":
            plant = IPDTModel(float(plants.B[i, 0]), float(plants.input_delay[i]) + s.extra_delay)
        else:
            model = LinearModel(plants.A[i], plants.B[i], speed=float(speed[i]))
            plant = depth_transfer_function(model, input_delay=s.extra_delay)
        try:
            m = stability_margins(s.gains, plant)
        except (AuvdepthError, ArithmeticError, ValueError):
            failures += 1
            continue
        out["gain_margin"][i] = m.gain_margin
        out["phase_margin"][i] = m.phase_margin
        out["delay_margin"][i] = m.delay_margin
        out["stable"][i] = 1.0 if m.stable else 0.0
    return out, failures


def run_chunk(settings: RobustnessSettings, start: int, stop: int) -> ChunkResult:
    """Simulate variants start .. stop - 1 and reduce them (a pure function of its input).

    This is the task run locally or on a Dask worker.
    """
    s = settings
    plants, speed = s.plants(start, stop)
    keep = np.arange(start, min(stop, s.keep)) - start
    res = simulate_batch(
        plants,
        s.gains,
        t_end=s.t_end,
        dt=s.dt,
        reference=s.step,
        saturation=s.saturation,
        rate_limit=s.rate_limit,
        actuator_time_constant=s.actuator_time_constant,
        extra_delay=s.extra_delay,
        keep=keep,
        backend=s.backend,
        threads=s.threads,
    )
    n_margins = max(0, min(stop, s.margin_samples) - start)
    margins, failures = _variant_margins(s, plants, speed, n_margins)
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
