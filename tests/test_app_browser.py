"""The tuner in a real browser: headless Debian Chromium driven by Playwright.

``auvdepth app`` runs in a subprocess on a free loopback port; the page is loaded, the
gain-margin slider moved with the keyboard, and the margins shown must become the ones
``auvdepth tune`` prints for the new Am. Then REMUS 100 is chosen in the vehicle menu: the
page takes the cascade, says why, and shows the margins at each break point that ``auvdepth
tune --vehicle remus-100`` prints; the single loop is refused in one line, and the other
inner-loop rule shows its own margins. No request may leave the machine (everything is
served from the installed packages), the browser console shows no error, and the URL holds
the design (a new page on it shows the same). Skipped, with the reason, only where no
Chromium can be had. Every wait is bounded.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest

pytest.importorskip("dash", reason="needs the optional extra auvdepth[app]")
playwright = pytest.importorskip("playwright.sync_api", reason="needs playwright (test extra)")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        CHROMIUM is None,
        reason="no Chromium on this machine (Debian: apt-get install chromium; .ci/run does)",
    ),
]

#: Bounds of the waits [s]: the server's start (a fresh numba cache compiles the loop) and
#: each step in the page.
START_TIMEOUT = 180.0
PAGE_TIMEOUT_MS = 30_000
MARGIN_IDS = ("gain-margin", "phase-margin", "delay-margin", "ms", "stable")
MARGIN_LABELS = (
    "gain margin [-]",
    "phase margin [deg]",
    "delay margin [s]",
    "max sensitivity Ms [-]",
    "stable",
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def server():
    """``auvdepth app`` in a subprocess; yields the page's address. At the end it is stopped
    with SIGTERM and must have written nothing to stderr but its one line."""
    port = _free_port()
    with subprocess.Popen(
        [sys.executable, "-m", "auvdepth", "app", "--port", str(port), "--no-browser"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ.copy(),
    ) as proc:
        try:
            deadline = time.monotonic() + START_TIMEOUT
            while time.monotonic() < deadline:
                try:
                    with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                        break
                except OSError:
                    if proc.poll() is not None:
                        pytest.fail(f"auvdepth app exited {proc.returncode}: {proc.stderr.read()}")
                    time.sleep(0.25)
            else:
                pytest.fail(f"auvdepth app did not listen within {START_TIMEOUT:.0f} s")
            line = proc.stdout.readline()  # written once it listens: there by now
            assert f"http://127.0.0.1:{port}/" in line, line
            yield f"http://127.0.0.1:{port}/"
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                _, err = proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143 and err == "auvdepth app: terminated (SIGTERM)\n", err


def _margins(page) -> dict[str, dict[str, str]]:
    return {
        where: {
            label: page.inner_text(f"#margin-{where}-{ident}")
            for ident, label in zip(MARGIN_IDS, MARGIN_LABELS, strict=True)
        }
        for where in ("ipdt", "full")
    }


def _printed(cli, *args: str) -> dict[str, dict[str, str]]:
    """The rows of ``auvdepth tune ARGS`` that the page shows."""
    rows = cli.tune_margins("--vehicle", "kadam-tiwari", "--rule", "gain-margin", *args)
    return {where: {k: rows[where][k] for k in MARGIN_LABELS} for where in rows}


@contextlib.contextmanager
def _browser() -> Iterator[Callable[[], Any]]:
    """Chromium, closed on exit: yields a function that opens a 1500x1800 page recording
    the requests that leave the machine and the console errors; on exit there may be
    none of either."""
    outside: list[str] = []
    errors: list[str] = []
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, timeout=PAGE_TIMEOUT_MS)

        def new_page() -> Any:
            page = browser.new_page(viewport={"width": 1500, "height": 1800})
            page.set_default_timeout(PAGE_TIMEOUT_MS)
            page.on(
                "request",
                lambda r: (
                    outside.append(r.url)
                    if urlsplit(r.url).hostname not in ("127.0.0.1", "localhost", "::1")
                    and not r.url.startswith(("data:", "blob:"))
                    else None
                ),
            )
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            return page

        try:
            yield new_page
        finally:
            browser.close()
    assert outside == [], "requests left the machine"
    assert errors == [], "browser console errors"


def test_moving_the_gain_margin_slider_shows_what_auvdepth_tune_prints(server, cli, tmp_path):
    before = _printed(cli)  # Am = 2, the default
    after = _printed(cli, "--gain-margin", "2.5")
    assert before["ipdt"]["gain margin [-]"] == "2" and after != before
    with _browser() as new_page:
        page = new_page()
        page.goto(server + "?vehicle=kadam-tiwari&am=2")
        page.wait_for_function(
            "document.querySelector('#margin-ipdt-gain-margin')?.innerText === '2'"
        )
        shown = _margins(page)
        assert shown == before

        # ten steps of 0.05 to the right: Am = 2.5
        page.focus("#gain-margin [role=slider]")
        for _ in range(10):
            page.keyboard.press("ArrowRight")
        page.wait_for_function(
            "document.querySelector('#margin-ipdt-gain-margin')?.innerText === '2.5'"
        )
        page.wait_for_function(
            "(want) => document.querySelector('#margin-ipdt-phase-margin')?.innerText === want",
            arg=after["ipdt"]["phase margin [deg]"],
        )
        assert _margins(page) == after
        assert "am=2.5" in page.url
        assert "--gain-margin 2.5" in page.inner_text("#commands-text")
        page.wait_for_timeout(500)  # let the figures draw
        shot = tmp_path / "auvdepth-app.png"
        page.screenshot(path=str(shot), full_page=True)
        assert shot.stat().st_size > 50_000

        # the URL is the design: a new page on it shows the same margins
        shared = new_page()
        shared.goto(page.url)
        shared.wait_for_function(
            "document.querySelector('#margin-ipdt-gain-margin')?.innerText === '2.5'"
        )
        assert _margins(shared) == after
        assert shared.get_attribute("#gain-margin [role=slider]", "aria-valuenow") == "2.5"
    print(f"screenshot: {Path(shot)}")


BREAK_POINTS = {
    "stern": "stern plane (both loops closed)",
    "inner": "inner loop alone",
    "pitch": "pitch command (inner closed)",
}


def _cascade_margins(page) -> dict[str, list[str]]:
    return {
        row: [page.inner_text(f"#margin-{where}-{ident}") for ident in MARGIN_IDS]
        for where, row in BREAK_POINTS.items()
    }


def _wait_for_text(page, selector: str, want: str) -> None:
    page.wait_for_function(
        "([s, want]) => document.querySelector(s)?.innerText === want", arg=[selector, want]
    )


def test_remus_100_takes_the_cascade_and_shows_the_margins_auvdepth_tune_prints(server, cli):
    printed = cli.cascade_margins("--vehicle", "remus-100")  # the CLI's --structure auto
    pole = cli.cascade_margins("--vehicle", "remus-100", "--inner-rule", "pole-placement")
    assert printed != pole
    with _browser() as new_page:
        page = new_page()
        page.goto(server + "?vehicle=kadam-tiwari")
        page.wait_for_selector("#margin-ipdt-gain-margin")

        # REMUS 100 from the vehicle menu: the cascade, and the note why
        page.click("#vehicle")
        page.get_by_role("option", name="remus-100", exact=True).click()
        _wait_for_text(page, "#margin-stern-gain-margin", printed[BREAK_POINTS["stern"]][0])
        assert _cascade_margins(page) == printed
        assert "structure=cascade" in page.url
        note = page.inner_text("#structure-note")
        assert "open-loop unstable" in note and "no depth-only PD" in note
        assert "--structure cascade" in page.inner_text("#commands-text")

        # the single loop: one line saying why not
        page.click("#structure >> text=single depth loop")
        page.wait_for_function(
            "document.querySelector('#error')?.innerText.includes('choose the cascade')"
        )
        assert "no depth-only PD on the stern plane stabilises" in page.inner_text("#error")
        assert page.inner_text("#status").startswith("not computed")

        # back to the cascade, then the other inner-loop rule
        page.click("#structure >> text=cascade")
        _wait_for_text(page, "#error", "")
        page.click("#inner-rule >> text=pole-placement")
        _wait_for_text(page, "#margin-stern-gain-margin", pole[BREAK_POINTS["stern"]][0])
        assert _cascade_margins(page) == pole
        assert "inner_rule=pole-placement" in page.url
