"""Seeded plant uncertainty for robustness studies.

Hydrodynamic derivatives are known to perhaps +-20-50 %, and the speed varies. A study
draws N plant variants: every perturbed coefficient c is replaced by c (1 + s U) with U
uniform on [-1, 1) and s the spread (a fraction), independently per coefficient and
variant; the forward speed likewise with its own spread. For an IPDT study the gain K and
the dead time d are perturbed the same way.

Reproducibility: the uniform draws of variant i depend only on (seed, i). Variants are
grouped in fixed sampling blocks of :data:`SAMPLING_BLOCK`; block b uses the generator
``PCG64(SeedSequence(seed, spawn_key=(b,)))`` (the b-th child of ``SeedSequence(seed)``),
so any range of variants can be generated on its own, in any process, with the same
result: chunking and local vs distributed execution do not change the variants, and the
first n variants of a study of N > n are those of a study of n.

The linear models of the variants are built by a vectorised form of
:func:`auvdepth.models.linear.build_linear_model` (Kadam & Tiwari eqs. (5)-(14)); each call
checks its first variant against ``build_linear_model`` itself and falls back to it
variant by variant if they ever disagree (a new convention, say).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from auvdepth.errors import InputError, ModelError
from auvdepth.models.ipdt import IPDTModel
from auvdepth.models.linear import build_linear_model
from auvdepth.models.vehicle import CONVENTIONS, REQUIRED_COEFFICIENTS, Coefficient, Vehicle

__all__ = [
    "HYDRODYNAMIC_COEFFICIENTS",
    "SAMPLING_BLOCK",
    "Uncertainty",
    "ipdt_variants",
    "linear_model_variants",
    "perturbation_factors",
    "uniform_draws",
]

#: The hydrodynamic derivatives perturbed by default: the vehicle file's required
#: coefficients but the rigid-body m and I_y (nor x_g).
HYDRODYNAMIC_COEFFICIENTS: tuple[str, ...] = tuple(
    name for name in REQUIRED_COEFFICIENTS if name not in ("m", "I_y")
)

#: Variants per sampling block (the unit of the seeded random streams) [-].
SAMPLING_BLOCK: int = 1024

FloatArray = NDArray[np.float64]


def _fraction(name: str, value: float, flag: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x) or x < 0.0:
        raise InputError(f"{name} must be >= 0, got {value!r}")
    if x >= 1.0:
        raise InputError(
            f"{name} = {100 * x:g} % is absurd: a factor 1 +- {100 * x:g} % can flip a "
            f"coefficient's sign or make it zero; give {flag} below 100 (e.g. 20-50)"
        )
    return x


@dataclass(frozen=True)
class Uncertainty:
    """How the plant variants of a robustness study are drawn.

    Parameters
    ----------
    spread : float
        Relative spread s of each perturbed parameter [-], 0 <= s < 1 (0.2 for +-20 %):
        the parameter is multiplied by 1 + s U, U ~ uniform[-1, 1).
    speed_spread : float
        Relative spread of the forward speed [-], 0 <= s < 1 (linear models only).
    model : {'linear', 'ipdt'}
        ``'linear'``: the vehicle's linear depth-plane model with perturbed hydrodynamic
        coefficients (and speed); ``'ipdt'``: the IPDT model with perturbed K and d.
    coefficients : tuple of str
        Coefficients perturbed in a linear study (default: the hydrodynamic ones).

    Examples
    --------
    >>> Uncertainty(0.2).parameter_names[:3]
    ('Z_wdot', 'Z_qdot', 'Z_w')
    """

    spread: float
    speed_spread: float = 0.0
    model: Literal["linear", "ipdt"] = "linear"
    coefficients: tuple[str, ...] = HYDRODYNAMIC_COEFFICIENTS

    def __post_init__(self) -> None:
        object.__setattr__(self, "spread", _fraction("spread", self.spread, "--spread"))
        object.__setattr__(
            self,
            "speed_spread",
            _fraction("speed_spread", self.speed_spread, "--speed-spread"),
        )
        if self.model not in ("linear", "ipdt"):
            raise InputError(f"model must be 'linear' or 'ipdt', got {self.model!r}")
        unknown = [c for c in self.coefficients if c not in HYDRODYNAMIC_COEFFICIENTS]
        if unknown:
            raise InputError(
                f"cannot perturb {', '.join(unknown)}; choose among "
                f"{', '.join(HYDRODYNAMIC_COEFFICIENTS)}"
            )
        object.__setattr__(self, "coefficients", tuple(self.coefficients))

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the perturbed parameters, the columns of the factor arrays."""
        if self.model == "ipdt":
            return ("K", "d")
        return (*self.coefficients, "speed")

    def spreads(self) -> FloatArray:
        """Spread of each parameter [-], in the order of :attr:`parameter_names`."""
        if self.model == "ipdt":
            return np.array([self.spread, self.spread])
        return np.array([self.spread] * len(self.coefficients) + [self.speed_spread])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (spreads in percent)."""
        return {
            "model": self.model,
            "spread_percent": 100.0 * self.spread,
            "speed_spread_percent": 100.0 * self.speed_spread,
            "parameters": list(self.parameter_names),
            "distribution": "factor 1 + spread * U, U uniform on [-1, 1), independent",
            "sampling_block": SAMPLING_BLOCK,
        }


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def uniform_draws(seed: int, start: int, stop: int, columns: int) -> FloatArray:
    """U(-1, 1) draws of variants start .. stop - 1, shape (stop - start, columns).

    Row i depends only on (seed, start + i) (see the module docstring).

    Examples
    --------
    >>> a = uniform_draws(7, 0, 3000, 2)
    >>> bool(np.array_equal(uniform_draws(7, 1500, 2100, 2), a[1500:2100]))
    True
    """
    seed = _check_seed(seed)
    if not 0 <= start <= stop:
        raise InputError(f"need 0 <= start <= stop, got {start}, {stop}")
    out = np.empty((stop - start, columns))
    b0, b1 = start // SAMPLING_BLOCK, -(-stop // SAMPLING_BLOCK)
    for b in range(b0, b1):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(b,))))
        block = rng.uniform(-1.0, 1.0, size=(SAMPLING_BLOCK, columns))
        lo = max(start, b * SAMPLING_BLOCK)
        hi = min(stop, (b + 1) * SAMPLING_BLOCK)
        out[lo - start : hi - start] = block[lo - b * SAMPLING_BLOCK : hi - b * SAMPLING_BLOCK]
    return out


def perturbation_factors(uncertainty: Uncertainty, seed: int, start: int, stop: int) -> FloatArray:
    """Factors 1 + s U of variants start .. stop - 1, one column per parameter [-]."""
    names = uncertainty.parameter_names
    u = uniform_draws(seed, start, stop, len(names))
    return 1.0 + uncertainty.spreads() * u


def ipdt_variants(nominal: IPDTModel, factors: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Gains K [m/(s rad)] and dead times d [s] of IPDT variants (factor columns K, d)."""
    return nominal.gain * factors[:, 0], nominal.dead_time * factors[:, 1]


