"""Output folders (``--out`` of reproduce, verify, robustness): checked before the work,
written whole or not at all, safe under concurrent writers."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from auvdepth.errors import OutputError
from auvdepth.report.html import atomic_output_dir, check_output_dir


def leftovers(folder: Path, keep: str) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name != keep)


# --------------------------------------------------------------------------- the pre-check


def test_an_empty_name_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # '' must not mean the current folder
    with pytest.raises(OutputError, match="output folder name is empty"):
        check_output_dir("", force=True)


def test_a_file_device_or_fifo_is_refused_and_left_as_it_was(tmp_path):
    regular, fifo = tmp_path / "report", tmp_path / "pipe"
    regular.write_text("keep")
    os.mkfifo(fifo)
    for target, kind in [(regular, "a file"), (fifo, "a device, FIFO or socket")]:
        for force in (False, True):
            with pytest.raises(OutputError, match=f"is {kind}, not a folder"):
                check_output_dir(target, force)
    with pytest.raises(OutputError, match="device, FIFO or socket"):
        check_output_dir("/dev/null", force=True)
    assert regular.read_text() == "keep" and fifo.is_fifo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe", "report"]


def test_an_existing_folder_needs_force_and_never_the_current_one(tmp_path, monkeypatch):
    (tmp_path / "out").mkdir()
    with pytest.raises(OutputError, match="already exists; use --force"):
        check_output_dir(tmp_path / "out")
    assert check_output_dir(tmp_path / "out", force=True) == (tmp_path / "out").resolve()
    monkeypatch.chdir(tmp_path / "out")
    for target in (".", str(tmp_path)):  # --force would delete the folder we stand in
        with pytest.raises(OutputError, match="holds the current folder"):
            check_output_dir(target, force=True)


def test_a_folder_that_cannot_be_created_is_refused_before_anything_is_written(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="Not a directory"):
        check_output_dir(tmp_path / "file" / "out")
    with pytest.raises(OutputError, match="File name too long"):
        check_output_dir(tmp_path / ("x" * 300))
    if Path("/proc/self").exists():  # a kernel file system: no folder can be made there
        with pytest.raises(OutputError, match=r"cannot create --out '/proc/x'"):
            check_output_dir("/proc/x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # the probe is removed


def test_missing_parents_are_created_and_a_symlink_is_written_through(tmp_path):
    with atomic_output_dir(tmp_path / "a" / "b" / "out") as tmp:
        (tmp / "x.txt").write_text("1")
    assert (tmp_path / "a" / "b" / "out" / "x.txt").read_text() == "1"
    real = tmp_path / "real"
    real.mkdir()
    (real / "old.txt").write_text("old")
    (tmp_path / "link").symlink_to(real)
    with atomic_output_dir(tmp_path / "link", force=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert (tmp_path / "link").is_symlink()
    assert sorted(p.name for p in real.iterdir()) == ["new.txt"]
    assert leftovers(tmp_path, "") == ["a", "link", "real"]


# --------------------------------------------------------------------------- while writing


@pytest.mark.parametrize(
    ("code", "fix"),
    [
        (errno.ENOSPC, "free some space on its disk"),
        (errno.EROFS, "read-only"),
        (errno.EACCES, "choose a folder you may write to"),
    ],
)
def test_a_write_error_is_one_line_naming_the_file_and_the_old_folder_stays(tmp_path, code, fix):
    target = tmp_path / "out"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with pytest.raises(OutputError) as info, atomic_output_dir(target, force=True) as tmp:
        (tmp / "figures").mkdir()
        (tmp / "figures" / "a.png").write_bytes(b"half")
        raise OSError(code, os.strerror(code), str(tmp / "figures" / "a.png"))
    message = str(info.value)
    assert "\n" not in message and fix in message and os.strerror(code) in message
    assert repr(str(target / "figures" / "a.png")) in message  # the final name, not the tmp
    assert leftovers(tmp_path, "out") == []
    assert sorted(p.name for p in target.iterdir()) == ["old.txt"]


def test_a_full_disk_without_a_file_name_names_the_folder(tmp_path):
    with pytest.raises(OutputError, match=r"'.*out': No space left on device; nothing was"):
        with atomic_output_dir(tmp_path / "out"):
            raise OSError(errno.ENOSPC, "No space left on device")
    assert leftovers(tmp_path, "") == []


def test_an_unrelated_error_or_an_interrupt_passes_through_and_nothing_is_left(tmp_path):
    for exc in (KeyboardInterrupt(), ZeroDivisionError(), OSError(errno.EBADF, "bad fd")):
        with pytest.raises(type(exc)), atomic_output_dir(tmp_path / "out") as tmp:
            (tmp / "x").write_text("half")
            raise exc
    assert leftovers(tmp_path, "") == []


def test_a_folder_made_by_someone_else_meanwhile_is_not_replaced_without_force(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(OutputError, match="created by someone else"):
        with atomic_output_dir(target) as tmp:
            (tmp / "mine").write_text("")
            target.mkdir()
            (target / "theirs").write_text("")
    assert [p.name for p in target.iterdir()] == ["theirs"] and leftovers(tmp_path, "out") == []


# --------------------------------------------------------------------------- concurrent writers

WRITER = textwrap.dedent(
    """
    import sys
    from auvdepth.report.html import atomic_output_dir

    target, writer, iterations = sys.argv[1], sys.argv[2], int(sys.argv[3])
    for i in range(iterations):
        with atomic_output_dir(target, force=True) as tmp:
            (tmp / "sub").mkdir()
            for name in ("a.txt", "b.txt", "sub/c.txt"):
                (tmp / name).write_text(f"{writer}:{i}")
    """
)


def test_concurrent_writers_last_one_wins_whole_and_nothing_is_left(tmp_path):
    # 4 processes x 30 replacements of one folder (the previous swap crashed in its
    # restore path and left .old-PID / .tmp-* folders behind)
    writers, iterations = 4, 30
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", WRITER, str(tmp_path / "out"), str(w), str(iterations)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for w in range(writers)
    ]
    errors = []
    for p in procs:
        _, err = p.communicate(timeout=60)
        if p.returncode != 0:
            errors.append(err)
    assert errors == []
    out = tmp_path / "out"
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    assert files == ["a.txt", "b.txt", "sub", "sub/c.txt"]
    contents = {(out / f).read_text() for f in ("a.txt", "b.txt", "sub/c.txt")}
    assert len(contents) == 1  # one writer's whole folder
    # the last swap of all is some writer's last iteration
    assert contents.pop().endswith(f":{iterations - 1}")
    assert leftovers(tmp_path, "out") == []
