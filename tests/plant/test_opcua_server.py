"""The plant over OPC UA (docs/opcua.md): a real control app under uvicorn with the OPC UA
server in its lifespan, reached with asyncua's own client."""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

import pytest
from asyncua import Client, Node, ua

from flexprod.model import load_description
from flexprod.plant.opcua import OpcUaPlantServer, serve_opcua
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.security import AccessConfig, Principal, Role, TokenSet
from flexprod.stack import ServerThread, free_port

T = TypeVar("T")
SECRETS = {role: f"{role}-secret-0123456789abcdef" for role in ("viewer", "operator", "peer")}
TOKENS = TokenSet([(s, Principal(f"{r}-token", Role(r))) for r, s in SECRETS.items()])


@dataclass
class Served:
    plant: SimulatedPlant
    opcua: OpcUaPlantServer
    rest: ServerThread


def _serve(access: AccessConfig | None) -> Iterator[Served]:
    plant = SimulatedPlant(load_description())
    app = create_control_app(plant, access=access)
    opcua = serve_opcua(app, plant, port=free_port(), access=access)
    rest = ServerThread(app, name="plant control services").start()
    try:
        yield Served(plant, opcua, rest)
    finally:
        rest.stop()


@pytest.fixture(scope="module")
def open_plant() -> Iterator[Served]:
    yield from _serve(None)


@pytest.fixture(scope="module")
def guarded_plant() -> Iterator[Served]:
    yield from _serve(AccessConfig(tokens=TOKENS))


@pytest.fixture
def served(open_plant: Served) -> Served:
    open_plant.plant.reset()
    return open_plant


def with_client(served: Served, work: Callable[[Client, int], Awaitable[T]],
                password: str | None = None) -> T:
    """Run ``work(client, ns)`` with a connected client (a UserName identity if given)."""
    async def go() -> T:
        client = Client(served.opcua.endpoint, timeout=10)
        if password is not None:
            client.set_user("flexprod")
            client.set_password(password)
        async with client:
            ns = await client.get_namespace_index(served.opcua.namespace_uri)
            return await work(client, ns)
    return asyncio.run(go())


async def child(client: Client, ns: int, *path: str) -> Node:
    return await client.nodes.objects.get_child([f"{ns}:{p}" for p in path])


async def value(client: Client, ns: int, *path: str) -> Any:
    return await (await child(client, ns, *path)).read_value()


async def call(client: Client, ns: int, module: str, name: str, *args: Any) -> Any:
    return await (await child(client, ns, module)).call_method(f"{ns}:{name}", *args)


def test_each_module_is_an_object_with_its_methods_and_variables(served: Served) -> None:
    async def work(client: Client, ns: int) -> None:
        names = {(await n.read_browse_name()).Name for n in
                 await client.nodes.objects.get_children()}
        assert set(served.plant.module_ids) | {"plant"} <= names
        robot = await child(client, ns, "robotino_7")
        assert robot.nodeid == ua.NodeId.from_string(f"ns={ns};s=robotino_7")
        methods = {(await m.read_browse_name()).Name for m in await robot.get_methods()}
        assert methods == {"move_dock", "load", "unload", "undock", "leave_area"}
        kids = {(await n.read_browse_name()).Name for n in await robot.get_children()}
        assert {"busy", "status", "last_error", "vars", "places"} <= kids
        assert await value(client, ns, "robotino_7", "busy") is False
        status = json.loads(await value(client, ns, "robotino_7", "status"))
        assert status == json.loads(json.dumps(served.plant.status("robotino_7")))
        assert await value(client, ns, "robotino_7", "vars", "docked") is False
        assert await value(client, ns, "robotino_7", "places", "tray") == ""
        stored = served.plant.status("storage_1")["places"]["A1"]
        assert await value(client, ns, "storage_1", "places", "A1") == stored
        node = client.get_node(f"ns={ns};s=cnc_1.start_spindle")
        args = await (await node.get_child("0:InputArguments")).read_value()
        assert [(a.Name, a.DataType.Identifier) for a in args] == [
            ("request_id", ua.ObjectIds.String), ("rpm", ua.ObjectIds.Int64)]
        drill = client.get_node(f"ns={ns};s=cnc_1.drill")
        types = [a.DataType.Identifier for a in
                 await (await drill.get_child("0:InputArguments")).read_value()]
        assert types == [ua.ObjectIds.String, ua.ObjectIds.Double, ua.ObjectIds.Double]
    with_client(served, work)


