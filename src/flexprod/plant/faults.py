"""Fault injection: the disturbances of a real plant, as data (``POST /faults``).

A fault applies to one ``(module, functionality)``, or to a whole module (``functionality``
left out) for the module-wide modes. ``count`` limits how often it strikes.

Transient faults of the machine's communication (they change nothing):

- ``once``: the next call fails (retrying may work: ``retryable``).
- ``always``: every call fails until the fault is removed (retrying as it is will not help).
- ``timeout``: the call hangs for ``after_s`` plant seconds, then fails (retryable).
- ``misread``: the call runs its duration but its sensor reports a garbled reading; the
  effect is not applied and the call fails (retryable).

Disturbances of production (the recovery policies of the twin are keyed by their ``cause``):

- ``defect``: a check (the quality test) runs and finds a defect in ``feature`` (default: the
  feature the workpiece gained last); the workpiece loses that feature (it is not as specified
  and must be made again) and the check is not passed. Cause ``quality_defect``.
- ``faulty_material``: a check (the raw-material check) rejects the workpiece: it is marked
  ``rejected`` and is never stock again. Cause ``faulty_material``.
- ``broken_tool``: the functionality's tool is broken: every call of it fails until the fault
  is removed (the module's other functionalities still work). Cause ``broken_tool``.
- ``offline``: the whole module is down for maintenance: every call fails, until the fault
  is removed or, with ``for_s``, for that many plant seconds from now (then retryable, with
  the time it will be back). Cause ``offline``.
- ``recharge``: the module (a robot) must recharge: the next call finds it empty, it charges
  for ``for_s`` plant seconds, and calls until then fail (retryable, with the time it will be
  back). Cause ``recharge``.

``defect`` and ``faulty_material`` change the workpiece (that is what they are); every other
mode never changes the plant state. Faults are checked after parameters and preconditions: a
call the plant would refuse anyway is refused, not faulted.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = ["CAUSES", "MAX_TIMEOUT_S", "MODULE_MODES", "Fault", "FaultInjector", "FaultMode",
           "FaultSpec"]

FaultMode = Literal["once", "always", "timeout", "misread", "defect", "faulty_material",
                    "broken_tool", "offline", "recharge"]

#: modes that strike a whole module (``functionality`` may be left out)
MODULE_MODES: frozenset[str] = frozenset({"offline", "recharge"})
#: modes that strike until removed (or until their window ends)
_LASTING = frozenset({"always", "broken_tool", "offline", "recharge"})

#: the longest a ``timeout`` fault may hang a call (a plant day, in plant seconds)
MAX_TIMEOUT_S = 86_400.0

_DEFAULT_RETRYABLE: dict[str, bool] = {"once": True, "always": False, "timeout": True,
                                       "misread": True, "defect": False,
                                       "faulty_material": False, "broken_tool": False,
                                       "offline": False, "recharge": True}
_DEFAULT_TEXT: dict[str, str] = {
    "once": "injected failure",
    "always": "injected permanent failure",
    "timeout": "no answer from the module, timed out",
    "misread": "sensor misread",
    "defect": "the check found a defect",
    "faulty_material": "the material is faulty and was rejected",
    "broken_tool": "the tool is broken",
    "offline": "the module is offline for maintenance",
    "recharge": "the battery is empty; the robot is recharging",
}
#: the cause a mode reports (what the recovery policies are keyed by)
CAUSES: dict[str, str] = {"once": "transient", "always": "fault", "timeout": "transient",
                          "misread": "transient", "defect": "quality_defect",
                          "faulty_material": "faulty_material", "broken_tool": "broken_tool",
                          "offline": "offline", "recharge": "recharge"}


class FaultSpec(BaseModel):
    """What to inject (the body of ``POST /faults``)."""

    model_config = ConfigDict(extra="forbid")

    module: str
    functionality: str | None = Field(
        default=None, description="the functionality it strikes (offline/recharge: any)")
    mode: FaultMode = "once"
    # finite and bounded: an infinite hang would put the plant clock at infinity for good
    after_s: float = Field(default=30.0, ge=0, le=MAX_TIMEOUT_S, allow_inf_nan=False,
                           description="timeout: how long the call hangs (plant seconds)")
    count: int | None = Field(default=None, ge=1,
                              description="how many calls it hits (always: unlimited, others: 1)")
    for_s: float | None = Field(
        default=None, gt=0, le=MAX_TIMEOUT_S, allow_inf_nan=False,
        description="offline: how long (plant seconds; none: until removed); recharge: how "
                    "long the charge takes (default 60)")
    feature: str | None = Field(default=None,
                                description="defect: the feature found defective")
    message: str = ""
    retryable: bool | None = None  # default from the mode

    @model_validator(mode="after")
    def _fits_mode(self) -> FaultSpec:
        if self.functionality is None and self.mode not in MODULE_MODES:
            raise ValueError(f"mode {self.mode!r} needs a functionality (only "
                             f"{' and '.join(sorted(MODULE_MODES))} strike a whole module)")
        if self.feature is not None and self.mode != "defect":
            raise ValueError("'feature' is for mode 'defect' only")
        if self.for_s is not None and self.mode not in MODULE_MODES:
            raise ValueError("'for_s' is for modes 'offline' and 'recharge' only")
        return self


@dataclass
class Fault:
    """An injected fault with its id and how often it has struck."""

    id: str
    spec: FaultSpec
    hits: int = 0
    until_s: float | None = None  # offline/recharge: the plant time the module is back

    @property
    def remaining(self) -> int | None:
        limit = self.spec.count if self.spec.count is not None else (
            None if self.spec.mode in _LASTING else 1)
        return None if limit is None else max(limit - self.hits, 0)

    @property
    def cause(self) -> str:
        """What the recovery policies see; a transient mode made non-retryable is a fault."""
        cause = CAUSES[self.spec.mode]
        return "fault" if cause == "transient" and not self.retryable else cause

    @property
    def windowed(self) -> bool:
        """Whether it lasts a time window (then it ends by itself and a retry may work)."""
        return self.spec.mode == "recharge" or (self.spec.mode == "offline"
                                                 and self.spec.for_s is not None)

    @property
    def retryable(self) -> bool:
        if self.spec.retryable is not None:
            return self.spec.retryable
        return self.windowed or _DEFAULT_RETRYABLE[self.spec.mode]

    @property
    def lasting(self) -> bool:
        """Whether the module reports it in its status (a real machine would show it)."""
        return self.spec.mode in ("broken_tool", "offline", "recharge")

    @property
    def reason(self) -> str:
        return self.spec.message or _DEFAULT_TEXT[self.spec.mode]

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, **self.spec.model_dump(), "hits": self.hits,
                "remaining": self.remaining, "effective_retryable": self.retryable,
                "cause": self.cause, "until_s": self.until_s}


class FaultInjector:
    """The set of active faults; :meth:`strike` is asked before every call is carried out."""

    def __init__(self) -> None:
        self._faults: dict[str, Fault] = {}
        self._ids = itertools.count(1)

    def add(self, spec: FaultSpec, now_s: float = 0.0) -> Fault:
        fault = Fault(id=f"fault-{next(self._ids)}", spec=spec)
        if spec.mode == "offline" and spec.for_s is not None:
            fault.until_s = now_s + spec.for_s
        self._faults[fault.id] = fault
        return fault

    def lasting(self, module: str, now_s: float) -> list[Fault]:
        """The module's lasting disturbances now (broken tools, offline, recharging)."""
        return [f for f in self._faults.values() if f.spec.module == module and f.lasting
                and (f.until_s is None or now_s < f.until_s)
                and not (f.spec.mode == "recharge" and f.until_s is None)]

    def list(self) -> list[Fault]:
        return list(self._faults.values())

    def remove(self, fault_id: str) -> Fault | None:
        return self._faults.pop(fault_id, None)

    def clear(self) -> int:
        n = len(self._faults)
        self._faults.clear()
        return n

    def strike(self, module: str, functionality: str, now_s: float = 0.0) -> Fault | None:
        """The fault that hits a call starting at plant time ``now_s`` on the module (counted,
        and dropped when used up or when its window has passed), or ``None``."""
        for fault in list(self._faults.values()):
            spec = fault.spec
            if spec.module != module or spec.functionality not in (None, functionality):
                continue
            if fault.until_s is not None and now_s >= fault.until_s:
                del self._faults[fault.id]  # the module is back
                continue
            if spec.mode == "recharge" and fault.until_s is None:
                fault.until_s = now_s + (spec.for_s or 60.0)  # it starts charging now
            fault.hits += 1
            if fault.remaining == 0:
                del self._faults[fault.id]
            return fault
        return None
