"""``flexprod mcp`` over stdio, started by the SDK's own stdio client as an MCP host starts it:
with a running MES (plan, submit, a person approves, follow to done; a wrong token refused,
with the reason) and on its own (it starts the whole system; ``--approve auto``)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import anyio
import pytest
from tests.mcp_server.mcp_helpers import (
    OPERATOR,
    TASK,
    approve,
    error_of,
    result_of,
    running_stack,
    stdio_session,
)

from flexprod.stack import Stack


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with running_stack(tmp_path_factory.mktemp("mcp")) as stack:
        yield stack


def test_an_operator_plans_submits_and_a_person_approves(stack: Stack, tmp_path: Path) -> None:
    assert stack.urls is not None
    audit = tmp_path / "audit.jsonl"

    async def go() -> None:
        args = ["--mes", stack.urls.mes_url, "--audit", str(audit)]  # type: ignore[union-attr]
        async with stdio_session(args, {"FLEXPROD_TOKEN": OPERATOR},
                                 tmp_path / "stderr.txt") as session:
            names = {t.name for t in (await session.list_tools()).tools}
            assert {"plan", "submit", "order_status"} <= names and "approve" not in names
            plan = result_of(await session.call_tool("plan", {"task": TASK}))
            assert plan["outcome"] == "planned"
            made = result_of(await session.call_tool("submit", {"task": TASK}))
            assert made["state"] == "awaiting_approval"
            assert made["requested_by"] == "olga (operator)"
            approve(stack, made["id"])
            done = result_of(await session.call_tool(
                "order_status", {"order_id": made["id"], "wait_s": 60}))
            assert done["state"] == "done", done
            assert done["approved_by"] == "ann (admin)"

    anyio.run(go)
    trail = [json.loads(line) for line in audit.read_text().splitlines()]
    assert [r["tool"] for r in trail] == ["plan", "submit", "order_status"]
    assert {r["by"] for r in trail} == {"olga (operator)"}
    assert trail[1]["args"]["task"] == TASK and trail[1]["outcome"] == "awaiting_approval"


def test_a_wrong_token_is_refused_with_the_reason(stack: Stack, tmp_path: Path) -> None:
    assert stack.urls is not None

    async def go() -> tuple[str, str]:
        async with stdio_session(["--mes", stack.urls.mes_url],  # type: ignore[union-attr]
                                 {"FLEXPROD_TOKEN": "a-wrong-token-0000000000"},
                                 tmp_path / "stderr.txt") as session:
            return (error_of(await session.call_tool("plan", {"task": TASK})),
                    error_of(await session.call_tool("submit", {"task": TASK})))

    plan, submit = anyio.run(go)
    for refused in (plan, submit):
        assert "401" in refused and "not valid" in refused
    assert all(o["state"] != "received" for o in stack.mes.store.orders(None))  # type: ignore[union-attr]


def test_on_its_own_it_starts_the_system_and_runs_an_order(tmp_path: Path) -> None:
    async def go() -> dict[str, object]:
        args = ["--approve", "auto", "--time-scale", "instant"]
        async with stdio_session(args, {}, tmp_path / "stderr.txt") as session:
            overview = result_of(await session.call_tool("overview", {}))
            assert overview["stock"]
            made = result_of(await session.call_tool("submit", {"task": TASK}))
            return result_of(await session.call_tool(
                "order_status", {"order_id": made["id"], "wait_s": 60}))

    done = anyio.run(go)
    assert done["state"] == "done", done
    log = (tmp_path / "stderr.txt").read_text()
    assert "MES http://127.0.0.1:" in log and "approve" in log


def test_a_host_that_goes_away_ends_the_session_quietly() -> None:
    """A host that quits or is killed closes the pipes: the server printed a 60-line
    exception group (BrokenPipeError in the SDK's writer) and exited 1."""
    import subprocess
    import sys

    from flexprod.stack import free_port

    server = subprocess.Popen(
        [sys.executable, "-m", "flexprod", "mcp", "--mes", f"http://127.0.0.1:{free_port()}"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert server.stdin is not None and server.stdout is not None
    hello = {"jsonrpc": "2.0", "id": 1, "method": "initialize", "params": {
        "protocolVersion": "2025-06-18", "capabilities": {},
        "clientInfo": {"name": "a host", "version": "1"}}}
    server.stdin.write((json.dumps(hello) + "\n").encode())
    server.stdin.flush()
    assert json.loads(server.stdout.readline())["id"] == 1
    server.stdout.close()  # the host is gone: the answer to its next request has nowhere to go
    for message in ({"jsonrpc": "2.0", "method": "notifications/initialized"},
                    {"jsonrpc": "2.0", "id": 2, "method": "tools/list"}):
        server.stdin.write((json.dumps(message) + "\n").encode())
    server.stdin.flush()
    anyio.run(anyio.sleep, 1.0)
    server.stdin.close()
    assert server.wait(timeout=30) == 0
    err = server.stderr.read().decode() if server.stderr else ""
    assert "Traceback" not in err and "BrokenPipe" not in err, err[-2000:]
    assert "the host closed the connection" in err
