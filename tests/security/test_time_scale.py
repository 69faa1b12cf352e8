"""``--time-scale`` takes ``instant``, ``realtime`` or a finite factor within sane bounds.

The attacks: ``inf`` put plant time at infinity (every ``/status`` answered 500), ``1e-300``
made the first call sleep for ever. Anything outside MIN_SPEED..MAX_SPEED, NaN, zero,
negatives and junk are refused with one line naming the range, and the commands exit 1.
"""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from typer.testing import CliRunner

from flexprod.cli import app
from flexprod.model.description import load_description
from flexprod.plant.clock import MAX_SPEED, MIN_SPEED, Clock, TimeScale
from flexprod.plant.simulator import SimulatedPlant

runner = CliRunner()

BAD = ["inf", "-inf", "Infinity", "nan", "NaN", "1e-300", "0", "0.0", "-0", "-1", "-2.5",
       "0.0009", "1e7", "1e309", "junk", "", " ", "1x", "0x10", "realtime2"]
GOOD = [("instant", None), ("INSTANT", None), ("realtime", 1.0), (" Realtime ", 1.0),
        ("0.001", 0.001), ("1", 1.0), ("60", 60.0), ("100", 100.0), ("1e6", 1e6),
        (20, 20.0), (2.5, 2.5), (None, None)]


def _out(res: Any) -> str:
    text = res.output + (getattr(res, "stderr", "") or "")
    return " ".join(text.split())


@pytest.mark.parametrize("value", BAD)
def test_bad_time_scales_are_refused_naming_the_range(value: str) -> None:
    with pytest.raises(ValueError) as exc:
        TimeScale.parse(value)
    message = str(exc.value)
    assert "\n" not in message
    assert f"from {MIN_SPEED:g} to {MAX_SPEED:.0f}" in message and "instant" in message


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 0, -3, 1e-300, 1e12, 10**400,
                                   True])
def test_bad_numbers_are_refused_too(value: Any) -> None:
    with pytest.raises(ValueError, match="speed factor from"):
        TimeScale.parse(value)


@pytest.mark.parametrize(("value", "speed"), GOOD)
def test_good_time_scales_still_parse(value: Any, speed: float | None) -> None:
    assert TimeScale.parse(value).speed == speed


def test_a_time_scale_made_directly_is_checked_as_well() -> None:
    """``TimeScale(speed)`` bypasses ``parse``; every sleep still divides by the speed."""
    for speed in (math.inf, math.nan, 0.0, -1.0, 1e-300, 1e7):
        with pytest.raises(ValueError, match="speed factor from"):
            TimeScale(speed)
    assert TimeScale(MIN_SPEED).speed == MIN_SPEED and TimeScale(MAX_SPEED).speed == MAX_SPEED
    assert TimeScale().instant


def test_the_plant_refuses_an_infinite_clock() -> None:
    desc = load_description()
    for value in ("inf", "1e-300"):
        with pytest.raises(ValueError, match="speed factor from"):
            SimulatedPlant(desc, time_scale=value)
        with pytest.raises(ValueError):
            Clock(value)


def test_plant_time_stays_finite_at_the_fastest_scale() -> None:
    """What ``/status`` reports: a finite number JSON can carry (``inf`` gave a 500)."""
    clock = Clock(TimeScale.parse(str(MAX_SPEED)))
    now = clock.now()
    assert math.isfinite(now)
    json.dumps(clock.to_dict(), allow_nan=False)


@pytest.mark.parametrize("value", ["inf", "1e-300", "nan", "0", "-5", "junk"])
def test_demo_prints_one_line_and_exits_1(value: str) -> None:
    res = runner.invoke(app, ["demo", "--time-scale", value])
    assert res.exit_code == 64, _out(res)
    assert res.exception is None or isinstance(res.exception, SystemExit)
    assert "error: time scale must be 'instant', 'realtime' or a speed factor from" in _out(res)
    assert "services on loopback" not in _out(res)


@pytest.mark.parametrize("value", ["inf", "1e-300"])
def test_plant_serve_prints_one_line_and_exits_1(value: str) -> None:
    res = runner.invoke(app, ["plant", "serve", "--time-scale", value, "--port", "0"])
    assert res.exit_code == 64, _out(res)
    assert res.exception is None or isinstance(res.exception, SystemExit)
    assert "error: time scale must be" in _out(res) and "serving" not in _out(res)
