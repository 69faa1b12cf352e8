"""One module per process: the robot's handovers reach the modules' own processes."""

from __future__ import annotations

import threading
import time
from collections.abc import Awaitable, Callable, Iterator
from typing import Any

import httpx
import pytest
import uvicorn
from plant_helpers import run
from test_plant_socket import free_port
from typer.testing import CliRunner

from flexprod.cli import app as cli_app
from flexprod.errors import FaultError, PreconditionError
from flexprod.model import initial_state, load_description
from flexprod.model.description import PlantDescription
from flexprod.plant.distributed import (
    HandoverRequest,
    HttpPeers,
    merge_module,
    parse_peers,
    reads_other_modules,
)
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant

TRANSPORT = [("move_dock", {"target": "storage_1"}), ("load", {}), ("undock", {}),
             ("move_dock", {"target": "painting_1"}), ("unload", {})]


class LocalPeers:
    """A PeerLink to other SimulatedPlant objects in this process (no HTTP)."""

    def __init__(self, plants: dict[str, SimulatedPlant],
                 before_handover: Callable[[], Awaitable[None]] | None = None) -> None:
        self.plants = plants
        self.before_handover = before_handover

    @property
    def modules(self) -> list[str]:
        return list(self.plants)

    async def fetch(self, module: str) -> dict[str, Any]:
        return self.plants[module].status(module)

    async def handover(self, module: str, request: dict[str, Any]) -> dict[str, Any]:
        if self.before_handover is not None:
            await self.before_handover()
        return await self.plants[module].receive_handover(HandoverRequest(**request))


def _processes(plant: PlantDescription) -> tuple[SimulatedPlant, SimulatedPlant,
                                                  SimulatedPlant]:
    storage = SimulatedPlant(plant, owned=["storage_1"])
    painting = SimulatedPlant(plant, owned=["painting_1"])
    robot = SimulatedPlant(plant, owned=["robotino_7"],
                           peers=LocalPeers({"storage_1": storage, "painting_1": painting}))
    return storage, painting, robot


def test_which_functionalities_read_other_modules(reference: PlantDescription) -> None:
    robot = reference.module("robotino_7")
    assert robot is not None
    reads = {f.name for f in robot.functionalities if reads_other_modules(f)}
    assert reads == {"load", "unload"}
    assert not any(reads_other_modules(f) for m in reference.modules if m.kind != "transport"
                   for f in m.functionalities)


def test_transport_across_three_processes(reference: PlantDescription) -> None:
    storage, painting, robot = _processes(reference)
    run(storage.call("storage_1", "retrieve", {"slot": "A1"}))
    for name, params in TRANSPORT:
        run(robot.call("robotino_7", name, params))
    assert painting.state.places["painting_1"]["port"] == "wp-steel-1"
    assert painting.state.workpieces["wp-steel-1"].material == "steel"
    assert storage.state.places["storage_1"]["port"] is None
    assert robot.state.places["robotino_7"]["tray"] is None
    for sim in (storage, painting, robot):
        sim.state.check_invariant()
    # every process logged its side; the handover events carry the workpiece
    handed = [e for e in storage.events.since(0) if e.data.get("caller") == "robotino_7"]
    assert handed[0].workpiece == "wp-steel-1"
    assert handed[0].data["moved_to"] == "robotino_7/tray"
    # the painting module can now work on it in its own process
    run(painting.call("painting_1", "select_color", {"color": "red"}))
    run(painting.call("painting_1", "coat"))
    assert "coated" in painting.state.workpieces["wp-steel-1"].features
    # and the robot's later load sees the painting module's state (wet paint: not ready)
    with pytest.raises(PreconditionError, match="ready to hand the workpiece over"):
        run(robot.call("robotino_7", "load"))
    run(painting.call("painting_1", "dry"))
    run(robot.call("robotino_7", "load"))
    assert robot.state.workpieces["wp-steel-1"].features == ["coated"]
    assert painting.state.places["painting_1"]["port"] is None


def test_a_peer_that_changed_meanwhile_refuses_and_nothing_changes(
        reference: PlantDescription) -> None:
    storage, painting, robot = _processes(reference)
    run(storage.call("storage_1", "retrieve", {"slot": "A1"}))
    run(robot.call("robotino_7", "move_dock", {"target": "storage_1"}))

    async def storage_stores_it_back() -> None:
        await storage.call("storage_1", "store", {"slot": "B8"})

    assert isinstance(robot.peers, LocalPeers)
    robot.peers.before_handover = storage_stores_it_back
    own_before = {k: v for k, v in robot.status("robotino_7").items() if k != "time_s"}
    with pytest.raises(PreconditionError, match="changed since it was looked at"):
        run(robot.call("robotino_7", "load"))
    # the robot's own module is unchanged (only its cached view of the storage was refreshed)
    assert {k: v for k, v in robot.status("robotino_7").items() if k != "time_s"} == own_before
    assert robot.state.places["robotino_7"]["tray"] is None
    assert storage.state.places["storage_1"]["B8"] == "wp-steel-1"
    assert robot.events.since(0)[-1].kind == "refused"


