"""The MCP server's audit trail: every tool call, who made it, with what, how it ended.

The MES records who ordered, approved or cancelled what; this records what an agent host
asked for, including what was refused and what only read. Each record is a log line on the
``flexprod.audit`` logger (stderr: stdout is the MCP channel over stdio) and, with a file,
one JSON line appended to it.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from pathlib import Path
from typing import Any, Protocol

__all__ = ["Audit"]

log = logging.getLogger("flexprod.audit")
_CLIP = 300  # a task may be long; the trail keeps its start


class _Named(Protocol):
    @property
    def who(self) -> str | None: ...


def _clipped(value: Any) -> Any:
    if isinstance(value, str) and len(value) > _CLIP:
        return value[:_CLIP] + "…"
    if isinstance(value, dict):
        return {k: _clipped(v) for k, v in value.items()}
    return value


class Audit:
    """Where tool calls are recorded; ``path``: a JSON-lines file (appended to)."""

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self._lock = threading.Lock()
        self.records: list[dict[str, Any]] = []  # this process's, newest last (bounded)

    def record(self, tool: str, caller: _Named, args: dict[str, Any], outcome: str,
               detail: str | None = None) -> dict[str, Any]:
        entry = {"time": round(time.time(), 3), "tool": tool, "by": caller.who,
                 "args": _clipped({k: v for k, v in args.items() if v is not None}),
                 "outcome": outcome, **({"detail": detail[:_CLIP]} if detail else {})}
        log.info("mcp %s by %s: %s%s", tool, caller.who or "?", outcome,
                 f" ({detail[:_CLIP]!r})" if detail else "")
        with self._lock:
            self.records = [*self.records[-999:], entry]
            if self.path is not None:
                with self.path.open("a", encoding="utf-8") as out:
                    out.write(json.dumps(entry, ensure_ascii=False) + "\n")
        return entry
