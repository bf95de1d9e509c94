"""Vehicle files: presets, provenance, validation of user files."""

from __future__ import annotations

import math
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from auvdepth.cli import main
from auvdepth.errors import VehicleFileError
from auvdepth.models.vehicle import (
    MAX_FILE_BYTES,
    REQUIRED_COEFFICIENTS,
    list_presets,
    load_vehicle,
    parse_vehicle,
)

PRESET = Path(__file__).parents[1] / "src/auvdepth/models/presets/kadam-tiwari.toml"
FIXTURES = Path(__file__).parent / "fixtures" / "vehicles"

# Kadam & Tiwari, Table I, as printed.
TABLE_I = {
    "I_y": 0.001925,
    "m": 0.036391,
    "M_qdot": -0.001573,
    "M_wdot": -0.000146,
    "M_q": -0.01131,
    "M_w": 0.011175,
    "M_delta_s": -0.012797,
    "Z_qdot": -0.000130,
    "Z_wdot": -0.031545,
    "Z_q": -0.017455,
    "Z_w": -0.043938,
    "Z_delta_s": 0.027695,
}


def test_presets_listed():
    assert "kadam-tiwari" in list_presets()


def test_table_i_exactly_as_printed(paper_vehicle):
    for key, printed in TABLE_I.items():
        assert paper_vehicle.coefficients[key].value == printed, key  # exact: same literal
        assert paper_vehicle.printed["table_I"][key] == printed, key
    assert paper_vehicle.printed["table_I"]["M_theta"] == "0.156276/u0^2"
    # stored with the restoring sign (MSS DSRV.m), scaled by 1/U^2
    mth = paper_vehicle.coefficients["M_theta"]
    assert mth.value == -0.156276 and mth.speed_scaling == "inverse_square"
    assert paper_vehicle.value("M_theta") == pytest.approx(-0.156276 / 4.11**2, rel=1e-15)


def test_provenance_recorded(paper_vehicle):
    prov = paper_vehicle.provenance
    for key in ("citation", "table", "origin", "normalisation", "sign_convention"):
        assert prov.get(key), key
    assert "DSRV" in prov["origin"] and "Healey" in prov["origin"] and "DSRV.m" in prov["origin"]
    assert paper_vehicle.speed == 4.11 and paper_vehicle.length == 5.0
    assert paper_vehicle.stern_plane_limit == pytest.approx(math.radians(30))
    for key, c in paper_vehicle.coefficients.items():
        assert c.source, key
        assert c.unit, key


def test_user_file_same_format(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(PRESET.read_text().replace('name = "kadam-tiwari"', 'name = "mine"'))
    v = load_vehicle(str(f))
    assert v.name == "mine" and v.source_file == str(f)


def _without(text: str, key: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.startswith(f"{key} "))


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda t: t.replace("[coefficients]", "[coefficients\n"), "line"),
        (lambda t: _without(t, "M_q"), "missing coefficient(s) M_q"),
        (lambda t: t.replace("value = 0.036391", "value = -0.036391"), "mass m must be > 0"),
        (lambda t: t.replace("value = 0.001925", "value = 0.0"), "pitch inertia I_y must be > 0"),
        (lambda t: t.replace("value = 0.011175", "value = nan"), "must be finite"),
        (lambda t: t.replace("value = 0.011175", 'value = "x"'), "must be a number"),
        (lambda t: t.replace("speed = 4.11 ", "speed = -1.0 "), "speed must be > 0"),
        (lambda t: t.replace("M_w       =", "M_bogus   ="), "unknown coefficient 'M_bogus'"),
        (
            lambda t: t.replace("value = -0.031545", "value = 1.0"),
            "non-positive diagonal",
        ),
    ],
)
def test_bad_files(tmp_path, mutate, message):
    text = mutate(PRESET.read_text())
    with pytest.raises(VehicleFileError, match=None) as info:
        parse_vehicle(text, source="bad.toml")
    assert message in str(info.value)
    assert "bad.toml" in str(info.value)
    assert "\n" not in str(info.value)