def test_a_call_with_typed_arguments_answers_the_rest_body(served: Served) -> None:
    async def work(client: Client, ns: int) -> None:
        body = json.loads(await call(client, ns, "robotino_7", "move_dock", "r-1", "cnc_1"))
        assert body["ok"] is True and body["status"]["vars"]["location"] == "cnc_1"
        assert body["events"][0]["by"] == "anonymous (admin)"
        # an optional parameter given as Null gets its default; an Int64 for a Double is fine
        color = json.loads(await call(client, ns, "painting_1", "select_color", "r-2",
                                      ua.Variant()))
        assert color["status"]["vars"]["color"] == "black"
        with pytest.raises(ua.uaerrors.BadInvalidState):  # checked as a number: the spindle
            await call(client, ns, "cnc_1", "drill", "r-3", 6, 5)
        assert await value(client, ns, "robotino_7", "vars", "location") == "cnc_1"
        assert await value(client, ns, "robotino_7", "vars", "docked") is True
    with_client(served, work)


def test_a_refused_call_is_bad_and_last_error_says_why(served: Served) -> None:
    async def work(client: Client, ns: int) -> None:
        with pytest.raises(ua.uaerrors.BadInvalidState):
            await call(client, ns, "robotino_7", "load", "no-dock")
        error = json.loads(await value(client, ns, "robotino_7", "last_error"))
        assert error["request_id"] == "no-dock"
        assert error["error"]["type"] == "precondition"
        assert "docked" in error["error"]["message"]
        assert served.plant.status("robotino_7")["vars"]["docked"] is False  # nothing changed
        with pytest.raises(ua.uaerrors.BadInvalidArgument):
            await call(client, ns, "robotino_7", "move_dock", "bad-target", "nowhere")
        error = json.loads(await value(client, ns, "robotino_7", "last_error"))
        assert error["error"]["type"] == "parameter" and error["error"]["parameter"] == "target"
        with pytest.raises(ua.uaerrors.BadInvalidArgument):
            await call(client, ns, "cnc_1", "drill", "bad-type", "six")
        error = json.loads(await value(client, ns, "cnc_1", "last_error"))
        assert error["error"]["parameter"] == "diameter_mm"
        with pytest.raises(ua.uaerrors.BadTooManyArguments):
            await call(client, ns, "robotino_7", "undock", "too-many", "extra")
        with pytest.raises(ua.uaerrors.BadInvalidArgument):  # as large as no REST body may be
            await call(client, ns, "painting_1", "print_pattern", "big", "x" * 70_000)
        error = json.loads(await value(client, ns, "painting_1", "last_error"))
        assert "larger than" in error["error"]["message"]
    with_client(served, work)


def test_the_same_request_id_runs_once(served: Served) -> None:
    async def work(client: Client, ns: int) -> None:
        first = json.loads(await call(client, ns, "robotino_7", "move_dock", "once", "cnc_1"))
        again = json.loads(await call(client, ns, "robotino_7", "move_dock", "once", "cnc_1"))
        assert first["replayed"] is False and again["replayed"] is True
        assert again["log_seq"] == first["log_seq"]
        with pytest.raises(ua.uaerrors.BadInvalidArgument):  # the key, for another request
            await call(client, ns, "robotino_7", "move_dock", "once", "laser_1")
        error = json.loads(await value(client, ns, "robotino_7", "last_error"))
        assert error["error"]["parameter"] == "Idempotency-Key"
    with_client(served, work)
    docks = [e for e in served.plant.events.since(0)
             if e.functionality == "move_dock" and e.kind == "call"]
    assert len(docks) == 1


