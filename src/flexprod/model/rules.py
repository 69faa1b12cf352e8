"""What the process rules mean, written once: checked on a workpiece's history.

The plant's rules are data of a fixed set of kinds (``rules:`` of the description). Whoever
has a history of what happened to a workpiece (the verifier, from a plan's steps; the
benchmark's judge, from the plant's event log) turns it into :class:`Happening` records and
asks :func:`rule_violations`. ``only_necessary`` is a matter of counting steps (the verifier's
minimal plan, the judge's minimal steps), not of a history.

The meanings:

- ``starts_with`` / ``ends_with``: the first / last movement of the workpiece belongs to a
  skill of one of the rule's ``kinds``;
- ``transport_between_modules``: the workpiece never moves from one station to another
  except by a mover (a transport or ship skill);
- ``check_before_processing``: when ``when`` holds for the workpiece as the process found it,
  the check is passed before its first processing step;
- ``check_after_processing``: after the last processing step the check is passed, and before
  the workpiece is stored or shipped;
- ``order``: no feature of ``first`` is made after a feature of ``then`` (one the workpiece
  came with counts).
"""

from __future__ import annotations

from dataclasses import dataclass

from flexprod.model.description import PlantDescription, RuleSpec
from flexprod.model.skills import MOVER_KINDS, is_mover, rule_applies
from flexprod.model.state import OUTSIDE, WorkpieceState

__all__ = ["Happening", "order_broken", "rule_violations"]


@dataclass(frozen=True)
class Happening:
    """One thing that happened to the workpiece: a call of the log or a step of a plan."""

    label: str  # how a violation names it ("step 5 (M1 on cnc_1)", "cnc_1.drill (event 9)")
    kinds: frozenset[str]  # the kinds of the skills it is part of
    features: frozenset[str] = frozenset()  # the features it made
    checks: frozenset[str] = frozenset()  # the checks it passed
    moved_from: str | None = None  # module (or ``outside``) it moved the workpiece from
    moved_to: str | None = None  # module (or ``outside``) it moved the workpiece to


def rule_violations(plant: PlantDescription, history: list[Happening],
                    initial: WorkpieceState) -> list[tuple[RuleSpec, str]]:
    """Every rule of the plant the history breaks, with what broke it."""
    movers = {m.id for m in plant.modules if is_mover(m)}
    ending = {str(k) for r in plant.rules if r.kind == "ends_with"
              for k in r.params.get("kinds", [])} or {"store", "ship"}
    out: list[tuple[RuleSpec, str]] = []
    for rule in plant.rules:
        out.extend((rule, msg) for msg in _broken(rule, history, movers, ending, initial))
    return out


def _broken(rule: RuleSpec, history: list[Happening], movers: set[str], ending: set[str],
            initial: WorkpieceState) -> list[str]:
    moves = [h for h in history if h.moved_to is not None]
    processing = [i for i, h in enumerate(history) if h.features]
    p = rule.params
    if rule.kind in ("starts_with", "ends_with"):
        kinds = set(p.get("kinds", []))
        if not moves:
            return ["the product never moved"]
        first = rule.kind == "starts_with"
        step = moves[0] if first else moves[-1]
        if not step.kinds & kinds:
            return [f"the product's {'first' if first else 'last'} movement was {step.label}, "
                    f"not part of a {'/'.join(sorted(kinds))} skill"]
        return []
    if rule.kind == "transport_between_modules":
        return [f"{h.label} moved the product from {h.moved_from} to {h.moved_to} without a "
                "transport" for h in moves
                if h.moved_from is not None and h.moved_from != h.moved_to
                and h.moved_from not in movers and h.moved_to not in movers
                and h.moved_to != OUTSIDE and not h.kinds & MOVER_KINDS]
    if rule.kind == "check_before_processing":
        check = str(p["check"])
        if not processing or not rule_applies(rule, initial):
            return []
        first_step = processing[0]
        if any(check in h.checks for h in history[:first_step]):
            return []
        return [f"{history[first_step].label} processed the product before the check {check}"]
    if rule.kind == "check_after_processing":
        check = str(p["check"])
        if not processing:
            return []
        last = processing[-1]
        after = [i for i, h in enumerate(history) if i > last and check in h.checks]
        if not after:
            return [f"the product does not pass {check} after its last processing step "
                    f"({history[last].label})"]
        if moves and moves[-1].kinds & ending and after[0] > history.index(moves[-1]):
            return [f"the check {check} came after the product was stored or shipped"]
        return []
    if rule.kind == "order":
        done = set(initial.features)
        out = []
        for h in history:
            if order_broken(rule, done, h.features):
                first_f, then_f = set(p.get("first", [])), set(p.get("then", []))
                out.append(f"{h.label} adds {', '.join(sorted(h.features & first_f))} after "
                           f"{', '.join(sorted(done & then_f))}")
            done |= h.features
        return out
    return []  # only_necessary: a matter of counting steps


def order_broken(rule: RuleSpec, done: set[str] | frozenset[str],
                 adds: set[str] | frozenset[str]) -> bool:
    """Whether making ``adds`` breaks an ``order`` rule when the workpiece has ``done`` (the
    features it came with count: a painted product is not drilled afterwards)."""
    if rule.kind != "order":
        return False
    first_f, then_f = set(rule.params.get("first", [])), set(rule.params.get("then", []))
    return bool(set(adds) & first_f and set(done) & then_f)