def test_servo_limit_on_key():
    """``[vehicle] actuator_limit_on``: absent keeps the 'command' model (user files written
    before the key stay valid and simulate as before), 'state' is read, anything else is one
    line naming the key and the choices."""
    text = PRESET.read_text()
    bare = _without(text, "actuator_limit_on")
    assert "actuator_limit_on" not in bare.split("[provenance]")[0]
    v = parse_vehicle(bare)
    assert v.actuator_limit_on == "command" and v.servo.limit_on == "command"
    assert v.servo.travel_limit == v.stern_plane_limit
    assert v.servo.time_constant == v.actuator_time_constant and v.servo.rate_limit is None
    state = parse_vehicle(
        bare.replace(
            "default_convention =", 'actuator_limit_on = "state"\ndefault_convention =', 1
        )
    )
    assert state.servo.limit_on == "state"
    assert state.to_dict()["servo"] == state.servo.to_dict()
    for value, shown in (('"clip"', "'clip'"), ("1", "1"), ('"State"', "'State'")):
        bad = bare.replace(
            "default_convention =", f"actuator_limit_on = {value}\ndefault_convention =", 1
        )
        with pytest.raises(VehicleFileError) as info:
            parse_vehicle(bad, source="bad.toml")
        message = str(info.value)
        assert message.startswith("bad.toml: vehicle.actuator_limit_on: ") and "\n" not in message
        assert f"must be one of command, state, got {shown}" in message
    misspelt = bare.replace("default_convention =", 'limit_on = "state"\ndefault_convention =', 1)
    with pytest.raises(VehicleFileError, match="did you mean 'actuator_limit_on'"):
        parse_vehicle(misspelt)