def test_events_since_and_last_seq_are_the_rest_event_log(served: Served) -> None:
    async def work(client: Client, ns: int) -> None:
        await call(client, ns, "robotino_7", "move_dock", "", "cnc_1")
        await call(client, ns, "robotino_7", "undock", "")
        plant = await child(client, ns, "plant")
        body = json.loads(await plant.call_method(f"{ns}:events_since", 0, 0, "", "json"))
        assert body == [e.to_dict() for e in served.plant.events.since(0)]
        text = await plant.call_method(f"{ns}:events_since", 0, 1, "robotino_7", "text")
        assert text == served.plant.events.since(0)[-1].text() + "\n"
        with pytest.raises(ua.uaerrors.BadInvalidArgument):
            await plant.call_method(f"{ns}:events_since", 0, 0, "", "xml")
        last = served.plant.events.last_seq
        for _ in range(50):  # written by the event stream right after the events
            if await value(client, ns, "plant", "last_seq") == last:
                break
            await asyncio.sleep(0.05)
        assert await value(client, ns, "plant", "last_seq") == last
    with_client(served, work)


class _Events:
    def __init__(self) -> None:
        self.got: list[Any] = []

    def event_notification(self, event: Any) -> None:
        self.got.append(event)


def _of(events: list[Any], module: str, after: int) -> list[Any]:
    """The events of ``module`` after seq ``after`` (not those of an earlier test)."""
    return [e for e in events if e.Module == module and e.Seq > after]


def test_plant_events_arrive_as_opc_ua_events(served: Served) -> None:
    async def work(client: Client, ns: int) -> list[Any]:
        handler, everything = _Events(), _Events()
        robot = await child(client, ns, "robotino_7")
        etype = await client.nodes.base_event_type.get_child(f"{ns}:FlexprodEventType")
        sub = await client.create_subscription(50, handler)
        await sub.subscribe_events(robot, etype)
        on_server = await client.create_subscription(50, everything)
        await on_server.subscribe_events(client.nodes.server, etype)
        before = served.plant.events.last_seq
        await call(client, ns, "robotino_7", "move_dock", "", "laser_1")
        for _ in range(100):
            if _of(handler.got, "robotino_7", before) and _of(everything.got, "robotino_7",
                                                              before):
                break
            await asyncio.sleep(0.05)
        await sub.delete()
        await on_server.delete()
        robots = _of(everything.got, "robotino_7", before)  # and plant-wide ones
        assert [e.Seq for e in robots] == [e.Seq for e in _of(handler.got, "robotino_7",
                                                               before)]
        assert robots[0].SourceNode == robot.nodeid
        return _of(handler.got, "robotino_7", before)
    got = with_client(served, work)
    assert got, "no event arrived"
    event = got[0]
    logged = served.plant.events.since(0)[-1]
    assert event.Message.Text == logged.text()
    assert event.Seq == logged.seq and event.Kind == "call" and event.Module == "robotino_7"
    assert json.loads(event.Record) == logged.to_dict()


def test_without_a_valid_token_the_session_is_refused(guarded_plant: Served) -> None:
    async def anonymous(client: Client, ns: int) -> None:
        raise AssertionError("connected")
    with pytest.raises(ua.UaStatusCodeError):
        with_client(guarded_plant, anonymous)
    with pytest.raises(ua.UaStatusCodeError):
        with_client(guarded_plant, anonymous, password="not-a-token-0123456789")


def test_a_viewer_reads_but_cannot_call_an_operator_can(guarded_plant: Served) -> None:
    guarded_plant.plant.reset()

    async def viewer(client: Client, ns: int) -> None:
        assert await value(client, ns, "robotino_7", "busy") is False
        plant = await child(client, ns, "plant")
        assert json.loads(await plant.call_method(f"{ns}:events_since", 0, 0, "", ""))
        with pytest.raises(ua.uaerrors.BadUserAccessDenied):
            await call(client, ns, "robotino_7", "move_dock", "v-1", "cnc_1")
        with pytest.raises(ua.uaerrors.BadUserAccessDenied):  # nothing is writable
            await (await child(client, ns, "robotino_7", "busy")).write_value(True)

    async def operator(client: Client, ns: int) -> dict[str, Any]:
        return json.loads(await call(client, ns, "robotino_7", "move_dock", "o-1", "cnc_1"))

    async def peer(client: Client, ns: int) -> None:
        await value(client, ns, "robotino_7", "busy")

    with_client(guarded_plant, viewer, password=SECRETS["viewer"])
    assert guarded_plant.plant.status("robotino_7")["vars"]["docked"] is False
    body = with_client(guarded_plant, operator, password=SECRETS["operator"])
    assert body["events"][0]["by"] == "operator-token (operator)"
    with pytest.raises(ua.UaStatusCodeError):
        with_client(guarded_plant, peer, password=SECRETS["peer"])


