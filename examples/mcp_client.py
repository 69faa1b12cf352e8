"""Plan, submit and follow an order through flexprod's MCP server, as an agent host does.

The official SDK's stdio client starts ``flexprod mcp --mes URL``, plans a task, submits it,
waits for a person's approval and follows the order to its end.

    flexprod serve --time-scale 100 &          # the system (MES at http://127.0.0.1:5030)
    python examples/mcp_client.py "produce a steel sheet with a hole"
    flexprod approve 1                         # in another terminal: the person approves

``--approve`` approves it from here instead, through the MES's API with your own token (the
MCP server has no approve tool: a host's model must not approve its own orders).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import anyio
import httpx
from mcp.client.session import ClientSession
from mcp.client.stdio import StdioServerParameters, stdio_client

from flexprod.security.client import BearerAuth


class Refused(Exception):
    """A tool answered with an error (the MES is down, the token is refused, …)."""


def _answer(result: Any) -> dict[str, Any]:
    text = " ".join(getattr(c, "text", "") for c in result.content)
    if result.is_error:
        raise Refused(text)
    return dict(result.structured_content or json.loads(text))


async def main(task: str, mes: str, approve: bool) -> int:
    params = StdioServerParameters(command=sys.executable,
                                   args=["-m", "flexprod", "mcp", "--mes", mes])
    async with stdio_client(params) as (read, write), ClientSession(read, write) as session:
        try:  # inside the session: an error leaving it would come out as an exception group
            return await _follow(session, task, mes, approve)
        except (Refused, httpx.HTTPError) as exc:
            print(f"refused: {exc}", file=sys.stderr)
            return 1


async def _follow(session: ClientSession, task: str, mes: str, approve: bool) -> int:
    """Plan, submit, (approve,) follow: 0 done, 2 refused plan, 3 not done."""
    await session.initialize()
    tools = [t.name for t in (await session.list_tools()).tools]
    print("tools:", ", ".join(tools))
    plan = _answer(await session.call_tool("plan", {"task": task}))
    if plan["outcome"] != "planned":
        print("refused:", plan["reason"])
        return 2
    for p in plan["plans"]:
        chain = " – ".join(f"({s['skill']} on {s['module']})" for s in p["steps"])
        print(f"plan for {p['workpiece']}: {chain}")
    order = _answer(await session.call_tool("submit", {"task": task}))
    print(f"order {order['id']}: {order['state']}")
    if order["state"] == "awaiting_approval":
        if approve:
            resp = httpx.post(f"{mes}/orders/{order['id']}/approve", auth=BearerAuth(),
                              timeout=30)
            resp.raise_for_status()
            print(f"order {order['id']}: approved by {resp.json()['approved_by']}")
        else:
            print(f"waiting for approval: flexprod approve {order['id']} --mes {mes}")
    done = _answer(await session.call_tool("order_status",
                                           {"order_id": order["id"], "wait_s": 600}))
    print(f"order {done['id']}: {done['state']}" + (f" ({done['reason']})"
                                                   if done.get("reason") else ""))
    for product in (done.get("summary") or {}).get("products", []):
        print("product:", json.dumps(product))
    return 0 if done["state"] == "done" else 3


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", default="produce a steel sheet with a hole")
    parser.add_argument("--mes", default="http://127.0.0.1:5030")
    parser.add_argument("--approve", action="store_true",
                        help="approve the order from here (as you, through the MES's API)")
    args = parser.parse_args()
    sys.exit(anyio.run(main, args.task, args.mes, args.approve))
