"""Recovery policies: what the MES does when a step fails, as data in the twin.

A failure has a **cause** (what the plant or the closed loop reported) and the policy lists,
per cause, the **actions** to try in order; the first one that the live state allows is
taken, and recorded as an event. When none is left (or the order has used up
``max_recoveries``), the order is ``held`` with an alert naming the cause and where every
workpiece it touched is.

Actions:

- ``wait_retry``: wait with bounded exponential backoff (``backoff``) and try again; for a
  transient outage or a module that says when it is back (a recharging robot);
- ``rework``: plan the rest of the order again from the live state: a feature a check found
  defective is made again (paint again after a failed paint check);
- ``route_around``: plan the rest again from the live state without the failed module, when
  the plant has another module with the skill (a second CNC);
- ``scrap_and_replace``: bring the rejected workpiece back to storage and make the product
  from new stock;
- ``return_to_storage``: bring the stranded workpiece from wherever it is (a module, the
  robot's tray) back to storage, then hold the order;
- ``hold``: hold the order where it is.

The defaults are :data:`DEFAULT_ACTIONS`; a plant description overrides them per cause
(``recovery: {causes: {broken_tool: [hold]}}``; not ``on:``, which YAML reads as
``true``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

__all__ = ["CAUSES", "DEFAULT_ACTIONS", "Action", "Backoff", "Cause", "RecoveryPolicy",
           "cause_of"]

Cause = Literal["transient", "fault", "offline", "recharge", "broken_tool", "quality_defect",
                "faulty_material", "effect_missing", "refused", "unknown"]
Action = Literal["wait_retry", "route_around", "rework", "scrap_and_replace",
                 "return_to_storage", "hold"]

CAUSES: tuple[str, ...] = Cause.__args__  # type: ignore[attr-defined]

#: what the MES tries, per cause, when a plant description says nothing else
DEFAULT_ACTIONS: dict[str, list[Action]] = {
    "transient": ["wait_retry", "rework", "return_to_storage"],
    "recharge": ["wait_retry", "route_around", "return_to_storage"],
    "offline": ["wait_retry", "route_around", "return_to_storage"],
    "broken_tool": ["route_around", "return_to_storage"],
    "quality_defect": ["rework", "return_to_storage"],
    "faulty_material": ["scrap_and_replace", "return_to_storage"],
    "effect_missing": ["return_to_storage"],
    "fault": ["route_around", "return_to_storage"],
    "refused": ["return_to_storage"],
    "unknown": ["return_to_storage"],
}


class Backoff(BaseModel):
    """Bounded exponential backoff (wall seconds) for ``wait_retry``."""

    model_config = ConfigDict(extra="forbid")

    first_s: float = Field(default=0.1, gt=0, le=60, allow_inf_nan=False)
    factor: float = Field(default=2.0, ge=1, le=10, allow_inf_nan=False)
    max_s: float = Field(default=2.0, gt=0, le=600, allow_inf_nan=False)
    tries: int = Field(default=6, ge=0, le=50, description="retries before giving up")

    def delay(self, n: int, hint_s: float | None = None) -> float:
        """The wait before retry ``n`` (0-based); a module's own "back in" time is used if it
        gives one, within ``max_s``."""
        base = min(self.first_s * self.factor ** n, self.max_s)
        return min(max(base, hint_s or 0.0), self.max_s)


class RecoveryPolicy(BaseModel):
    """The recovery policies of a plant (``recovery:`` in its description)."""

    model_config = ConfigDict(extra="forbid")

    max_recoveries: int = Field(default=3, ge=0, le=20,
                                description="recoveries (re-plans) per order before it is held")
    backoff: Backoff = Field(default_factory=Backoff)
    causes: dict[Cause, list[Action]] = Field(default_factory=dict,
                                          description="actions per cause (others: defaults)")

    @field_validator("causes")
    @classmethod
    def _not_empty(cls, value: dict[str, list[str]]) -> dict[str, list[str]]:
        for cause, actions in value.items():
            if not actions:
                raise ValueError(f"cause {cause!r} needs at least one action (e.g. hold)")
        return value

    def actions(self, cause: str) -> list[Action]:
        """The actions to try for ``cause``, in order."""
        return list(self.causes.get(cause) or DEFAULT_ACTIONS.get(cause)  # type: ignore[call-overload]
                    or DEFAULT_ACTIONS["unknown"])


def cause_of(error_type: str | None, cause: str | None, http_status: int | None) -> str:
    """The cause of a failed call from its answer (the plant's ``error.cause`` first)."""
    if cause in CAUSES:
        return str(cause)
    if http_status is None or error_type in ("timeout", "connection"):
        return "transient"
    if error_type == "precondition" or http_status == 409:
        return "refused"
    if error_type == "fault":
        return "fault"
    return "unknown"
