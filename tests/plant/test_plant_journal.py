"""Issue 10 part 5: the simulated plant keeps its state, event log and idempotency store in
SQLite, so that a restart on the same file goes on where it was and executes nothing twice."""

from __future__ import annotations

from pathlib import Path

import pytest
from plant_helpers import run

from flexprod.errors import DescriptionError, PreconditionError
from flexprod.model import load_description
from flexprod.model.description import PlantDescription
from flexprod.plant.journal import PlantJournal
from flexprod.plant.simulator import SimulatedPlant


def _plant(path: Path, desc: PlantDescription) -> SimulatedPlant:
    return SimulatedPlant(desc, journal=PlantJournal(path))


def test_a_restart_goes_on_where_the_plant_was(tmp_path: Path,
                                               reference: PlantDescription) -> None:
    path = tmp_path / "plant.db"
    first = _plant(path, reference)
    assert not first.restored
    body = run(first.call("storage_1", "retrieve", {"slot": "A1"}, idempotency_key="k-1"))
    run(first.call("robotino_7", "move_dock", {"target": "storage_1"}))
    seen = [e.to_dict() for e in first.events.since(0)]
    state, makespan = first.state.to_dict(), first.clock.makespan
    first.journal.close()  # type: ignore[union-attr]

    again = _plant(path, reference)  # what a process started on the same file sees
    assert again.restored
    assert again.state.to_dict() == state and again.clock.makespan == makespan
    assert [e.to_dict() for e in again.events.since(0)][:len(seen)] == seen
    assert again.history("wp-steel-1")[0].functionality == "retrieve"
    # the MES resends the call it had no answer for: the stored answer, nothing executed
    calls_before = sum(1 for e in again.events.since(0) if e.kind == "call")
    replay = run(again.call("storage_1", "retrieve", {"slot": "A1"}, idempotency_key="k-1"))
    assert replay["replayed"] is True and replay["finished_s"] == body["finished_s"]
    assert sum(1 for e in again.events.since(0) if e.kind == "call") == calls_before
    # and the plant goes on: plant time continues from where it was
    nxt = run(again.call("robotino_7", "load"))
    assert nxt["started_s"] >= makespan - 6
    with pytest.raises(PreconditionError):  # the state is real: the port is empty now
        run(again.call("storage_1", "store", {"slot": "A1"}))


def test_a_reset_is_kept_too(tmp_path: Path, reference: PlantDescription) -> None:
    path = tmp_path / "plant.db"
    plant = _plant(path, reference)
    run(plant.call("storage_1", "retrieve", {"slot": "A1"}, idempotency_key="k-1"))
    plant.reset()
    plant.journal.close()  # type: ignore[union-attr]
    again = _plant(path, reference)
    assert again.state.places["storage_1"]["A1"] == "wp-steel-1"
    assert [e.kind for e in again.events.since(0)] == ["info", "info"]  # reset, restart
    body = run(again.call("storage_1", "retrieve", {"slot": "A1"}, idempotency_key="k-1"))
    assert body["replayed"] is False  # a reset forgets the keys


def test_a_state_file_of_another_plant_is_refused(tmp_path: Path,
                                                  reference: PlantDescription) -> None:
    path = tmp_path / "plant.db"
    _plant(path, reference).journal.close()  # type: ignore[union-attr]
    other = load_description(Path(__file__).resolve().parents[2] / "src" / "flexprod" /
                             "plants" / "ias_lab_redundant.yaml")
    with pytest.raises(DescriptionError) as exc:
        _plant(path, other)
    assert "another plant" in str(exc.value) and "plant.db" in str(exc.value)
