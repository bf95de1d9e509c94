"""The checks of every number that enters auvdepth, and the bounds they enforce.

One validation layer serves the command line and the public API: the CLI's numeric flags
are parsed against the same :class:`Bounds` the library functions check their arguments
with (:func:`auvdepth.simulation.inputs.setup_run` for the simulators,
:func:`auvdepth.design.tuning.tune`, :func:`auvdepth.models.ipdt.identify`, the models'
constructors). A value outside its bounds raises :class:`~auvdepth.errors.InputError` with
one line that names the quantity, the value (shortened to six digits), the allowed range
and the fix.

The bounds are generous physical limits that also keep every intermediate result finite
(no overflow, no division by a subnormal number):

- run length ``t_end`` and fit window: (0, 1e6] s (:data:`TIME_SPAN`);
- sample time ``dt``: [1e-6, 60] s (:data:`SAMPLE_TIME`);
- samples of a run, t_end / dt, and of a delay buffer, delay / dt: at most 10^7
  (:data:`MAX_SAMPLES`; a run keeps about 160 B per sample, 1.6 GB at the maximum);
- dead time and input delay: [0, 1e4] s (:data:`DELAY`);
- time constants (actuator lag, pre-filter, derivative filter, observer filter, SIMC
  tau_c, anti-windup tracking): [1e-6, 1e4] s, or 0 where 0 means none
  (:data:`TIME_CONSTANT`);
- IPDT gain K: [1e-6, 1e6] m/(s rad) (:data:`INTEGRATING_GAIN`);
- controller gains kp, ki, kd: |x| <= 1e12 for an analysis or a design
  (:data:`CONTROLLER_GAIN`), 0 or 1e-30 <= |x| <= 1e12 given on the command line
  (:data:`GIVEN_CONTROLLER_GAIN`);
- gain margin Am: [1e-3, 1e3] (:data:`GAIN_MARGIN`), (1, 1e3] for the exact gain-margin
  design (:data:`EXACT_GAIN_MARGIN`);
- phase margin: (0, 180) deg (:data:`PHASE_MARGIN`);
- forward speed u0: [1e-3, 1e3] m/s (:data:`SPEED`);
- stern-plane travel limit: (0, 90] deg (:data:`STERN_PLANE_LIMIT`); rate limit:
  (0, 1e5] deg/s (:data:`RATE_LIMIT`);
- depth step or command: |z| <= 1e4 m (:data:`DEPTH`); a dive: (0, 1e4] m
  (:data:`DEPTH_CHANGE`);
- load, an equivalent stern-plane angle: |load| <= 90 deg (:data:`LOAD`); its ramp
  rate: |rate| <= 90 deg/s (:data:`LOAD_RATE`);
- uncertainty spread: [0, 1), i.e. below 100 % (:data:`SPREAD`);
- verification tolerance: (0, 1], i.e. up to 100 % of the step (:data:`TOLERANCE`).

The library takes SI units and radians; the CLI's ``_deg`` flags are checked against the
same bounds in degrees (:meth:`Bounds.in_degrees`).
"""

from __future__ import annotations

import datetime
import math
import operator
import stat
from dataclasses import dataclass

from auvdepth.errors import InputError

__all__ = [
    "BYTES_PER_SAMPLE",
    "CONTROLLER_GAIN",
    "DAMPING",
    "DELAY",
    "DEPTH",
    "DEPTH_CHANGE",
    "EXACT_GAIN_MARGIN",
    "GAIN_MARGIN",
    "GIVEN_CONTROLLER_GAIN",
    "INTEGRATING_GAIN",
    "LOAD",
    "LOAD_RATE",
    "MAX_SAMPLES",
    "PHASE_MARGIN",
    "PITCH_LIMIT_DEG",
    "RATE_LIMIT",
    "SAMPLE_TIME",
    "SPEED",
    "SPREAD",
    "STERN_PLANE_LIMIT",
    "TIME_CONSTANT",
    "TIME_SPAN",
    "TOLERANCE",
    "Bounds",
    "check_integer",
    "check_samples",
    "file_kind",
    "finite",
    "kind_of",
    "non_negative",
    "positive",
    "shorten",
]


