"""Time modes: virtual time with module timelines, real time with a speed factor."""

from __future__ import annotations

import asyncio
import time

import pytest
from plant_helpers import run

from flexprod.model.semantics import resolve
from flexprod.plant.clock import Clock, TimeScale, format_clock
from flexprod.plant.simulator import SimulatedPlant

CNC_DRILL = [("close_door", {}), ("select_tool", {"tool": "drill"}), ("open_door", {}),
             ("close_door", {}), ("select_tool", {"tool": "mill"})]


def test_time_scale_parsing() -> None:
    assert TimeScale.parse("instant").instant
    assert TimeScale.parse("realtime").speed == 1.0
    assert TimeScale.parse("60").speed == 60.0
    assert str(TimeScale.parse(20)) == "realtime x20"
    for bad in ("fast", "0", "-2"):
        with pytest.raises(ValueError):
            TimeScale.parse(bad)
    assert format_clock(12.7) == "00:00:12" and format_clock(3725) == "01:02:05"


def test_instant_makespan_is_the_sum_of_durations_on_one_module(reference) -> None:
    sim = SimulatedPlant(reference)
    t0 = time.monotonic()
    for name, params in CNC_DRILL:
        run(sim.call("cnc_1", name, params))
    assert time.monotonic() - t0 < 1.0
    expected = sum(resolve(reference, "cnc_1", n)[1].duration_s for n, _ in CNC_DRILL)
    assert sim.clock.makespan == expected
    assert sim.state_dump()["makespan_s"] == expected
    ends = [e.time_s for e in sim.events.since(0)]
    assert ends == sorted(ends) and ends[-1] == expected


def test_instant_modules_work_side_by_side(reference) -> None:
    """Two modules' timelines overlap: the makespan is the longer one, not the sum."""
    sim = SimulatedPlant(reference)

    async def go() -> None:
        await asyncio.gather(sim.call("cnc_1", "close_door"),
                             sim.call("painting_1", "select_color", {"color": "red"}))

    run(go())
    assert sim.clock.makespan == max(3, 10)
    assert sim.clock.module_time("cnc_1") == 3


def test_a_call_waits_for_its_workpiece(reference) -> None:
    """The robot may only load when the workpiece's last call (retrieve, 8 s) has ended."""
    sim = SimulatedPlant(reference)
    run(sim.call("storage_1", "retrieve", {"slot": "A1"}))  # 0..8
    dock = run(sim.call("robotino_7", "move_dock", {"target": "storage_1"}))  # 0..6
    assert dock["started_s"] == 0
    load = run(sim.call("robotino_7", "load"))
    assert load["started_s"] == 8 and load["finished_s"] == 13


def test_realtime_with_a_speed_factor_actually_sleeps(reference) -> None:
    sim = SimulatedPlant(reference, time_scale=400)  # 40 s of drilling-sized work -> 0.1 s
    t0 = time.monotonic()
    run(sim.call("painting_1", "select_color", {"color": "red"}))  # 10 s -> 25 ms
    run(sim.call("cnc_1", "close_door"))  # 3 s -> 7.5 ms
    elapsed = time.monotonic() - t0
    assert 0.03 <= elapsed < 2.0
    assert sim.clock.now() >= 13 * 0.9


def test_realtime_modules_proceed_concurrently(reference) -> None:
    sim = SimulatedPlant(reference, time_scale=40)

    async def go() -> float:
        t0 = time.monotonic()
        await asyncio.gather(sim.call("painting_1", "select_color", {"color": "red"}),  # 0.25s
                             sim.call("storage_1", "retrieve", {"slot": "A1"}))  # 0.2 s
        return time.monotonic() - t0

    elapsed = run(go())
    assert 0.24 <= elapsed < 0.4  # concurrent, not 0.45 s in a row


def test_one_module_does_one_thing_at_a_time(reference) -> None:
    sim = SimulatedPlant(reference, time_scale=100)

    async def go() -> tuple[float, bool]:
        t0 = time.monotonic()
        first = asyncio.create_task(sim.call("painting_1", "select_color", {"color": "red"}))
        await asyncio.sleep(0.02)
        busy = sim.status("painting_1")["busy"]
        await asyncio.gather(first, sim.call("painting_1", "select_color", {"color": "blue"}))
        return time.monotonic() - t0, busy

    elapsed, busy = run(go())
    assert busy is True
    assert elapsed >= 0.19  # serialised: 2 x 0.1 s
    assert sim.state.vars["painting_1"]["color"] == "blue"


def test_clock_reset() -> None:
    clock = Clock("instant")
    assert clock.reserve("m", 5) == (0, 5)
    assert clock.reserve("m", 2, earliest_s=10) == (10, 12)
    clock.reset()
    assert clock.makespan == 0 and clock.module_time("m") == 0
