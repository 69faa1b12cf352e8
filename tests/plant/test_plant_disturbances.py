"""Issue 10: the disturbances of a real plant as fault modes (a failed quality test, faulty
material, a broken tool, a module offline, a robot that recharges) and the seeded profile
that draws them at random for soak runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from plant_helpers import place_workpiece, run
from typer.testing import CliRunner

from flexprod.errors import DescriptionError, FaultError, PlantError
from flexprod.model.description import PlantDescription
from flexprod.plant.disturbances import DisturbanceProfile, load_profile
from flexprod.plant.faults import FaultSpec
from flexprod.plant.simulator import SimulatedPlant


def _on_table(sim: SimulatedPlant, module: str, features: list[str]) -> None:
    state = place_workpiece(sim.state, "wp-steel-1", module, "port")
    state.workpieces["wp-steel-1"].features = list(features)
    sim.set_state(state)


def test_a_defect_takes_the_feature_off_and_says_which(sim: SimulatedPlant) -> None:
    _on_table(sim, "inspection_1", ["drilled", "coated"])
    sim.inject_fault(FaultSpec(module="inspection_1", functionality="test_quality",
                               mode="defect", feature="coated"))
    with pytest.raises(FaultError) as exc:
        run(sim.call("inspection_1", "test_quality"))
    assert exc.value.cause == "quality_defect" and not exc.value.retryable
    assert exc.value.details == {"feature": "coated", "workpiece": "wp-steel-1"}
    wp = sim.state.workpieces["wp-steel-1"]
    assert wp.features == ["drilled"] and "quality_tested" not in wp.checks
    assert sim.clock.makespan == 25  # the test ran its duration
    # the default is the feature made last
    sim.inject_fault(FaultSpec(module="inspection_1", functionality="test_quality",
                               mode="defect"))
    with pytest.raises(FaultError):
        run(sim.call("inspection_1", "test_quality"))
    assert sim.state.workpieces["wp-steel-1"].features == []
    assert run(sim.call("inspection_1", "test_quality"))["ok"]


def test_faulty_material_is_rejected_for_good(sim: SimulatedPlant) -> None:
    _on_table(sim, "inspection_1", [])
    sim.inject_fault(FaultSpec(module="inspection_1", functionality="check_raw_material",
                               mode="faulty_material"))
    with pytest.raises(FaultError) as exc:
        run(sim.call("inspection_1", "check_raw_material"))
    assert exc.value.cause == "faulty_material"
    assert sim.state.workpieces["wp-steel-1"].rejected
    assert sim.status("inspection_1")["workpieces"]["wp-steel-1"]["rejected"] is True


def test_a_broken_tool_fails_its_functionality_only_until_repaired(sim: SimulatedPlant) -> None:
    fault = sim.inject_fault(FaultSpec(module="storage_1", functionality="retrieve",
                                       mode="broken_tool"))
    for _ in range(2):
        with pytest.raises(FaultError) as exc:
            run(sim.call("storage_1", "retrieve", {"slot": "A1"}))
        assert exc.value.cause == "broken_tool" and not exc.value.retryable
    assert sim.status("storage_1")["unavailable"] == [
        {"cause": "broken_tool", "functionality": "retrieve", "until_s": None,
         "message": "the tool is broken"}]
    sim.remove_fault(fault.id)
    assert sim.status("storage_1")["unavailable"] == []
    assert run(sim.call("storage_1", "retrieve", {"slot": "A1"}))["ok"]


def test_an_offline_window_ends_by_itself(client: TestClient, sim: SimulatedPlant) -> None:
    r = client.post("/faults", json={"module": "cnc_1", "mode": "offline", "for_s": 100})
    assert r.status_code == 201, r.text
    assert client.get("/cnc_1/status").json()["unavailable"][0]["cause"] == "offline"
    r = client.post("/cnc_1/functionalities/close_door", json={})
    assert r.status_code == 503
    err = r.json()["error"]
    assert err["cause"] == "offline" and err["retryable"] is True
    assert err["details"]["until_s"] == 100
    assert r.headers["Retry-After"] == "1"
    # instant time: the module's timeline went on to the end of the window; it is back
    r = client.post("/cnc_1/functionalities/close_door", json={})
    assert r.status_code == 200 and r.json()["started_s"] >= 100
    assert client.get("/faults").json() == []


def test_offline_without_a_window_lasts_until_removed(client: TestClient) -> None:
    client.post("/faults", json={"module": "cnc_1", "mode": "offline"})
    for name in ("close_door", "select_tool"):
        r = client.post(f"/cnc_1/functionalities/{name}", json={"tool": "drill"}
                        if name == "select_tool" else {})
        assert r.status_code == 503 and r.json()["error"]["retryable"] is False
    client.delete("/faults")
    assert client.post("/cnc_1/functionalities/close_door", json={}).status_code == 200


def test_a_recharge_keeps_the_robot_away_for_its_time(sim: SimulatedPlant) -> None:
    sim.inject_fault(FaultSpec(module="robotino_7", mode="recharge", for_s=120))
    with pytest.raises(FaultError) as exc:
        run(sim.call("robotino_7", "move_dock", {"target": "cnc_1"}))
    assert exc.value.cause == "recharge" and exc.value.retryable
    body = run(sim.call("robotino_7", "move_dock", {"target": "cnc_1"}))
    assert body["started_s"] >= 120


@pytest.mark.parametrize("body, word", [
    ({"module": "cnc_1", "mode": "once"}, "needs a functionality"),
    ({"module": "cnc_1", "functionality": "drill", "mode": "always", "for_s": 5}, "for_s"),
    ({"module": "cnc_1", "functionality": "drill", "mode": "defect", "feature": "shiny"},
     "shiny"),
    ({"module": "cnc_1", "mode": "offline", "for_s": float("inf")}, "for_s"),
    ({"module": "nowhere", "mode": "offline"}, "nowhere"),
])
def test_bad_faults_are_refused_and_change_nothing(client: TestClient, body: dict,
                                                  word: str) -> None:
    r = client.post("/faults", content=json.dumps(body),
                    headers={"content-type": "application/json"})
    assert r.status_code in (404, 422), r.text
    assert word in r.text
    assert client.get("/faults").json() == []


PROFILE = """
seed: 3
rate: 0.5
limit: 4
disturbances:
  - {mode: once, module: storage_1, functionality: retrieve}
  - {mode: recharge, module: robotino_7, for_s: 30, weight: 3}