@dataclass(frozen=True)
class Bounds:
    """The allowed values of a quantity: ``low <= |x| <= high`` [``unit``].

    Parameters
    ----------
    low, high : float
        Smallest and largest allowed magnitude [unit].
    unit : str
        Unit of the bounds and of the values checked against them (``""``: none).
    fix : str
        How to give a valid value, the end of the error message.
    low_open, high_open : bool
        ``low`` / ``high`` itself is not allowed.
    zero : bool
        0 is also allowed (it means "none", e.g. no delay) although ``low > 0``.
    signed : bool
        Negative values are allowed, with the same bounds on their magnitude.

    Examples
    --------
    >>> TIME_CONSTANT.allowing_zero().describe()
    '0 or [1e-06, 10000] s'
    >>> DELAY.check("dead time d", 0.5)
    0.5
    >>> DELAY.check("dead time d", 1e308)
    Traceback (most recent call last):
    ...
    auvdepth.errors.InputError: dead time d must be <= 10000 s, got 1e+308 s (allowed: [0, ...
    """

    low: float
    high: float
    unit: str = ""
    fix: str = ""
    low_open: bool = False
    high_open: bool = False
    zero: bool = False
    signed: bool = False

    def contains(self, x: float) -> bool:
        """Whether the number ``x`` [unit] is allowed (NaN and infinities never are)."""
        if not math.isfinite(x):
            return False
        if x == 0.0 and self.zero:
            return True
        if x < 0.0 and not self.signed:
            return False
        m = abs(x)
        above = m > self.low if self.low_open else m >= self.low
        below = m < self.high if self.high_open else m <= self.high
        return above and below

    def describe(self) -> str:
        """The allowed values as text: ``'(0, 1e+06] s'``, ``'0 or 1e-09 <= |x| <= 1e+06'``."""
        lo, hi = _number(self.low), _number(self.high)
        unit = f" {self.unit}" if self.unit else ""
        if self.signed:
            if self.low == 0.0 and not self.low_open:
                return f"[-{hi}, {hi}]{unit}"
            lt = "<" if self.low_open else "<="
            ht = "<" if self.high_open else "<="
            text = f"{lo} {lt} |x| {ht} {hi}{unit}"
        else:
            text = (
                f"{'(' if self.low_open else '['}{lo}, {hi}{')' if self.high_open else ']'}{unit}"
            )
        if self.zero and self.low == 0.0 and self.low_open:
            return "[" + text[1:]  # 0 allowed: [0, high]
        return f"0 or {text}" if self.zero and self.low > 0.0 else text

    def check(self, name: str, value: object) -> float:
        """``value`` as a float if it is allowed, else raise :class:`InputError`.

        The message names the quantity, what it must be, the value (shortened), the
        allowed range and the fix.
        """
        x = _as_number(name, value, self)
        if not self.contains(x):
            unit = f" {self.unit}" if self.unit else ""
            fix = f"; {self.fix}" if self.fix else ""
            raise InputError(
                f"{name} must be {self.requirement(x)}, got {shorten(value)}{unit} "
                f"(allowed: {self.describe()}){fix}"
            )
        return x

    def requirement(self, x: float) -> str:
        """The side of the bounds a finite refused ``x`` misses: ``'> 0'``, ``'<= 60'``, ..."""
        unit = f" {self.unit}" if self.unit else ""
        lo, hi = _number(self.low) + unit, _number(self.high) + unit
        m = abs(x) if self.signed else x
        if m > self.high or (self.high_open and m == self.high):
            op = "<" if self.high_open else "<="
            return f"of magnitude {op} {hi}" if self.signed else f"{op} {hi}"
        op = ">" if self.low_open else ">="
        if self.signed:
            return f"0 or of magnitude {op} {lo}" if self.zero else f"of magnitude {op} {lo}"
        if x < 0.0 and (self.zero or (self.low == 0.0 and not self.low_open)):
            return f">= 0{unit}"
        if x <= 0.0:
            return f"> 0{unit}"
        return f"0 or {op} {lo}" if self.zero else f"{op} {lo}"

    def in_degrees(self) -> Bounds:
        """The same bounds for a value in degrees (these in radians)."""
        return self.scaled(math.degrees(1.0), self.unit.replace("rad", "deg"))

    def scaled(self, factor: float, unit: str) -> Bounds:
        """The same bounds for a value in another unit, ``factor`` of these per ``unit``.

        Examples
        --------
        >>> TOLERANCE.scaled(100.0, "%").describe()
        '(0, 100] %'
        """
        return Bounds(
            self.low * factor,
            self.high * factor,
            unit,
            self.fix,
            self.low_open,
            self.high_open,
            self.zero,
            self.signed,
        )

    def allowing_zero(self, fix: str | None = None) -> Bounds:
        """The same bounds with 0 (meaning none) also allowed."""
        return Bounds(
            self.low,
            self.high,
            self.unit,
            self.fix if fix is None else fix,
            self.low_open,
            self.high_open,
            True,
            self.signed,
        )