def test_unreachable_peer_is_a_retryable_fault(reference: PlantDescription) -> None:
    robot = SimulatedPlant(reference, owned=["robotino_7"],
                           peers=HttpPeers({"storage_1": f"http://127.0.0.1:{free_port()}"},
                                           timeout_s=2))
    run(robot.call("robotino_7", "move_dock", {"target": "storage_1"}))
    before = robot.state.to_dict()
    with pytest.raises(FaultError) as exc:
        run(robot.call("robotino_7", "load"))
    assert exc.value.retryable and "unreachable" in str(exc.value)
    assert robot.state.to_dict() == before
    # a module the process does not own cannot be called here
    with pytest.raises(Exception, match="not simulated by this process"):
        run(robot.call("storage_1", "retrieve", {"slot": "A1"}))


def test_merge_forgets_what_it_cannot_place_and_protects_its_own(
        reference: PlantDescription) -> None:
    state = initial_state(reference)
    # the storage's peer says A1 is empty and the port holds wp-steel-1
    body = {"vars": {"gripper": "idle"},
            "places": {**state.places["storage_1"], "A1": None, "port": "wp-steel-1"},
            "workpieces": {"wp-steel-1": state.workpieces["wp-steel-1"].to_dict()}}
    merge_module(state, "storage_1", body)
    assert state.location("wp-steel-1").place == "port"  # type: ignore[union-attr]
    state.check_invariant()
    # the robot's peer says the tray holds wp-alu-1, which this process's storage holds
    skipped = merge_module(state, "robotino_7", {
        "places": {"tray": "wp-alu-1"},
        "workpieces": {"wp-alu-1": state.workpieces["wp-alu-1"].to_dict()}},
        protected={"storage_1"})
    assert skipped == ["wp-alu-1"] and state.places["robotino_7"]["tray"] is None
    # a peer that no longer holds a workpiece makes the cache forget it
    merge_module(state, "storage_1", {"places": {**state.places["storage_1"], "A2": None}})
    assert "wp-steel-2" not in state.workpieces
    state.check_invariant()


def test_parse_peers() -> None:
    assert parse_peers(["cnc_1=http://h:5011/"]) == {"cnc_1": "http://h:5011"}
    with pytest.raises(ValueError, match="MODULE=URL"):
        parse_peers(["cnc_1:5011"])
    result = CliRunner().invoke(cli_app, ["plant", "serve", "--peer", "cnc_1=http://h:1"])
    assert result.exit_code == 64 and "needs --module" in result.output


@pytest.fixture
def three_servers() -> Iterator[dict[str, str]]:
    plant = load_description()
    ports = {m: free_port() for m in ("storage_1", "painting_1", "robotino_7")}
    urls = {m: f"http://127.0.0.1:{p}" for m, p in ports.items()}
    sims = {
        "storage_1": SimulatedPlant(plant, owned=["storage_1"]),
        "painting_1": SimulatedPlant(plant, owned=["painting_1"]),
        "robotino_7": SimulatedPlant(plant, owned=["robotino_7"], peers=HttpPeers(
            {"storage_1": urls["storage_1"], "painting_1": urls["painting_1"]})),
    }
    servers = []
    for m, sim in sims.items():
        app = create_control_app(sim, modules=[m], distributed=True)
        server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=ports[m],
                                               log_level="warning"))
        threading.Thread(target=server.run, daemon=True).start()
        servers.append(server)
    deadline = time.monotonic() + 10
    while not all(s.started for s in servers):
        assert time.monotonic() < deadline
        time.sleep(0.02)
    yield urls
    for s in servers:
        s.should_exit = True


def test_table3_over_three_real_servers(three_servers: dict[str, str]) -> None:
    urls = three_servers
    r = httpx.post(f"{urls['storage_1']}/storage_1/functionalities/retrieve",
                   json={"slot": "A7"})
    assert r.status_code == 200
    for name, params in TRANSPORT:
        r = httpx.post(f"{urls['robotino_7']}/robotino_7/functionalities/{name}", json=params)
        assert r.status_code == 200, r.text
    painting = httpx.get(f"{urls['painting_1']}/painting_1/status").json()
    assert painting["places"]["port"] == "wp-wood-1"
    assert painting["workpieces"]["wp-wood-1"]["material"] == "wood"
    storage = httpx.get(f"{urls['storage_1']}/storage_1/status").json()
    assert storage["places"]["port"] is None and storage["places"]["A7"] is None
    # the robot process serves only its module
    assert httpx.get(f"{urls['robotino_7']}/storage_1/status").status_code == 404
    # a wrong order is refused with the peer's current state as the reason
    r = httpx.post(f"{urls['robotino_7']}/robotino_7/functionalities/unload")
    assert r.status_code == 409 and "must carry a workpiece" in r.json()["error"]["message"]