def test_toml_error_names_line(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text(PRESET.read_text().replace("length = 5.0", "length = = 5.0"))
    with pytest.raises(VehicleFileError) as info:
        load_vehicle(str(f))
    assert "broken.toml" in str(info.value) and "line" in str(info.value)


def test_singular_mass_matrix():
    text = PRESET.read_text()
    # m11*m22 = m12*m21 with m12 = -Z_qdot, m21 = -M_wdot
    m11 = 0.036391 + 0.031545
    m22 = 0.001925 + 0.001573
    zqdot = -math.sqrt(m11 * m22)
    text = text.replace("value = -0.000130", f"value = {zqdot!r}").replace(
        "value = -0.000146", f"value = {zqdot!r}"
    )
    with pytest.raises(VehicleFileError, match="singular"):
        parse_vehicle(text)


def test_unknown_preset_lists_names():
    with pytest.raises(VehicleFileError) as info:
        load_vehicle("no-such-vehicle")
    assert "kadam-tiwari" in str(info.value)


def test_missing_file():
    with pytest.raises(VehicleFileError, match="does not exist"):
        load_vehicle("/nonexistent/vehicle.toml")


def test_required_coefficients_complete(paper_vehicle):
    assert set(REQUIRED_COEFFICIENTS) <= set(paper_vehicle.coefficients)


# ------------------------------------------------------------- malformed vehicle files
# Each file in tests/fixtures/vehicles/ is valid.toml with one change, described in its
# first line; the expected message parts name the key and the problem.
MALFORMED: dict[str, tuple[str, ...]] = {
    "huge_integer_coefficient.toml": (
        "coefficients.Z_w.value = 1e+400",
        "between -1e+12 and 1e+12",
    ),
    "integer_too_many_digits.toml": ("malformed TOML", "more digits than Python converts"),
    "coefficient_too_large.toml": ("coefficients.M_q = -1e+13", "between -1e+12 and 1e+12"),
    "coefficient_not_finite.toml": ("coefficients.M_w.value = nan", "must be finite"),
    "mass_too_small.toml": ("coefficients.m.value = 1e-300", "mass m must be in [1e-12, 1e+12]"),
    "speed_too_large.toml": ("vehicle.speed = 1e+200", "speed must be in [0.001, 1000] m/s"),
    "speed_too_small.toml": ("vehicle.speed = 1e-300", "speed must be in [0.001, 1000] m/s"),
    "length_out_of_range.toml": ("vehicle.length = 1e+06", "length must be in [0.01, 10000] m"),
    "stern_plane_limit_out_of_range.toml": (
        "vehicle.stern_plane_limit_deg = 120",
        "must be in (0, 90] deg",
    ),
    "actuator_time_constant_negative.toml": (
        "vehicle.actuator_time_constant = -0.5",
        "must be >= 0 s, in [0, 10000] s",
    ),
    "string_instead_of_number.toml": ("vehicle.length = '5.0'", "must be a number, got a string"),
    "boolean_instead_of_number.toml": ("vehicle.speed = true", "must be a number, got a boolean"),
    "date_instead_of_number.toml": ("vehicle.length = a date", "must be a number, got a date"),
    "table_instead_of_number.toml": ("vehicle.speed = a table", "must be a number, got a table"),
    "value_instead_of_table.toml": ("provenance = ", "[provenance] must be a table"),
    "name_not_a_string.toml": ("vehicle.name = 42", "must be a string, got an integer"),
    "name_two_lines.toml": ("vehicle.name = 'fixture\\nsecond line'", "one line"),
    "normalisation_unknown.toml": ("vehicle.normalisation", "must be one of prime, si"),
    "speed_scaling_not_a_string.toml": (
        "coefficients.M_theta.speed_scaling",
        "speed_scaling must be one of",
    ),
    "missing_coefficient.toml": ("coefficients", "missing coefficient(s) M_q"),
    "unknown_table.toml": ("unknown table 'vehicles'", "did you mean 'vehicle'?"),
    "unknown_vehicle_key.toml": (
        "vehicle.stern_plane_limit",
        "unknown key 'stern_plane_limit' in [vehicle]",
        "did you mean 'stern_plane_limit_deg'?",
    ),
    "unknown_coefficient.toml": ("coefficients.Z_ww", "move it to the [nonlinear] table"),
    "unknown_coefficient_key.toml": ("coefficients.m.units", "did you mean 'unit'?"),
    "printed_string_in_matrix.toml": (
        "printed.eq14_A[0][2] = '0.0855'",
        "must be a number, got a string",
    ),
    "printed_matrix_3x3.toml": ("printed.eq14_A", "must be a 4x4 matrix", "got an array of 3"),
    "printed_vector_missing.toml": ("printed.eq14_B", "has eq14_A but not eq14_B"),
    "printed_table_nested.toml": ("printed.table_I.m = a table", "must be a number"),
    "deeply_nested_array.toml": ("malformed TOML", "nested too deeply"),
    "provenance_note_not_a_string.toml": ("provenance.notes[1] = 2", "must be a string"),
    "nonlinear_rho_too_large.toml": ("nonlinear.rho = 1e+20", "(0, 1e+12] kg/m^3"),
    "nonlinear_crossflow_not_a_table.toml": (
        "nonlinear.crossflow_drag = 0.6",
        "must be a table",
    ),
    "toml_syntax_error.toml": ("malformed TOML", "line 5"),
    "not_utf8.toml": ("not UTF-8", "byte 0xe9 at line 4"),
    "empty.toml": ("missing table [vehicle]",),
}


def test_every_fixture_is_listed_and_says_what_is_wrong():
    names = {p.name for p in FIXTURES.glob("*.toml")}
    assert names == {*MALFORMED, "valid.toml"}
    assert len(MALFORMED) >= 15
    for name in names:
        first = (FIXTURES / name).read_bytes().split(b"\n", 1)[0].decode("ascii")
        assert first.startswith("# Wrong: " if name != "valid.toml" else "# Valid: "), name


def test_the_fixtures_base_file_is_valid():
    v = load_vehicle(FIXTURES / "valid.toml")
    assert v.name == "fixture" and v.speed == 4.11 and v.printed["eq14_A"][3][2] == -4.11


def _check_message(text: str, path: Path, expected: tuple[str, ...]) -> None:
    assert str(path) in text
    for part in expected:
        assert part in text, (part, text)
    assert "\n" not in text
    assert re.search(r"\d{20}", text) is None  # no number printed in full (1e400 has 401)
    assert len(text) < 400 + len(str(path))


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_file_is_one_clear_error(name):
    path = FIXTURES / name
    with pytest.raises(VehicleFileError) as info:
        load_vehicle(path)
    _check_message(str(info.value), path, MALFORMED[name])


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_file_through_the_cli(name, capsys):
    path = FIXTURES / name
    assert main(["model", "--vehicle", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.endswith("\n") and captured.err.count("\n") == 1, captured.err
    assert "Traceback" not in captured.err
    assert captured.err.startswith("auvdepth model: error: ")
    _check_message(captured.err.rstrip("\n"), path, MALFORMED[name])


# ------------------------------------------------------------ files that are not files
def _special_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    return {
        "fifo": (fifo, "is a FIFO (named pipe), not a regular file"),
        "folder": (folder, "is a directory, not a regular file"),
        "device": (Path("/dev/zero"), "is a character device, not a regular file"),
    }


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX FIFOs and /dev/zero")
@pytest.mark.parametrize("kind", ["fifo", "folder", "device"])
def test_not_a_regular_file_is_refused_before_reading(tmp_path, capsys, kind):
    """A FIFO without a writer would block the open; /dev/zero would be read forever."""
    path, message = _special_files(tmp_path)[kind]
    with pytest.raises(VehicleFileError, match=re.escape(message)) as info:
        load_vehicle(str(path))
    assert str(path) in str(info.value) and "give the path of a vehicle TOML file" in str(
        info.value
    )
    assert main(["model", "--vehicle", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


@pytest.mark.skipif(not hasattr(socket, "AF_UNIX"), reason="needs Unix sockets")
def test_socket_is_refused(tmp_path):
    path = tmp_path / "s.toml"
    if len(str(path)) > 100:  # the limit of a socket address
        pytest.skip("temporary folder path too long for a socket")
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(path))
        with pytest.raises(VehicleFileError, match="is a socket, not a regular file"):
            load_vehicle(str(path))


def test_file_above_one_mebibyte_is_refused(tmp_path):
    big = tmp_path / "big.toml"
    text = PRESET.read_text(encoding="utf-8")
    padding = "# padding\n" * ((MAX_FILE_BYTES - len(text.encode())) // 10)
    big.write_text(text + padding, encoding="utf-8")
    assert big.stat().st_size <= MAX_FILE_BYTES  # just under the limit: read
    assert load_vehicle(big).name == "kadam-tiwari"
    with big.open("a", encoding="utf-8") as f:
        f.write("#" * (MAX_FILE_BYTES + 1 - big.stat().st_size) + "\n")
    assert big.stat().st_size == MAX_FILE_BYTES + 2
    with pytest.raises(VehicleFileError, match=r"has more than 1048576 bytes \(1 MiB\)"):
        load_vehicle(big)


def test_size_limit_enforced_while_reading(tmp_path, monkeypatch):
    """A file that stat reports small (like /proc files, or one growing) is read no further."""
    big = tmp_path / "growing.toml"
    big.write_bytes(b"#" * (MAX_FILE_BYTES + 10))
    real_stat, real_fstat = os.stat, os.fstat

    def small(result: os.stat_result) -> os.stat_result:
        fields = list(result[:10])
        fields[6] = 100  # st_size
        return os.stat_result(fields)

    monkeypatch.setattr(os, "stat", lambda p, *a, **k: small(real_stat(p, *a, **k)))
    monkeypatch.setattr(os, "fstat", lambda fd: small(real_fstat(fd)))
    with pytest.raises(VehicleFileError, match="has more than 1048576 bytes"):
        load_vehicle(big)


def test_text_longer_than_the_limit_is_refused_by_parse_vehicle():
    with pytest.raises(VehicleFileError, match="more than the limit of a vehicle file"):
        parse_vehicle("#" * (MAX_FILE_BYTES + 1), source="big")


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + PRESET.read_bytes())
    assert load_vehicle(f).name == "kadam-tiwari"


def test_empty_vehicle_name_is_refused():
    with pytest.raises(VehicleFileError, match="the vehicle name is empty"):
        load_vehicle("")


def test_path_with_a_line_break_stays_on_one_line(tmp_path):
    f = tmp_path / "two\nlines.toml"
    f.write_text(PRESET.read_text().replace("speed = 4.11 ", "speed = 1e200 "))
    with pytest.raises(VehicleFileError) as info:
        load_vehicle(f)
    assert "\n" not in str(info.value) and "two\\nlines.toml" in str(info.value)
    f.write_text(PRESET.read_text())
    assert load_vehicle(f).source_file == str(f)


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_dev_zero_through_a_real_process_returns_at_once():
    """``--vehicle /dev/zero`` read until the process was killed; now it is refused by stat.

    The child runs with a 2 GiB address-space limit, so that a regression fails with a
    MemoryError instead of exhausting the machine, and with a timeout against a hang.
    """
    pytest.importorskip("resource")
    child = (
        "import resource, sys\n"
        "resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"
        "from auvdepth.cli import main\n"
        "sys.exit(main(['model', '--vehicle', '/dev/zero']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", child],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"},
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    assert proc.stderr == (
        "auvdepth model: error: vehicle file '/dev/zero' is a character device, not a "
        "regular file; give the path of a vehicle TOML file (a regular file) or a preset "
        f"name ({', '.join(list_presets())})\n"
    )