def _number(x: float) -> str:
    return f"{x:.6g}"


def _as_number(name: str, value: object, bounds: Bounds | None = None) -> float:
    allowed = f" in {bounds.describe()}" if bounds is not None else ""
    if isinstance(value, bool):
        raise InputError(f"{name} must be a number{allowed}, got {shorten(value)}")
    try:
        x = float(value)  # type: ignore[arg-type]
    except OverflowError:  # an integer beyond the float range
        x = math.inf if value > 0 else -math.inf  # type: ignore[operator]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number{allowed}, got {shorten(value)}") from None
    if not math.isfinite(x):
        fix = f"; {bounds.fix}" if bounds is not None and bounds.fix else ""
        raise InputError(f"{name} must be a finite number{allowed}, got {shorten(value)}{fix}")
    return x


#: Largest number of samples of one simulated run, t_end / dt (and of an input delay's
#: buffer, delay / dt) [-].
MAX_SAMPLES = 10_000_000
#: Memory one simulated run keeps per sample [B] (time, reference, depth, stern plane and a
#: vehicle's four states, with the work arrays: measured about 110 B for an IPDT plant
#: and 155 B for a vehicle), so :data:`MAX_SAMPLES` samples need about 1.6 GB.
BYTES_PER_SAMPLE = 160

