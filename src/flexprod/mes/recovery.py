"""Recovery of a failed step, chosen from the live state and the twin's policies.

The executor calls :func:`choose_recovery` when a step has failed for good (after the
backoff of its calls and, where it can help, the operator's re-plan). The cause of the
failure selects the policy's actions (:mod:`flexprod.model.recovery`); the first action that
the live state allows gives a new plan for the rest of the order, which the executor runs as
a new *segment* of the order, starting where the workpiece is now. No action left: the order
is held (the executor raises the alert).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from flexprod.agents.planner import plan_continuation, plan_product, plan_return
from flexprod.agents.types import SkillStep
from flexprod.model.order import ProductOrder
from flexprod.model.recovery import RecoveryPolicy
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant

__all__ = ["NO_REPLAN", "Recovery", "StepFailure", "choose_recovery", "modules_down"]

#: causes an operator's re-plan of the same step cannot help with (the recovery decides)
NO_REPLAN = frozenset({"quality_defect", "faulty_material", "broken_tool", "offline",
                       "recharge"})


@dataclass(frozen=True)
class StepFailure:
    """Why a step failed: the text for people, the cause for the policies."""

    text: str
    cause: str = "unknown"
    module: str | None = None
    functionality: str | None = None
    retryable: bool = False
    retry_after_s: float | None = None


@dataclass
class Recovery:
    """A chosen recovery: the action, the new steps and the workpiece they are about."""

    action: str
    steps: list[SkillStep]
    workpiece: str  # the workpiece of the first steps (the stranded or the reworked one)
    product: str | None  # the workpiece the order's product is made from afterwards
    note: str
    returns: bool = False  # the segment only brings the workpiece back (the order is held)
    parts: list[tuple[int, str]] = field(default_factory=list)  # (first step, workpiece)


def modules_down(bodies: dict[str, dict[str, Any]], failure: StepFailure) -> frozenset[str]:
    """Modules a recovery plan must not use: those whose status says they are offline or
    recharging, and the module whose tool broke or that failed for good."""
    down = {m for m, body in bodies.items()
            for item in body.get("unavailable") or []
            if isinstance(item, dict) and item.get("functionality") is None}
    if failure.module and failure.cause in ("broken_tool", "offline", "fault", "recharge"):
        down.add(failure.module)
    return frozenset(down)


def already_stored(twin: TwinPlant, live: PlantState, workpiece: str) -> bool:
    """Whether the piece rests in a storage slot already (no way back to plan: a cancel of
    its order has nothing left to do)."""
    return plan_return(twin, live, workpiece).kind == "nothing"


def _used(history: Iterable[dict[str, Any]], cause: str) -> int:
    return sum(1 for seg in history if seg.get("cause") == cause)


def choose_recovery(twin: TwinPlant, live: PlantState, failure: StepFailure, *,
                    product: ProductOrder | None, workpiece: str, done: list[SkillStep],
                    history: list[dict[str, Any]], down: frozenset[str],
                    claimed: set[str], returning: bool, actions: list[str] | None = None
                    ) -> tuple[Recovery | None, str]:
    """The first action of the policy the live state allows (or ``None``), and why.

    ``history`` holds the order's earlier recovery segments: the k-th recovery for a cause
    starts at the policy's k-th action, so that a recovery that failed is not repeated, and
    ``max_recoveries`` bounds them all.
    """
    policy: RecoveryPolicy = twin.description.recovery
    asked = actions is not None  # a recovery people asked for: not bounded, and it may
    # finish an order whose piece was on its way back (or is back) in storage
    if actions is None:
        if len(history) >= policy.max_recoveries:
            return None, f"{len(history)} recoveries already (the policy allows " \
                         f"{policy.max_recoveries})"
        actions = list(policy.actions(failure.cause)[_used(history, failure.cause):])
    why: list[str] = []
    for action in actions:
        if returning and not asked and action not in ("return_to_storage", "wait_retry",
                                                      "hold"):
            continue  # a workpiece on its way back is only brought back
        found = _try(action, twin, live, failure, product, workpiece, done, down, claimed)
        if isinstance(found, Recovery):
            return found, ""
        why.append(f"{action}: {found}")
    return None, "; ".join(why) or f"the policy has no action for {failure.cause}"


def _try(action: str, twin: TwinPlant, live: PlantState, failure: StepFailure,
         product: ProductOrder | None, wp: str, done: list[SkillStep],
         down: frozenset[str], claimed: set[str]) -> Recovery | str:
    """One action: a recovery, or why it is not possible now."""
    if action == "hold":
        return "the policy says hold"
    if action == "return_to_storage":
        back = plan_return(twin, live, wp, avoid=down)
        if not back.planned:
            return back.reason or "no way back"
        return Recovery(action, back.steps, wp, None,
                        f"bring {wp} back to storage", returns=True)
    if product is None:
        return "the order has no product to finish"
    if action == "wait_retry":
        if not failure.retryable:
            return "the module does not say it will be back"
        action_down: frozenset[str] = frozenset()  # the same modules, once back
        return _continue(action, twin, live, product, wp, done, action_down,
                         f"wait for {failure.module} and go on")
    if action == "rework":
        note = f"make what {wp} lacks again" if failure.cause == "quality_defect" else \
            f"go on from where {wp} is"
        return _continue(action, twin, live, product, wp, done,
                         down - {failure.module or ""}, note)
    if action == "route_around":
        if not down:
            return "no module is down"
        return _continue(action, twin, live, product, wp, done, down,
                         f"go on without {', '.join(sorted(down))}")
    if action == "scrap_and_replace":
        return _replace(twin, live, product, wp, down, claimed)
    return f"unknown action {action!r}"


def _redone(product: ProductOrder, twin: TwinPlant, done: list[SkillStep]) -> frozenset[str]:
    out: set[str] = set()
    for step in done:
        mod = twin.description.module(step.module)
        skill = mod.skill(step.skill) if mod else None
        if skill is not None and skill.kind == "process":
            out |= set(skill.adds_features) & set(product.rework)
    return frozenset(out)


def _continue(action: str, twin: TwinPlant, live: PlantState, product: ProductOrder, wp: str,
              done: list[SkillStep], down: frozenset[str], note: str) -> Recovery | str:
    plan = plan_continuation(product, twin, live, wp, done, avoid=down,
                             redone=_redone(product, twin, done))
    if not plan.planned:
        return plan.reason or "no plan"
    return Recovery(action, plan.steps, wp, wp, note)


def _replace(twin: TwinPlant, live: PlantState, product: ProductOrder, wp: str,
             down: frozenset[str], claimed: set[str]) -> Recovery | str:
    """Scrap: the rejected piece back to storage, then the product from new stock."""
    piece = live.workpieces.get(wp)
    if piece is None or not piece.rejected:
        return f"{wp} was not rejected"
    if product.workpiece is not None:
        return f"the order asks for {wp} itself"
    back = plan_return(twin, live, wp, avoid=down)
    if not back.planned:
        return back.reason or "no way back"
    new = plan_product(product, twin, live, exclude=claimed | {wp})
    if not new.planned or new.workpiece is None:
        return f"no new stock: {new.reason}"
    return Recovery("scrap_and_replace", back.steps + new.steps, wp, new.workpiece,
                    f"scrap {wp} and make the product from {new.workpiece}",
                    parts=[(len(back.steps), new.workpiece)])
