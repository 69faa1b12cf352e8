"""Fault injection: make a named functionality of a module fail, hang or misread.

Modes (a fault applies to one ``(module, functionality)``; ``count`` limits how often):

- ``once``: the next call fails (retrying may work: ``retryable``).
- ``always``: every call fails until the fault is removed (retrying as it is will not help).
- ``timeout``: the call hangs for ``after_s`` plant seconds, then fails (retryable).
- ``misread``: the call runs its duration but its sensor reports a garbled reading; the
  effect is not applied and the call fails (retryable).

``once``, ``timeout`` and ``misread`` strike one call unless ``count`` says otherwise
(they are transient, so a retry may work); ``always`` strikes until removed.

A fault never changes the plant state. Faults are checked after parameters and
preconditions: a call the plant would refuse anyway is refused, not faulted.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["MAX_TIMEOUT_S", "Fault", "FaultInjector", "FaultMode", "FaultSpec"]

FaultMode = Literal["once", "always", "timeout", "misread"]

#: the longest a ``timeout`` fault may hang a call (a plant day, in plant seconds)
MAX_TIMEOUT_S = 86_400.0

_DEFAULT_RETRYABLE: dict[str, bool] = {"once": True, "always": False, "timeout": True,
                                       "misread": True}
_DEFAULT_TEXT: dict[str, str] = {
    "once": "injected failure",
    "always": "injected permanent failure",
    "timeout": "no answer from the module, timed out",
    "misread": "sensor misread",
}


class FaultSpec(BaseModel):
    """What to inject (the body of ``POST /faults``)."""

    model_config = ConfigDict(extra="forbid")

    module: str
    functionality: str
    mode: FaultMode = "once"
    # finite and bounded: an infinite hang would put the plant clock at infinity for good
    after_s: float = Field(default=30.0, ge=0, le=MAX_TIMEOUT_S, allow_inf_nan=False,
                           description="timeout: how long the call hangs (plant seconds)")
    count: int | None = Field(default=None, ge=1,
                              description="how many calls it hits (always: unlimited, others: 1)")
    message: str = ""
    retryable: bool | None = None  # default from the mode


@dataclass
class Fault:
    """An injected fault with its id and how often it has struck."""

    id: str
    spec: FaultSpec
    hits: int = 0

    @property
    def remaining(self) -> int | None:
        limit = self.spec.count if self.spec.count is not None else (
            None if self.spec.mode == "always" else 1)
        return None if limit is None else max(limit - self.hits, 0)

    @property
    def retryable(self) -> bool:
        if self.spec.retryable is not None:
            return self.spec.retryable
        return _DEFAULT_RETRYABLE[self.spec.mode]

    @property
    def reason(self) -> str:
        return self.spec.message or _DEFAULT_TEXT[self.spec.mode]

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, **self.spec.model_dump(), "hits": self.hits,
                "remaining": self.remaining, "effective_retryable": self.retryable}


class FaultInjector:
    """The set of active faults; :meth:`strike` is asked before every call is carried out."""

    def __init__(self) -> None:
        self._faults: dict[str, Fault] = {}
        self._ids = itertools.count(1)

    def add(self, spec: FaultSpec) -> Fault:
        fault = Fault(id=f"fault-{next(self._ids)}", spec=spec)
        self._faults[fault.id] = fault
        return fault

    def list(self) -> list[Fault]:
        return list(self._faults.values())

    def remove(self, fault_id: str) -> Fault | None:
        return self._faults.pop(fault_id, None)

    def clear(self) -> int:
        n = len(self._faults)
        self._faults.clear()
        return n

    def strike(self, module: str, functionality: str) -> Fault | None:
        """The fault that hits this call (counted, and dropped when used up), or ``None``."""
        for fault in list(self._faults.values()):
            spec = fault.spec
            if spec.module != module or spec.functionality != functionality:
                continue
            fault.hits += 1
            if fault.remaining == 0:
                del self._faults[fault.id]
            return fault
        return None