#: Length of a simulated run ``t_end`` and of a fit window [s]: (0, 1e6] s (11.6 days).
TIME_SPAN = Bounds(
    0.0, 1e6, "s", "give a duration in seconds, at most 1e6 s (11.6 days)", low_open=True
)
#: Sample time ``dt`` [s]: [1e-6, 60] s.
SAMPLE_TIME = Bounds(1e-6, 60.0, "s", "give the sample time in seconds, 1 us to 60 s")
#: Dead time and input delay [s]: [0, 1e4] s (the frequency analysis treats a delay
#: below 1e-40 s as none: :data:`~auvdepth.analysis.frequency.FEATURE_LIMIT`).
DELAY = Bounds(
    0.0, 1e4, "s", "give a delay in seconds, at most 1e4 s (a negative delay is non-causal)"
)
#: A time constant (actuator lag, pre-filter, derivative filter, observer filter, SIMC
#: closed-loop time constant, anti-windup tracking time) [s]: [1e-6, 1e4] s; the
#: parameters where 0 means none use :meth:`Bounds.allowing_zero`.
TIME_CONSTANT = Bounds(1e-6, 1e4, "s", "give a time constant in seconds, 1 us to 1e4 s")
#: Integrating gain K of an IPDT model [m/(s rad)]: [1e-6, 1e6].
INTEGRATING_GAIN = Bounds(
    1e-6,
    1e6,
    "m/(s rad)",
    "give the depth rate per stern-plane angle, K > 0 (reverse the input's sign for K < 0)",
)
#: Controller gains kp [rad/m], ki [rad/(m s)], kd [rad s/m] of a frequency analysis
#: (:func:`~auvdepth.analysis.frequency.stability_margins`) and of a tuned design:
#: |x| <= 1e12 (a computed gain may be tiny; the simulators take any finite gain).
CONTROLLER_GAIN = Bounds(
    0.0, 1e12, "", "give a gain of magnitude at most 1e12 (0 for none)", signed=True
)
#: A controller gain given on the command line: 0 or 1e-30 <= |x| <= 1e12 (the lower
#: bound keeps the ratio of two gains, which places the controller's zeros, within the
#: band the frequency analysis resolves).
GIVEN_CONTROLLER_GAIN = Bounds(
    1e-30,
    1e12,
    "",
    "give a gain of magnitude 1e-30 to 1e12, or 0 for none",
    zero=True,
    signed=True,
)
#: Gain margin Am [-] of a design specification: [1e-3, 1e3] (the exact gain-margin design
#: also needs Am > 1).
GAIN_MARGIN = Bounds(1e-3, 1e3, "", "give the gain margin as a factor, e.g. 2 (6 dB)")
#: Gain margin Am [-] of the exact gain-margin design: (1, 1e3] (Am = 1 is marginal
#: stability).
EXACT_GAIN_MARGIN = Bounds(
    1.0, 1e3, "", "give Am > 1 (Am = 1 is marginal stability), e.g. 2 (6 dB)", low_open=True
)
#: Phase margin of a design specification [rad]: (0, pi), i.e. (0, 180) deg.
PHASE_MARGIN = Bounds(
    0.0,
    math.pi,
    "rad",
    "give the phase margin between 0 and 180 degrees, e.g. 60",
    low_open=True,
    high_open=True,
)
#: Damping ratio zeta [-] of the pitch poles of a cascade's pole-placement inner loop.
DAMPING = Bounds(0.05, 5.0, "", "give a damping ratio of 0.05 to 5")
#: Limit of a cascade's pitch command [deg], where it is given in degrees (CLI, URL).
PITCH_LIMIT_DEG = Bounds(0.1, 89.0, "deg", "give a pitch-command limit of 0.1 to 89 degrees")
#: Forward speed u0 [m/s]: [1e-3, 1e3], as a vehicle file's ``speed``.
SPEED = Bounds(
    1e-3,
    1e3,
    "m/s",
    "give the forward speed in m/s, 1e-3 to 1e3 (the model is linearised about forward motion)",
)
#: Stern-plane travel limit [rad]: [0.01, 90] deg, as a vehicle file's
#: ``stern_plane_limit_deg`` (below a hundredth of a degree no stern plane steers).
STERN_PLANE_LIMIT = Bounds(
    math.radians(0.01),
    math.radians(90.0),
    "rad",
    "give the travel limit as an angle of 0.01 to 90 degrees",
)
#: Stern-plane rate limit [rad/s]: [0.01, 1e5] deg/s.
RATE_LIMIT = Bounds(
    math.radians(0.01),
    math.radians(1e5),
    "rad/s",
    "give the rate limit as a number of degrees per second, 0.01 to 1e5",
)
#: A depth step or depth command [m]: |z| <= 1e4 m (the deepest ocean is 11 km).
DEPTH = Bounds(0.0, 1e4, "m", "give a depth in metres, at most 1e4 m", signed=True)
#: A depth change that is a dive from z = 0 [m]: (0, 1e4] m.
DEPTH_CHANGE = Bounds(
    0.0, 1e4, "m", "give a dive depth change in metres, > 0 and at most 1e4 m", low_open=True
)
#: Input-referred load, an equivalent stern-plane angle [rad]: |load| <= 90 deg.
LOAD = Bounds(
    0.0,
    math.radians(90.0),
    "rad",
    "give the load as an equivalent stern-plane angle of at most 90 degrees",
    signed=True,
)
#: Slope of a ramp load [rad/s]: |rate| <= 90 deg/s.
LOAD_RATE = Bounds(
    0.0,
    math.radians(90.0),
    "rad/s",
    "give the ramp rate as at most 90 degrees of stern plane per second",
    signed=True,
)
#: Relative spread of an uncertain parameter [-]: [0, 1) (a factor 1 + spread U, U in
#: [-1, 1), keeps its sign only below 1).
SPREAD = Bounds(
    0.0,
    1.0,
    "",
    "give a spread below 100 % (a factor 1 +- 100 % can flip a coefficient's sign)",
    high_open=True,
)
#: Verification tolerance, a fraction of the step [-]: (0, 1].
TOLERANCE = Bounds(
    0.0, 1.0, "", "give the tolerance as a fraction of the step, e.g. 0.02", low_open=True
)


def check_samples(name: str, span: float, dt: float) -> int:
    """The number of samples ``span / dt`` of a run or a delay buffer, at most 10^7.

    Parameters
    ----------
    name : str
        What is sampled, for the message (``"t_end / dt"``).
    span, dt : float
        Duration and sample time [s], already checked.

    Returns
    -------
    int
        ``floor(span / dt)`` (without rounding: the caller handles the grid).

    Raises
    ------
    InputError
        Beyond :data:`MAX_SAMPLES`, with the memory that many samples would need.

    Examples
    --------
    >>> check_samples("t_end / dt", 30.0, 0.01)
    3000
    """
    ratio = span / dt
    if not ratio <= MAX_SAMPLES * (1.0 + 1e-9):
        gib = min(ratio, 1e30) * BYTES_PER_SAMPLE / 2**30
        raise InputError(
            f"{name} = {shorten(ratio)} samples exceeds the {MAX_SAMPLES:.0e} a run may "
            f"have (it would need about {shorten(gib)} GiB; {MAX_SAMPLES:.0e} need "
            f"{MAX_SAMPLES * BYTES_PER_SAMPLE / 2**30:.2g} GiB); increase dt or shorten the run"
        )
    return math.floor(ratio + 1e-9)


