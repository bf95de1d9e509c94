"""Small argument checks shared by the modules (internal)."""

from __future__ import annotations

import datetime
import math
import stat

from auvdepth.errors import InputError


def finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise :class:`InputError` if it is not finite."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name} must be finite, got {value!r}")
    return x


def positive(name: str, value: float, hint: str = "") -> float:
    """Return ``value`` if finite and > 0, else raise :class:`InputError`."""
    x = finite(name, value)
    if x <= 0.0:
        raise InputError(f"{name} must be > 0, got {value!r}" + (f"; {hint}" if hint else ""))
    return x


def non_negative(name: str, value: float, hint: str = "") -> float:
    """Return ``value`` if finite and >= 0, else raise :class:`InputError`."""
    x = finite(name, value)
    if x < 0.0:
        raise InputError(f"{name} must be >= 0, got {value!r}" + (f"; {hint}" if hint else ""))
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