def test_an_unknown_module_is_refused_at_start_up() -> None:
    from flexprod.errors import UnknownModuleError

    plant = SimulatedPlant(load_description())
    with pytest.raises(UnknownModuleError):
        OpcUaPlantServer(plant, modules=["nope"])
    server = OpcUaPlantServer(plant, host="::1", port=4841, modules=["cnc_1"])
    assert server.endpoint == "opc.tcp://[::1]:4841/flexprod/"
    assert server.namespace_uri == f"urn:flexprod:plant:{plant.description.id}"


def test_only_the_served_modules_and_a_lasting_call_shows_busy() -> None:
    """Started without uvicorn (the server is an ordinary asyncio object): a robot whose
    move takes 0.6 s is busy for its readers meanwhile."""
    plant = SimulatedPlant(load_description(), time_scale=10)
    server = OpcUaPlantServer(plant, port=free_port(), modules=["robotino_7"])

    async def go() -> list[bool]:
        await server.start()
        try:
            async with Client(server.endpoint) as mover, Client(server.endpoint) as reader:
                ns = await reader.get_namespace_index(server.namespace_uri)
                names = {(await n.read_browse_name()).Name
                         for n in await reader.nodes.objects.get_children()}
                assert "robotino_7" in names and "cnc_1" not in names
                moving = asyncio.create_task(
                    call(mover, ns, "robotino_7", "move_dock", "", "cnc_1"))
                seen = []
                while not moving.done():
                    seen.append(await value(reader, ns, "robotino_7", "busy"))
                    await asyncio.sleep(0.05)
                await moving
                seen.append(await value(reader, ns, "robotino_7", "busy"))
                return seen
        finally:
            await server.stop()

    seen = asyncio.run(go())
    assert True in seen and seen[-1] is False


def test_a_taken_port_is_one_plant_error(open_plant: Served) -> None:
    from flexprod.errors import PlantError

    server = OpcUaPlantServer(open_plant.plant, port=open_plant.opcua.port)
    with pytest.raises(PlantError, match="cannot listen"):
        asyncio.run(server.start())


def test_a_method_runs_only_on_its_own_module_and_values_carry_their_time(
        served: Served) -> None:
    """A method called through another object (another module, the Server object) is
    BadMethodInvalid and runs nothing; every value has a SourceTimestamp (historians)."""
    async def work(client: Client, ns: int) -> None:
        method = ua.NodeId.from_string(f"ns={ns};s=cnc_1.start_spindle")
        for parent in (f"ns={ns};s=painting_1", "i=2253"):
            with pytest.raises(ua.UaStatusCodeError) as refused:
                await client.get_node(parent).call_method(method, "wrong-object-1", 3000)
            assert refused.value.code == ua.StatusCodes.BadMethodInvalid
        data = await (await child(client, ns, "cnc_1", "busy")).read_data_value()
        assert data.SourceTimestamp is not None

    with_client(served, work)
    assert not [e for e in served.plant.events.since(0) if e.kind == "call"]


@pytest.mark.slow
def test_a_long_call_leaves_its_connection_free() -> None:
    """A call of 2 wall seconds (select_color, 10 s at x5) on a client with asyncua's default
    watchdog (a read every second, on the same connection): reads are answered meanwhile and
    the connection outlives the call."""
    plant = SimulatedPlant(load_description(), time_scale="5")
    app = create_control_app(plant)
    opcua = serve_opcua(app, plant, port=free_port())
    rest = ServerThread(app, name="plant control services").start()

    async def go() -> tuple[list[bool], Any, float]:
        client = Client(opcua.endpoint)  # watchdog_intervall 1 s, as uacall's
        async with client:
            ns = await client.get_namespace_index(opcua.namespace_uri)
            painter = await child(client, ns, "painting_1")
            busy = await child(client, ns, "painting_1", "busy")
            call = asyncio.ensure_future(painter.call_method(f"{ns}:select_color", "long-1",
                                                             "red"))
            seen: list[bool] = []
            started = asyncio.get_running_loop().time()
            while not call.done():
                seen.append(bool(await busy.read_value()))
                await asyncio.sleep(0.2)
            answer = json.loads(await call)
            took = asyncio.get_running_loop().time() - started
            assert await (await child(client, ns, "painting_1", "vars", "color")
                          ).read_value() == "red"
            return seen, answer, took

    try:
        seen, answer, took = asyncio.run(go())
    finally:
        rest.stop()
    assert answer["ok"] is True and took >= 1.5
    assert len(seen) >= 5 and True in seen  # read while the call ran, on its connection


