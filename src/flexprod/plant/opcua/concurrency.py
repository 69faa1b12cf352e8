"""A long functionality call must not hold up the rest of its connection.

asyncua's server answers the requests of one connection one after another, so while a
drilling call runs (seconds in a real-time plant) the client's keep-alive read on the same
connection waits behind it, and asyncua's own client gives the connection up after a second.
OPC UA matches answers to requests by their handle, so a server may answer out of order:
here a method call (CallRequest) runs as a task of its own while the connection's other
requests go on. Everything else keeps asyncua's order; the plant's module lock still runs
one call per module at a time.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine
from typing import Any

from asyncua import Server, ua
from asyncua.ua.ua_binary import nodeid_from_binary

__all__ = ["answer_calls_concurrently"]

_CALL = ua.NodeId(ua.Int32(ua.ObjectIds.CallRequest_Encoding_DefaultBinary))
_Process = Callable[[Any, Any], Coroutine[Any, Any, bool]]


class _Connections(list[Any]):
    """asyncua's list of a server's connections: each one added gets its calls run apart."""

    def __init__(self, tasks: set[asyncio.Task[bool]]) -> None:
        super().__init__()
        self.tasks = tasks

    def append(self, protocol: Any) -> None:
        processor = getattr(protocol, "processor", None)
        if processor is not None:
            processor.process_message = _apart(processor.process_message, self.tasks)
        super().append(protocol)


def _apart(process: _Process, tasks: set[asyncio.Task[bool]]) -> _Process:
    async def process_message(seqhdr: Any, body: Any) -> bool:
        if nodeid_from_binary(body.copy()) != _CALL:
            return await process(seqhdr, body)
        task = asyncio.create_task(process(seqhdr, body), name="flexprod-opcua-call")
        tasks.add(task)  # kept until done: a task nobody holds may be collected
        task.add_done_callback(tasks.discard)
        return True

    return process_message


def answer_calls_concurrently(server: Server) -> set[asyncio.Task[bool]]:
    """From now on, method calls on ``server``'s new connections run beside their other
    requests; the calls in flight (to wait for at shutdown)."""
    tasks: set[asyncio.Task[bool]] = set()
    binary = server.bserver
    if binary is None:
        raise RuntimeError("the OPC UA server is not started")
    connections = _Connections(tasks)
    connections.extend(binary.clients)
    binary.clients = connections
    return tasks
