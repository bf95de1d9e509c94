"""Run independent tasks locally or on a dask.distributed scheduler, with progress.

The heavy studies (:mod:`auvdepth.studies.robustness`) split their work into pure, picklable
tasks whose results do not depend on where they run. :func:`execute` runs them in this
process or as tasks on a Dask scheduler (``'local'``: a LocalCluster on loopback;
otherwise a scheduler address), reporting each result as it arrives. Dask is the optional
extra ``auvdepth[distributed]``; without it ``dask=...`` is a clear error.
"""

from __future__ import annotations

import contextlib
import math
import re
import socket
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from auvdepth.errors import InputError

__all__ = [
    "DASK_TIMEOUT_MAX",
    "check_dask_address",
    "check_dask_timeout",
    "dask_client",
    "execute",
    "resolve_progress",
    "stderr_progress",
]

Progress = Callable[[int, int], None]
T = TypeVar("T")


def stderr_progress(label: str = "robustness") -> Progress:
    """A callable ``(done, total)`` that keeps one progress line on stderr."""
    t0 = time.perf_counter()

    def show(done: int, total: int) -> None:
        elapsed = time.perf_counter() - t0
        eta = elapsed * (total - done) / done if done else math.nan
        line = (
            f"\r{label}: {done}/{total} variants ({100.0 * done / total:3.0f} %), "
            f"{elapsed:.1f} s" + (f", about {eta:.0f} s left" if done < total and done else "")
        )
        sys.stderr.write(line + ("\n" if done >= total else ""))
        sys.stderr.flush()

    return show


def resolve_progress(progress: bool | Progress | None) -> Progress | None:
    """A callable as given; True: the stderr line; None: the line if stderr is a terminal."""
    if callable(progress):
        return progress
    if progress is None:
        progress = sys.stderr.isatty()
    return stderr_progress() if progress else None


DASK_TIMEOUT_MAX = 3600.0
"""The longest wait for a Dask scheduler and its workers [s]."""

_ADDRESS_FORMS = "tcp://HOST:PORT, HOST:PORT or 'local'"
_HOST = re.compile(r"[A-Za-z0-9_.-]+|\[[0-9A-Fa-f:.]+(%[A-Za-z0-9_.-]+)?\]")


def check_dask_address(address: object) -> str:
    """Check a Dask scheduler address before anything is computed; return it.

    Accepted: ``'local'`` (a LocalCluster on loopback), ``tcp://HOST:PORT`` and a bare
    ``HOST:PORT`` (TCP), with an IPv6 host in brackets (``tcp://[::1]:8786``) and a port
    1-65535. Other Dask transports (``tls://`` needs certificates, ``inproc://`` only works
    inside one process, ``ucx://``, ``ws://``) are refused.

    Raises
    ------
    InputError
        Any other value; the message lists the accepted forms.
    """
    if address != "local":
        _host_port(address)
    return str(address)


def check_dask_timeout(timeout: object) -> float:
    """Check the wait for a Dask scheduler [s]: a number in (0, DASK_TIMEOUT_MAX].

    Raises
    ------
    InputError
        Not a number, not positive, NaN, or more than an hour.
    """
    try:
        value = float(timeout)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        value = math.nan
    if not 0.0 < value <= DASK_TIMEOUT_MAX:
        shown = f"{value:g} s" if isinstance(timeout, (int, float)) else repr(timeout)
        raise InputError(
            f"--dask-timeout {shown} is out of range; give a number of seconds in "
            f"(0, {DASK_TIMEOUT_MAX:g}], e.g. 10"
        )
    return value


def _host_port(address: object) -> tuple[str, int]:
    """(host, port) of a TCP scheduler address.

    Raises
    ------
    InputError
        The address is not ``[tcp://]HOST:PORT``.
    """
    if not isinstance(address, str):
        raise InputError(f"--dask must be {_ADDRESS_FORMS}, got {address!r}")
    scheme, sep, rest = address.partition("://")
    if not sep:
        rest = address
    elif scheme.lower() != "tcp":
        why = {
            "tls": "tls:// needs certificates that this command cannot pass",
            "inproc": "inproc:// only reaches a scheduler inside this same process",
        }.get(scheme.lower(), f"the {scheme}:// transport is not supported")
        raise InputError(f"--dask {address!r}: {why}; give {_ADDRESS_FORMS}")
    host, _, port = rest.rpartition(":")
    if (
        not _HOST.fullmatch(host)
        or not re.fullmatch(r"[0-9]{1,5}", port)
        or not 0 < int(port) < 65536
    ):
        raise InputError(
            f"--dask {address!r} is not a scheduler address; give {_ADDRESS_FORMS} "
            "(a port 1-65535, an IPv6 host in brackets, e.g. tcp://127.0.0.1:8786)"
        )
    return host.strip("[]"), int(port)