def test_a_huge_refused_value_is_not_echoed(served: Served) -> None:
    """A 60 KiB colour is refused; the reason quotes an excerpt, not the whole value (it goes
    to last_error, the event log and every event subscriber)."""
    async def work(client: Client, ns: int) -> str:
        with pytest.raises(ua.UaStatusCodeError):
            await call(client, ns, "painting_1", "select_color", "huge-1", "x" * 60_000)
        return str(await value(client, ns, "painting_1", "last_error"))

    reason = with_client(served, work)
    assert "is not one of" in reason and len(reason) < 1_000
    refused = [e for e in served.plant.events.since(0) if e.kind == "refused"]
    assert refused and len(refused[-1].message) < 1_000


def test_a_refused_argument_is_marked_where_it_is(served: Served) -> None:
    """A generic client sees which field is wrong: the argument at fault has its own status
    (BadTypeMismatch, BadOutOfRange); too many arguments is BadTooManyArguments."""
    async def work(client: Client, ns: int) -> list[tuple[str, list[str]]]:
        out = []
        for args in (["mark-1", ua.Variant("3000", ua.VariantType.String)],
                     ["mark-2", ua.Variant(10**6, ua.VariantType.Int64)],
                     ["mark-3", ua.Variant(3000, ua.VariantType.Int64), "extra"]):
            request = ua.CallMethodRequest()
            request.ObjectId = ua.NodeId.from_string(f"ns={ns};s=cnc_1")
            request.MethodId = ua.NodeId.from_string(f"ns={ns};s=cnc_1.start_spindle")
            request.InputArguments = [a if isinstance(a, ua.Variant) else ua.Variant(a)
                                      for a in args]
            [result] = await client.uaclient.call([request])  # the whole result, unchecked
            out.append((result.StatusCode.name, [r.name for r in result.InputArgumentResults]))
        return out

    wrong_type, out_of_range, too_many = with_client(served, work)
    assert wrong_type == ("BadInvalidArgument", ["Good", "BadTypeMismatch"])
    assert out_of_range == ("BadInvalidArgument", ["Good", "BadOutOfRange"])
    assert too_many[0] == "BadTooManyArguments"


def test_a_number_that_is_not_finite_is_marked_out_of_range(served: Served) -> None:
    """NaN and Inf were refused with every argument Good (an engineer's trial): the
    argument at fault is BadOutOfRange, as docs/opcua.md says."""
    async def work(client: Client, ns: int) -> list[tuple[str, list[str]]]:
        out = []
        for n, number in enumerate((math.nan, math.inf)):
            request = ua.CallMethodRequest()
            request.ObjectId = ua.NodeId.from_string(f"ns={ns};s=cnc_1")
            request.MethodId = ua.NodeId.from_string(f"ns={ns};s=cnc_1.drill")
            request.InputArguments = [ua.Variant(f"nan-{n}"),
                                      ua.Variant(number, ua.VariantType.Double)]
            [result] = await client.uaclient.call([request])
            out.append((result.StatusCode.name, [r.name for r in result.InputArgumentResults]))
        return out

    assert with_client(served, work) == [("BadInvalidArgument", ["Good", "BadOutOfRange"])] * 2


def test_an_oversized_call_is_refused_under_its_request_id(served: Served) -> None:
    """The size check ran before the request id was read: last_error said request_id null,
    so a client could not find its own refusal."""
    async def work(client: Client, ns: int) -> str:
        with pytest.raises(ua.UaStatusCodeError):
            await call(client, ns, "painting_1", "select_color", "big-call-1", "x" * 70_000)
        return str(await value(client, ns, "painting_1", "last_error"))

    error = json.loads(with_client(served, work))
    assert error["request_id"] == "big-call-1" and "larger than" in error["error"]["message"]