"""


def _drawn(sim: SimulatedPlant) -> list[str]:
    """Run the same 24 calls; the disturbances that struck them, in order."""
    faults = []
    for _ in range(6):
        for module, name, params in (("storage_1", "retrieve", {"slot": "A1"}),
                                     ("storage_1", "store", {"slot": "A1"}),
                                     ("robotino_7", "move_dock", {"target": "storage_1"}),
                                     ("robotino_7", "undock", {})):
            try:
                run(sim.call(module, name, params))
            except FaultError as exc:
                faults.append(f"{module}.{name}:{exc.cause}")
            except PlantError:  # refused: a call before it was struck
                pass
    return faults


def test_a_seeded_profile_draws_the_same_disturbances(tmp_path: Path,
                                                     reference: PlantDescription) -> None:
    path = tmp_path / "profile.yaml"
    path.write_text(PROFILE)
    profile = load_profile(path)
    assert profile.rate == 0.5 and profile.disturbances[1].weight == 3
    first = SimulatedPlant(reference, disturbances=profile)
    second = SimulatedPlant(reference, disturbances=profile)
    a, b = _drawn(first), _drawn(second)
    assert a == b and a  # reproducible, and something was drawn
    assert first.disturbances is not None and first.disturbances.drawn <= 4
    first.reset()
    assert _drawn(first) == a  # a reset starts the same sequence again


def test_a_bad_profile_names_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("rate: 2\ndisturbances: [{mode: once, module: cnc_1, functionality: drill}]")
    with pytest.raises(DescriptionError) as exc:
        load_profile(path)
    assert "rate" in str(exc.value) and "bad.yaml" in str(exc.value)
    assert DisturbanceProfile.model_validate(
        {"rate": 0, "disturbances": [{"mode": "offline", "module": "cnc_1"}]}).rate == 0


def test_plant_serve_refuses_a_bad_profile(tmp_path: Path) -> None:
    from flexprod.cli import app
    path = tmp_path / "bad.yaml"
    path.write_text("rate: 0.1\ndisturbances: []\n")
    result = CliRunner().invoke(app, ["plant", "serve", "--disturbances", str(path),
                                      "--port", "0"])
    assert result.exit_code != 0
    assert "disturbances" in result.output
