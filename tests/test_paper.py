"""Printed vs computed: the errata table (Kadam & Tiwari, Table I, eqs. 14-18)."""

from __future__ import annotations

import pytest

from auvdepth.models.paper import (
    PRINTED_EQ15_DEN,
    PRINTED_EQ15_NUM,
    PRINTED_EQ17_NUM,
    PRINTED_K,
    model_errata,
)


@pytest.fixture(scope="module")
def errata(paper_vehicle):
    return {e.quantity: e for e in model_errata(paper_vehicle)}


def test_printed_values_are_as_printed():
    # eq. (15) and (17) exactly as printed in the paper
    assert PRINTED_EQ15_NUM == (1.4147, 25.4301, 22.5863)
    assert PRINTED_EQ15_DEN == (1.0, 3.7838, 54.634, 28.8957, 0.0)
    assert PRINTED_EQ17_NUM == (0.9623, 17.299, 15.3648)
    assert PRINTED_K == 1.47


@pytest.mark.parametrize(
    ("quantity", "computed", "tol"),
    [
        # recomputed from the printed eq. (14); tolerance half a unit of 4 decimals
        ("eq. (15) numerator, s^2", 0.4147, 5e-5),
        ("eq. (15) numerator, s^1", 25.4191, 5e-5),
        ("eq. (15) denominator, s^2", 54.6243, 5e-5),
        ("eqs. (16)-(18), K", 0.7816, 5e-5),
        ("eq. (18), d [s]", 0.7650, 5e-5),
    ],
)
def test_errata_named_in_issue(errata, quantity, computed, tol):
    row = errata[quantity]
    assert row.status == "erratum"
    assert row.computed == pytest.approx(computed, abs=tol)
    assert row.explanation


@pytest.mark.parametrize(
    "quantity",
    ["eq. (15) numerator, s^0", "eq. (15) denominator, s^3", "eq. (15) denominator, s^1"],
)
def test_eq15_agreeing_coefficients(errata, quantity):
    assert errata[quantity].status == "agrees"


def test_eq17_g0_is_not_one(errata):
    row = errata["eq. (17), G(0)"]
    assert row.printed == pytest.approx(15.3648 / 28.8957, abs=5e-5)  # 0.5317
    assert row.status == "erratum"


def test_eq17_is_eq15_over_147(errata):
    for k in ("s^2", "s^1", "s^0"):
        row = errata[f"eq. (17) numerator {k} x 1.47 (consistency with eq. (15) as printed)"]
        assert row.status == "agrees", k


def test_eq14_reproduced(errata):
    rows = [e for q, e in errata.items() if q.startswith("eq. (14)")]
    assert len(rows) == 10
    assert {e.status for e in rows} == {"agrees", "close"}
    assert errata["eq. (14) A[0,1]"].status == "close"


def test_m_theta_sign_flagged(errata):
    row = errata["Table I, M_theta"]
    assert row.status == "erratum" and "restoring" in row.explanation
    assert row.computed == pytest.approx(-0.156276 / 4.11**2)


def test_json_ready(paper_vehicle):
    import json

    json.dumps([e.to_dict() for e in model_errata(paper_vehicle)], allow_nan=False)