def check_integer(name: str, value: object, low: int, high: int, fix: str = "") -> int:
    """``value`` as an int if it is an integer in [low, high], else raise :class:`InputError`.

    Examples
    --------
    >>> check_integer("samples", 10, 1, 100)
    10
    >>> check_integer("samples", 10**400, 1, 100)
    Traceback (most recent call last):
    ...
    auvdepth.errors.InputError: samples must be in [1, 100], got 1e+400
    """
    try:
        if isinstance(value, bool):
            raise TypeError
        n = operator.index(value)  # type: ignore[arg-type]  # int, numpy integers
    except TypeError:
        raise InputError(
            f"{name} must be an integer in [{low}, {high}], got {shorten(value)}"
        ) from None
    if not low <= n <= high:
        raise InputError(
            f"{name} must be in [{low}, {high}], got {shorten(n)}" + (f"; {fix}" if fix else "")
        )
    return n


def finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise :class:`InputError` if it is not finite."""
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        raise InputError(f"{name} must be finite, got {shorten(value)}") from None
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {shorten(value)}") from None
    if not math.isfinite(x):
        raise InputError(f"{name} must be finite, got {shorten(value)}")
    return x


def positive(name: str, value: float, hint: str = "") -> float:
    """Return ``value`` if finite and > 0, else raise :class:`InputError`."""
    x = finite(name, value)
    if x <= 0.0:
        raise InputError(
            f"{name} must be > 0, got {shorten(value)}" + (f"; {hint}" if hint else "")
        )
    return x


def non_negative(name: str, value: float, hint: str = "") -> float:
    """Return ``value`` if finite and >= 0, else raise :class:`InputError`."""
    x = finite(name, value)
    if x < 0.0:
        raise InputError(
            f"{name} must be >= 0, got {shorten(value)}" + (f"; {hint}" if hint else "")
        )
    return x


def kind_of(value: object) -> str:
    """What ``value`` is, in the words of TOML and JSON: ``"a string"``, ``"a table"``, ...."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, datetime.datetime):
        return "a date-time"
    if isinstance(value, datetime.date):
        return "a date"
    if isinstance(value, datetime.time):
        return "a time"
    return f"a {type(value).__name__}"


def shorten(value: object, width: int = 40) -> str:
    """``value`` for a one-line message: numbers with at most 6 digits, text cut at ``width``.

    Integers too large for a float are shown by their order of magnitude, strings as
    their ``repr`` (control characters escaped) cut after ``width`` characters, arrays
    and tables by their size, so that no message is longer than a line.

    Examples
    --------
    >>> shorten(10**400)
    '1e+400'
    >>> shorten(4.1100000001)
    '4.11'
    >>> shorten("a" * 100, width=5)
    "'aaaaa'... (100 characters)"
    >>> shorten([1, 2, 3])
    'an array of 3 items'
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        if abs(value) < 10**15:
            return str(value)
        try:
            return f"{float(value):.6g}"
        except OverflowError:
            return _big_integer(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, str):
        if len(value) <= width:
            return repr(value)
        return f"{value[:width]!r}... ({len(value)} characters)"
    if isinstance(value, (list, tuple)):
        return f"an array of {len(value)} item{'' if len(value) == 1 else 's'}"
    if isinstance(value, dict):
        keys = [shorten(str(k), 20) for k in list(value)[:4]]
        more = ", ..." if len(value) > 4 else ""
        return f"a table {{{', '.join(keys)}{more}}}" if keys else "an empty table"
    if isinstance(value, (datetime.date, datetime.time)):
        return f"{kind_of(value)} {value.isoformat()}"
    return kind_of(value)


def _big_integer(value: int) -> str:
    """An integer beyond the float range as ``"[-]d.ddddde+NNN"`` (no decimal conversion)."""
    magnitude = abs(value)
    exponent = int(math.log10(magnitude))  # exact to within one for any size
    lead = magnitude // 10 ** max(exponent - 5, 0)
    if lead >= 10**6:
        exponent += 1
    elif lead < 10**5:
        exponent -= 1
    lead = magnitude // 10 ** max(exponent - 5, 0)
    return f"{'-' if value < 0 else ''}{lead / 1e5:.6g}e+{exponent}"


def file_kind(mode: int) -> str:
    """What a file of ``st_mode`` ``mode`` is: ``"a directory"``, ``"a FIFO (named pipe)"``, ..."""
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"
