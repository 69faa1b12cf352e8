"""The MCP server over streamable HTTP with the SDK's own client: list the tools, plan,
submit, a person approves, follow to done; a refused task says why; no token, a wrong token
and a viewer's submit are refused; every call is in the audit trail."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import anyio
import httpx
import pytest
from mcp.shared.exceptions import MCPError
from tests.mcp_server.mcp_helpers import (
    ADMIN,
    REQUESTER,
    TASK,
    VIEWER,
    approve,
    error_of,
    http_session,
    mcp_over_http,
    result_of,
    running_stack,
)

from flexprod.mcp_server.audit import Audit
from flexprod.stack import Stack

TOOLS = {"overview", "understand", "plan", "submit", "order_status", "plant_state", "events"}


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with running_stack(tmp_path_factory.mktemp("mcp")) as stack:
        yield stack


def _run(fn: Any, *args: Any) -> Any:
    return anyio.run(fn, *args)


def test_plan_submit_approve_follow_to_done(stack: Stack) -> None:
    audit = Audit()

    async def go(url: str) -> None:
        async with http_session(url, ADMIN) as session:
            tools = {t.name: t for t in (await session.list_tools()).tools}
            assert set(tools) == TOOLS
            for tool in tools.values():  # no tool takes a URL
                assert not any("url" in p.lower() for p in tool.input_schema.get(
                    "properties", {})), tool.name
            plan = result_of(await session.call_tool("plan", {"task": TASK}))
            assert plan["outcome"] == "planned"
            steps = [s["skill"] for s in plan["plans"][0]["steps"]]
            assert steps[0] == "S1" and steps[-1] == "S2" and "M1" in steps
            made = result_of(await session.call_tool("submit", {"task": TASK}))
            assert made["state"] == "awaiting_approval", made
            assert [s["skill"] for s in made["steps"]] == steps
            assert "approval" in made["next"]
            calls_before = _plant_calls(stack)
            await anyio.sleep(0.3)  # waiting: nothing reaches the plant
            assert _plant_calls(stack) == calls_before
            approve(stack, made["id"])
            done = result_of(await session.call_tool(
                "order_status", {"order_id": made["id"], "wait_s": 60}))
            assert done["state"] == "done", done
            assert done["approved_by"] and done["requested_by"]
            product = done["summary"]["products"][0]
            assert "drilled" in product["features"] and product["material"] == "steel"
            events = result_of(await session.call_tool("events", {"order_id": made["id"]}))
            kinds = [e["kind"] for e in events["events"]]
            assert kinds.index("approved") < kinds.index("done")
            plant_log = result_of(await session.call_tool("events", {"last": 50}))
            control = stack.urls.control_url  # type: ignore[union-attr]
            for answer in (plan, made, done, events, plant_log):  # nothing the host could call
                assert control not in repr(answer), answer

    with mcp_over_http(stack, audit=audit) as url:
        _run(go, url)
    tools = [r["tool"] for r in audit.records]
    assert tools[:2] == ["plan", "submit"] and "order_status" in tools
    assert all(r["by"] == "ann (admin)" for r in audit.records)


def _plant_calls(stack: Stack) -> int:
    return sum(1 for e in stack.plant.events.since(0) if e.kind == "call")


def test_a_refused_task_returns_its_reason(stack: Stack) -> None:
    async def go(url: str) -> None:
        async with http_session(url, ADMIN) as session:
            plan = result_of(await session.call_tool(
                "plan", {"task": "produce a titanium sheet with a hole"}))
            assert plan["outcome"] == "refused" and "titanium" in plan["reason"]
            understood = result_of(await session.call_tool("understand", {"task": TASK}))
            assert understood["order"]["products"][0]["material"] == "steel"
            made = result_of(await session.call_tool(
                "submit", {"task": "produce a titanium sheet with a hole"}))
            assert made["state"] == "refused" and "titanium" in made["reason"]
            both = error_of(await session.call_tool("plan", {"task": TASK, "order": {}}))
            assert "either" in both

    with mcp_over_http(stack) as url:
        _run(go, url)


def test_overview_and_plant_state_name_no_url(stack: Stack) -> None:
    async def go(url: str) -> tuple[dict[str, Any], dict[str, Any]]:
        async with http_session(url, ADMIN) as session:
            return (result_of(await session.call_tool("overview", {})),
                    result_of(await session.call_tool("plant_state", {})))

    with mcp_over_http(stack) as url:
        overview, state = _run(go, url)
    assert {m["id"] for m in overview["modules"]} >= {"storage_1", "cnc_1", "robotino_7"}
    assert "steel" in [m["name"] for m in overview["materials"]]
    assert any(w["at"].startswith("storage_1/") for w in overview["stock"])
    assert set(state["modules"]) == {m["id"] for m in overview["modules"]}
    assert "http" not in repr(overview) and "http" not in repr(state)


def test_with_the_plant_down_no_answer_names_its_address(tmp_path: Any) -> None:
    """Found by an engineer's trial: with the plant's control services down, overview,
    plant_state, plan and events said "cannot read the plant's events at http://…"."""
    async def go(url: str) -> list[str]:
        async with http_session(url, ADMIN) as session:
            answers = [error_of(await session.call_tool(tool, args)) for tool, args in (
                ("overview", {}), ("plant_state", {}), ("events", {"last": 5}))]
            planned = await session.call_tool("plan", {"task": TASK})
            return [*answers, " ".join(getattr(c, "text", "") for c in planned.content)]

    with running_stack(tmp_path) as down:
        assert down.urls is not None
        control = down.urls.control_url
        down._servers[0].stop()  # the plant's control services
        with mcp_over_http(down) as url:
            answers = _run(go, url)
    for text in answers:
        assert control not in text and "127.0.0.1:" + control.rsplit(":", 1)[1] not in text
    assert any("<plant>" in text for text in answers), answers


def test_resources_and_prompts(stack: Stack) -> None:
    async def go(url: str) -> None:
        async with http_session(url, ADMIN) as session:
            listed = (await session.list_resources()).resources
            uris = [str(r.uri) for r in listed]
            shells = [u for u in uris if u.startswith("flexprod://aas/shells/")]
            index = json.loads((await session.read_resource("flexprod://aas/index"))
                               .contents[0].text)
            assert sorted(shells) == sorted(i["uri"] for i in index if i["kind"] == "shell")
            assert len(shells) > len(stack.description.modules)  # plant, modules, components
            sub = next(u for u in uris if u.startswith("flexprod://aas/submodels/"))
            read = await session.read_resource(sub)
            assert '"modelType": "Submodel"' in read.contents[0].text
            manager = await session.get_prompt("manager", {"task": TASK})
            assert TASK in manager.messages[0].content.text
            operator = await session.get_prompt("operator", {"module": "cnc_1",
                                                             "skill": "M1"})
            text = operator.messages[0].content.text
            # the agent host sees what to call, never where: no control service's address
            assert "<plant>/cnc_1/functionalities/drill" in text
            texts = [text, manager.messages[0].content.text]
            for uri in uris:
                texts.append((await session.read_resource(uri)).contents[0].text)
            control = stack.urls.control_url  # type: ignore[union-attr]
            assert not [t for t in texts if control in t]
            assert any("<plant>/cnc_1/status" in t for t in texts)
            with pytest.raises(MCPError, match="no skill 'X9' on module 'cnc_1'"):
                await session.get_prompt("operator", {"module": "cnc_1", "skill": "X9"})
            with pytest.raises(MCPError, match="not a number JSON allows"):
                await session.get_prompt("operator", {"module": "cnc_1", "skill": "M1",
                                                      "params": '{"rpm": NaN}'})
            shell = shells[0].removeprefix("flexprod://aas/shells/")
            for trick in (f"{shell}%2F..", f"{shell}%3Flevel%3Dcore", f"{shell}%23x"):
                with pytest.raises(MCPError, match="not an AAS id"):
                    await session.read_resource(f"flexprod://aas/shells/{trick}")

    with mcp_over_http(stack) as url:
        _run(go, url)


def test_no_token_or_a_wrong_one_is_refused_and_a_viewer_cannot_order(stack: Stack) -> None:
    with mcp_over_http(stack) as url:
        for token in (None, "not-a-valid-token-000000"):
            resp = httpx.post(url, json={"jsonrpc": "2.0", "id": 1, "method": "tools/list"},
                              headers={"Accept": "application/json, text/event-stream"}
                              | ({"Authorization": f"Bearer {token}"} if token else {}))
            assert resp.status_code == 401, resp.text
            assert "token" in resp.json()["error"]["message"]
        with pytest.raises(BaseException):  # noqa: B017 - the SDK's client gives up
            _run(_list_tools, url, "not-a-valid-token-000000")

        async def as_viewer(url: str) -> str:
            async with http_session(url, VIEWER) as session:
                state = result_of(await session.call_tool("plant_state", {}))
                assert state["modules"]
                return error_of(await session.call_tool("submit", {"task": TASK}))

        refused = _run(as_viewer, url)
    # the MCP server let the viewer in; the MES refused the order, with its reason
    assert "403" in refused and "viewer" in refused, refused


async def _list_tools(url: str, token: str) -> None:
    async with http_session(url, token) as session:
        await session.list_tools()


def test_a_requesters_order_waits_for_a_person_even_on_an_auto_server(stack: Stack) -> None:
    audit = Audit()

    async def go(url: str) -> dict[str, Any]:
        async with http_session(url, REQUESTER) as session:
            made = result_of(await session.call_tool("submit", {"task": TASK}))
            refused = result_of(await session.call_tool(
                "submit", {"task": "produce a titanium sheet with a hole"}))
            assert refused["state"] == "refused"
            return made

    with mcp_over_http(stack, approval="auto", audit=audit) as url:
        made = _run(go, url)
    assert made["state"] == "awaiting_approval" and made["requested_by"] == "claude (requester)"
    submits = [r for r in audit.records if r["tool"] == "submit"]
    assert submits[0]["outcome"] == "awaiting_approval"
    assert submits[0]["detail"] == f"order {made['id']}"
    assert submits[1]["outcome"] == "refused" and "titanium" in submits[1]["detail"]
    approve(stack, made["id"])  # a person lets it run (and the stock is free again after)


def test_a_session_belongs_to_the_token_that_opened_it(stack: Stack) -> None:
    hello = {"jsonrpc": "2.0", "id": 1, "method": "initialize", "params": {
        "protocolVersion": "2025-06-18", "capabilities": {},
        "clientInfo": {"name": "test", "version": "1"}}}
    accept = {"Accept": "application/json, text/event-stream"}
    with mcp_over_http(stack) as url:
        opened = httpx.post(url, json=hello, headers=accept | {
            "Authorization": f"Bearer {ADMIN}"})
        assert opened.status_code == 200, opened.text
        session = opened.headers["mcp-session-id"]
        other = {"Authorization": f"Bearer {VIEWER}", "mcp-session-id": session}
        listed = httpx.post(url, json={"jsonrpc": "2.0", "id": 2, "method": "tools/list"},
                            headers=accept | other)
        assert listed.status_code == 404 and "session" in listed.text
        assert httpx.delete(url, headers=other).status_code == 404
        own = httpx.delete(url, headers={"Authorization": f"Bearer {ADMIN}",
                                         "mcp-session-id": session})
        assert own.status_code == 200


def test_http_with_tokens_but_no_own_token_says_which_is_missing(tmp_path: Any) -> None:
    """`flexprod mcp --http --mes URL --tokens FILE` said the MES does not accept "this
    server's token (FLEXPROD_TOKEN)" when no FLEXPROD_TOKEN was set at all."""
    import os
    import subprocess
    import sys

    from flexprod.stack import free_port

    with running_stack(tmp_path) as stack:
        assert stack.urls is not None
        env = {k: v for k, v in os.environ.items() if k != "FLEXPROD_TOKEN"}
        done = subprocess.run(
            [sys.executable, "-m", "flexprod", "mcp", "--http", "--port", str(free_port()),
             "--mes", stack.urls.mes_url, "--tokens", str(tmp_path / "tokens.yaml")],
            capture_output=True, text=True, timeout=60, env=env)
        assert done.returncode == 1, done.stderr
        assert "needs a token of its own" in " ".join(done.stderr.split())
        env["FLEXPROD_TOKEN"] = "not-a-token-of-that-mes"
        done = subprocess.run(
            [sys.executable, "-m", "flexprod", "mcp", "--http", "--port", str(free_port()),
             "--mes", stack.urls.mes_url, "--tokens", str(tmp_path / "tokens.yaml")],
            capture_output=True, text=True, timeout=60, env=env)
        assert done.returncode == 1 and "does not accept" in " ".join(done.stderr.split())