def _check_reachable(address: str, timeout: float) -> None:
    """Fail fast, with a clear message, if a tcp:// scheduler address refuses connections."""
    try:
        with socket.create_connection(_host_port(address), timeout=timeout):
            pass
    except OSError as exc:
        raise InputError(
            f"cannot reach the Dask scheduler at {address}: {exc.strerror or exc}; check the "
            "address, or use --dask local"
        ) from None


def _probe_scheduler(address: str, timeout: float) -> None:
    """Ask the scheduler for its identity within ``timeout`` s (Client alone can wait
    forever on a peer that accepts TCP but never answers the Dask handshake)."""
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    from distributed.core import rpc

    async def identity() -> Any:
        r = rpc(address)
        try:
            return await r.identity()
        finally:
            await r.close_rpc()

    def run() -> Any:  # in a thread of its own: no clash with a running event loop
        return asyncio.run(asyncio.wait_for(identity(), timeout))

    with ThreadPoolExecutor(max_workers=1) as pool:
        try:
            info = pool.submit(run).result()
        except (TimeoutError, OSError) as exc:
            raise InputError(
                f"no Dask scheduler answered at {address} within {timeout:g} s"
                + (f": {exc}" if str(exc) else "")
                + "; check the address, or use --dask local"
            ) from None
        except Exception:  # e.g. an SSH banner read as a frame length of 2.8e18 bytes
            raise InputError(
                f"the server at {address} does not speak the Dask protocol (its answer is "
                "not a Dask message); give the address of a Dask scheduler (default port "
                "8786), or use --dask local"
            ) from None
    kind = info.get("type") if isinstance(info, dict) else None
    if kind != "Scheduler":
        raise InputError(
            f"the server at {address} is {f'a Dask {kind}, not' if kind else 'not'} a Dask "
            "scheduler; give the scheduler's address (default port 8786), or use --dask local"
        )


@contextlib.contextmanager
def dask_client(address: str, timeout: float) -> Iterator[Any]:
    """A connected dask.distributed Client (and its LocalCluster for 'local'), closed after.

    ``'local'`` starts a LocalCluster of 2 single-threaded worker processes on 127.0.0.1
    without dashboard. Any other address is checked first: a TCP connection (refused:
    at once), then the scheduler's identity within ``timeout`` s, then a Client, then at
    least one worker within ``timeout`` s; each failure is an :class:`InputError` saying
    what to do, never a hang.
    """
    check_dask_address(address)  # a malformed address is reported before anything else
    timeout = check_dask_timeout(timeout)
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError(
            "--dask needs the optional dependency dask.distributed: "
            "pip install 'auvdepth[distributed]'"
        ) from None
    with contextlib.ExitStack() as stack:
        if address == "local":
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=2,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                )
            )
            client = stack.enter_context(Client(cluster))
        else:
            _check_reachable(address, timeout)
            _probe_scheduler(address, timeout)
            try:
                with warnings.catch_warnings():
                    # distributed leaves a socket of a failed handshake to the garbage
                    # collector; collect it here so its ResourceWarning stays local
                    warnings.simplefilter("ignore", ResourceWarning)
                    try:
                        client = Client(address, timeout=timeout)
                    finally:
                        import gc

                        gc.collect()
            except (OSError, TimeoutError) as exc:
                raise InputError(
                    f"cannot connect to the Dask scheduler at {address} within {timeout:g} s: "
                    f"{exc}"
                ) from None
            stack.enter_context(client)
            try:
                client.wait_for_workers(1, timeout=timeout)
            except (TimeoutError, OSError):
                raise InputError(
                    f"the Dask scheduler at {address} has no workers (waited {timeout:g} s)"
                ) from None
        yield client


def execute(
    task: Callable[..., T],
    calls: Sequence[tuple[Any, ...]],
    on_result: Callable[[T], None],
    *,
    dask: str | None = None,
    timeout: float = 10.0,
) -> str:
    """Run ``task(*args)`` for each ``args`` in ``calls``; ``on_result`` gets each result.

    Parameters
    ----------
    task : callable
        A module-level (importable, picklable) function.
    calls : sequence of tuple
        Its argument tuples.
    on_result : callable
        Called in this process with each result, in call order locally and in completion
        order on Dask.
    dask : str, optional
        None: here, one after the other; 'local' or a scheduler address: Dask tasks.
    timeout : float
        Seconds to wait for a scheduler and its workers [s].

    Returns
    -------
    str
        Where the tasks ran (for reports).
    """
    if dask is None:
        for args in calls:
            on_result(task(*args))
        return "local"
    with dask_client(dask, timeout) as client:
        from distributed import as_completed

        futures = [client.submit(task, *args, pure=False) for args in calls]
        try:
            for fut in as_completed(futures):
                on_result(fut.result())
                fut.release()
        except BaseException:  # an error or an interrupt: drop the queued tasks
            client.cancel(futures)
            raise
        where = "local cluster" if dask == "local" else str(client.scheduler.address)
    return f"dask ({where})"