def _perturbed_vehicle(vehicle: Vehicle, names: tuple[str, ...], row: FloatArray) -> Vehicle:
    coefficients = dict(vehicle.coefficients)
    for name, f in zip(names, row[: len(names)], strict=True):
        c = coefficients[name]
        coefficients[name] = dataclasses.replace(c, value=c.value * float(f))
    return dataclasses.replace(vehicle, coefficients=coefficients)


def linear_model_variants(
    vehicle: Vehicle,
    convention: str | None,
    uncertainty: Uncertainty,
    factors: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A (N, 4, 4), B (N, 4) and speeds (N,) [m/s] of the perturbed linear models.

    Parameters
    ----------
    vehicle : Vehicle
        Nominal vehicle.
    convention : str, optional
        Modelling convention (see :mod:`auvdepth.models.linear`).
    uncertainty : Uncertainty
        A ``'linear'`` uncertainty.
    factors : ndarray, shape (N, P)
        From :func:`perturbation_factors`.

    Returns
    -------
    A, B, speed
        Per variant, as ``build_linear_model`` of the vehicle with each perturbed
        coefficient's file value times its factor, at the perturbed speed.
    """
    conv = vehicle.default_convention if convention is None else convention
    build_linear_model(vehicle, conv)  # validates the convention for this vehicle
    names = uncertainty.coefficients
    speed = vehicle.speed * factors[:, len(names)]
    try:
        A, B = _vectorised_models(vehicle, conv, names, factors, speed)
        ok = conv in CONVENTIONS and _agrees(vehicle, conv, names, factors, speed, A, B)
    except (FloatingPointError, np.linalg.LinAlgError):
        ok = False
    if not ok:  # fall back on the reference builder, variant by variant
        A = np.empty((factors.shape[0], 4, 4))
        B = np.empty((factors.shape[0], 4))
        for i in range(factors.shape[0]):
            m = build_linear_model(
                _perturbed_vehicle(vehicle, names, factors[i]), conv, float(speed[i])
            )
            A[i], B[i] = m.A, m.B
    return A, B, speed


def _agrees(
    vehicle: Vehicle,
    conv: str,
    names: tuple[str, ...],
    factors: FloatArray,
    speed: FloatArray,
    A: FloatArray,
    B: FloatArray,
) -> bool:
    if factors.shape[0] == 0:
        return True
    ref = build_linear_model(_perturbed_vehicle(vehicle, names, factors[0]), conv, float(speed[0]))
    scale = max(1.0, float(np.max(np.abs(ref.A))), float(np.max(np.abs(ref.B))))
    return bool(
        np.allclose(A[0], ref.A, rtol=0, atol=1e-12 * scale)
        and np.allclose(B[0], ref.B, rtol=0, atol=1e-12 * scale)
    )


def _vectorised_models(
    vehicle: Vehicle,
    conv: str,
    names: tuple[str, ...],
    factors: FloatArray,
    u0: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """build_linear_model for arrays of coefficients and speeds (same equations)."""
    N = factors.shape[0]
    col = {name: factors[:, i] for i, name in enumerate(names)}

    def coef(name: str) -> Coefficient | None:
        return vehicle.coefficients.get(name)

    def v(name: str, at_speed: bool = False) -> FloatArray:
        c = coef(name)
        if c is None:
            return np.zeros(N)  # optional coefficient (x_g)
        speed = u0 if at_speed else vehicle.speed
        scaled: Any = c.at_speed(speed)  # type: ignore[arg-type]  # elementwise on arrays
        base = np.asarray(scaled, dtype=np.float64) * np.ones(N)
        return base * col[name] if name in col else base

    def v_at(name: str) -> FloatArray:
        return v(name, at_speed=True)

    m, xg = v("m"), v("x_g")
    val = v_at if conv == "dimensional" else v  # the force terms; the mass matrix at u_nom
    M = np.empty((N, 2, 2))  # statespace.mass_matrix
    M[:, 0, 0] = m - v("Z_wdot")
    M[:, 0, 1] = m * xg - v("Z_qdot")
    M[:, 1, 0] = m * xg - v("M_wdot")
    M[:, 1, 1] = v("I_y") - v("M_qdot")
    rhs = np.zeros((N, 2, 4))
    rhs[:, 0, 0] = val("Z_w")
    rhs[:, 1, 0] = val("M_w")
    rhs[:, 0, 3] = val("Z_delta_s")
    rhs[:, 1, 3] = val("M_delta_s")
    if conv == "paper":
        mt = coef("M_theta")
        if mt is None:
            raise ModelError("the vehicle has no M_theta")
        rhs[:, 0, 1] = v("Z_q") - m * u0
        rhs[:, 1, 1] = v("M_q") - m * xg * u0
        rhs[:, 1, 2] = mt.value * col.get("M_theta", np.ones(N))
        wq = np.linalg.solve(M, rhs)
    elif conv == "fossen":
        rhs[:, 0, 1] = v("Z_q")
        rhs[:, 1, 1] = v("M_q")
        rhs[:, 1, 2] = v_at("M_theta")
        wq = np.linalg.solve(M, rhs)
    elif conv == "nondimensional":
        L = vehicle.length
        rhs[:, 0, 1] = v("Z_q") + m
        rhs[:, 1, 1] = v("M_q") - m * xg
        rhs[:, 1, 2] = v_at("M_theta")
        prime = np.linalg.solve(M, rhs)
        out = np.stack([u0**2 / L, u0**2 / L**2], axis=1)[:, :, None]
        inp = np.stack([1.0 / u0, L / u0, np.ones(N), np.ones(N)], axis=1)[:, None, :]
        wq = out * prime * inp
    elif conv == "dimensional":
        rhs[:, 0, 1] = v_at("Z_q") + m * u0
        rhs[:, 1, 1] = v_at("M_q") - m * xg * u0
        rhs[:, 1, 2] = v_at("M_theta")
        wq = np.linalg.solve(M, rhs)
    else:
        raise ModelError(f"no vectorised builder for convention {conv!r}")
    if not np.all(np.isfinite(wq)):
        bad = np.flatnonzero(~np.isfinite(wq).all(axis=(1, 2)))
        raise ModelError(f"variants {bad[:5].tolist()}: the model has non-finite entries")
    A = np.zeros((N, 4, 4))
    A[:, :2, :3] = wq[:, :, :3]
    A[:, 2, 1] = 1.0  # theta' = q (eq. 10)
    A[:, 3, 0] = 1.0  # z' = w - u0 theta (eq. 11)
    A[:, 3, 2] = -u0
    B = np.zeros((N, 4))
    B[:, :2] = wq[:, :, 3]
    return A, B
