"""--fail-if conditions: parsing, evaluation, messages."""

from __future__ import annotations

import math

import pytest

from sdgdepth_cli.evaluation.gates import parse_gate

MEANS = {"all": {"rmse": 750.0, "irmse": 2.0, "epe": math.nan}, "20-100": {"rmse": 1500.0}}


def test_condition_that_holds_fails():
    assert parse_gate("rmse>700").fails(MEANS)
    assert not parse_gate("rmse > 800").fails(MEANS)
    assert parse_gate("irmse<=2").fails(MEANS) and not parse_gate("irmse!=2").fails(MEANS)


def test_range_qualified_condition():
    gate = parse_gate("rmse@20-100>=1500", ("all", "0-20", "20-100"))
    assert gate.region == "20-100" and gate.fails(MEANS)
    assert "over 20-100 m is 1500 mm" in gate.explain(MEANS)


def test_undefined_metric_fails_rather_than_passing_silently():
    gate = parse_gate("epe>1")
    assert gate.fails(MEANS) and "undefined" in gate.explain(MEANS)


@pytest.mark.parametrize(
    "text, message",
    [("rmse", "cannot parse"), ("speed>3", "unknown metric"), ("rmse@0-5>1", "not one of --ranges"),
     ("rmse>1.2.3", "bad number")],
)
def test_bad_conditions_are_explained(text, message):
    with pytest.raises(ValueError, match=message):
        parse_gate(text, ("all", "0-20"))
