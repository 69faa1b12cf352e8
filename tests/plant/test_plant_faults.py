"""Fault injection: once, always, timeout, misread; in the event log; nothing changes."""

from __future__ import annotations

import time

import pytest
from plant_helpers import run

from flexprod.errors import FaultError, UnknownFunctionalityError
from flexprod.plant.faults import FaultSpec
from flexprod.plant.simulator import SimulatedPlant


def _retrieve(sim: SimulatedPlant) -> dict:
    return run(sim.call("storage_1", "retrieve", {"slot": "A1"}))


def test_once_fails_the_next_call_only_and_is_retryable(sim: SimulatedPlant) -> None:
    sim.inject_fault(FaultSpec(module="storage_1", functionality="retrieve", mode="once"))
    before = sim.state.to_dict()
    with pytest.raises(FaultError) as exc:
        _retrieve(sim)
    assert exc.value.retryable is True
    assert "injected failure" in str(exc.value)
    assert sim.state.to_dict() == before
    assert sim.faults.list() == []
    assert _retrieve(sim)["ok"] is True  # the retry works
    kinds = [(e.kind, e.functionality) for e in sim.events.since(0)]
    assert kinds == [("info", "retrieve"), ("fault", "retrieve"), ("call", "retrieve")]
    fault = sim.events.since(0)[1]
    assert fault.data["mode"] == "once" and fault.data["retryable"] is True
    assert fault.text().startswith("[storage_1] [00:00:00] Storage module failed in retrieve")


def test_always_fails_until_removed_and_is_not_retryable(sim: SimulatedPlant) -> None:
    f = sim.inject_fault(FaultSpec(module="storage_1", functionality="retrieve", mode="always"))
    before = sim.state.to_dict()
    for _ in range(3):
        with pytest.raises(FaultError) as exc:
            _retrieve(sim)
        assert exc.value.retryable is False
    assert sim.state.to_dict() == before
    assert sim.faults.list()[0].hits == 3
    assert sim.remove_fault(f.id) == 1
    assert _retrieve(sim)["ok"] is True


def test_count_limits_how_often_a_fault_strikes(sim: SimulatedPlant) -> None:
    sim.inject_fault(FaultSpec(module="storage_1", functionality="retrieve", mode="always",
                               count=2, retryable=True))
    for _ in range(2):
        with pytest.raises(FaultError):
            _retrieve(sim)
    assert _retrieve(sim)["ok"] is True


def test_timeout_hangs_then_fails_in_virtual_time(sim: SimulatedPlant) -> None:
    sim.inject_fault(FaultSpec(module="storage_1", functionality="retrieve", mode="timeout",
                               after_s=45))
    t0 = time.monotonic()
    with pytest.raises(FaultError) as exc:
        _retrieve(sim)
    assert time.monotonic() - t0 < 1.0  # instant mode: no real waiting
    assert exc.value.retryable is True and "timed out after 45 s" in str(exc.value)
    assert sim.clock.module_time("storage_1") == 45
    assert sim.state.places["storage_1"]["A1"] == "wp-steel-1"
    body = _retrieve(sim)  # the next try starts after the hang
    assert body["started_s"] == 45 and body["finished_s"] == 53


def test_timeout_really_hangs_in_real_time(reference) -> None:
    sim = SimulatedPlant(reference, time_scale=100)
    sim.inject_fault(FaultSpec(module="storage_1", functionality="retrieve", mode="timeout",
                               after_s=10))
    t0 = time.monotonic()
    with pytest.raises(FaultError):
        _retrieve(sim)
    assert time.monotonic() - t0 >= 0.09


def test_misread_reports_garbled_reading_and_applies_nothing(sim: SimulatedPlant) -> None:
    _retrieve(sim)
    for name, params in [("move_dock", {"target": "storage_1"}), ("load", {}), ("undock", {}),
                         ("move_dock", {"target": "inspection_1"}), ("unload", {})]:
        run(sim.call("robotino_7", name, params))
    sim.inject_fault(FaultSpec(module="inspection_1", functionality="check_raw_material",
                               mode="misread"))
    before = sim.state.to_dict()
    with pytest.raises(FaultError) as exc:
        run(sim.call("inspection_1", "check_raw_material"))
    assert "sensor misread" in str(exc.value) and exc.value.retryable
    assert sim.state.to_dict() == before
    assert "raw_material_checked" not in sim.state.workpieces["wp-steel-1"].checks
    event = sim.events.since(0)[-1]
    assert event.kind == "fault" and event.workpiece == "wp-steel-1"
    assert event.data["reading"] and event.data["duration_s"] == 15
    assert event in sim.history("wp-steel-1")
    run(sim.call("inspection_1", "check_raw_material"))
    assert "raw_material_checked" in sim.state.workpieces["wp-steel-1"].checks


def test_refused_calls_are_not_faulted(sim: SimulatedPlant) -> None:
    """Preconditions come first: a call the plant refuses does not use up a fault."""
    from flexprod.errors import PreconditionError

    sim.inject_fault(FaultSpec(module="robotino_7", functionality="load", mode="once"))
    with pytest.raises(PreconditionError):
        run(sim.call("robotino_7", "load"))
    assert len(sim.faults.list()) == 1


def test_fault_on_unknown_functionality_is_rejected(sim: SimulatedPlant) -> None:
    with pytest.raises(UnknownFunctionalityError):
        sim.inject_fault(FaultSpec(module="storage_1", functionality="teleport"))


def test_non_retryable_functionality_makes_faults_final(reference) -> None:
    raw = reference.model_dump()
    func = raw["modules"][0]["components"][0]["functionalities"][0]
    func["retryable"] = False
    from flexprod.model import parse_description

    sim = SimulatedPlant(parse_description(raw))
    sim.inject_fault(FaultSpec(module="storage_1", functionality="retrieve", mode="once"))
    with pytest.raises(FaultError) as exc:
        _retrieve(sim)
    assert exc.value.retryable is False
