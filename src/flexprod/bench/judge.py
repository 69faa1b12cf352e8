"""The judge: did a run do what the case asked? Decided from what the plant saw, not the plan.

Pure: it reads the case, the plant description, the workpieces the run started with, the final
:class:`~flexprod.model.state.PlantState` (``GET /state``) and the plant's event log
(``GET /events``), plus the order's outcome and its skill-step count from the MES. It yields
three verdicts, as in the paper's evaluation (DESIGN.md §5):

- **executable**: no call of the order was refused by the plant (a precondition or parameter
  error) and the order did not end failed or held. A refused order counts as executable only
  when the case expects a refusal: refusing a feasible task yields no executable plan.
- **solved**: the outcome is the expected one; for ``done`` the product has exactly the asked
  features, the material and the location, and every process rule of the plant held over the
  product's history in the event log; for ``refused`` nothing was executed.
- **minimal**: solved with the fewest skill steps (``min_steps`` or the planner's optimum).

The process rules are checked generically from their data (``rules:`` of the description):
which calls add which features and checks, and which skills a call belongs to, are read from
the description's functionalities and skills, never from code written for one plant.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from typing import Any

from flexprod.bench.suite import Case
from flexprod.errors import ExpressionError
from flexprod.model.description import PlantDescription, RuleSpec
from flexprod.model.expressions import parse_condition, parse_effect
from flexprod.model.state import OUTSIDE, PlantState, WorkpieceState

__all__ = ["Observation", "Verdict", "find_product", "judge", "rule_violations"]

#: order outcomes as the MES reports them; anything else is treated as a failure
DONE, REFUSED = "done", "refused"


@dataclass
class Observation:
    """What one run produced, as seen from the plant and the MES."""

    outcome: str  # done | refused | failed | held | error
    final_state: PlantState
    events: list[dict[str, Any]]
    initial: dict[str, WorkpieceState]  # the workpieces the run started with
    steps: int = 0  # skill steps the order executed
    product: str | None = None  # the workpiece the order produced, if the MES says
    reason: str | None = None


@dataclass
class Verdict:
    executable: bool
    solved: bool
    minimal: bool
    product: str | None
    steps: int
    min_steps: int | None
    reasons: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "executable": self.executable, "solved": self.solved, "minimal": self.minimal,
            "product": self.product, "steps": self.steps, "min_steps": self.min_steps,
            "reasons": list(self.reasons),
        }


# --- what the description says about calls ------------------------------------------------


@dataclass(frozen=True)
class _CallMeaning:
    features: frozenset[str]
    checks: frozenset[str]
    kinds: frozenset[str]  # kinds of the skills this call realises on its module


def _call_meanings(plant: PlantDescription) -> dict[tuple[str, str], _CallMeaning]:
    """For every (module, functionality): what it adds and which skill kinds it is part of."""
    out: dict[tuple[str, str], _CallMeaning] = {}
    for mod in plant.modules:
        for func in mod.functionalities:
            feats: set[str] = set()
            chks: set[str] = set()
            for clause in func.effects:
                eff = parse_effect(clause.expr)
                if eff.function in ("add_feature", "add_check") and eff.args:
                    arg = eff.args[0]
                    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                        (feats if eff.function == "add_feature" else chks).add(arg.value)
            kinds = {s.kind for s in mod.skills if func.name in s.realised_by}
            out[(mod.id, func.name)] = _CallMeaning(frozenset(feats), frozenset(chks),
                                                    frozenset(kinds))
    return out


def _module_of(place: Any) -> str | None:
    """The module of a ``moved_from``/``moved_to`` value: ``mod/place``, a dict, or outside."""
    if place is None:
        return None
    if isinstance(place, dict):
        mod = place.get("module")
        return OUTSIDE if mod in (None, OUTSIDE) else str(mod)
    text = str(place)
    if text == OUTSIDE:
        return OUTSIDE
    return text.split("/", 1)[0]


@dataclass(frozen=True)
class _Step:
    """One call event on the product, with its meaning."""

    seq: int
    module: str
    functionality: str
    features: frozenset[str]
    checks: frozenset[str]
    kinds: frozenset[str]
    moved_from: str | None
    moved_to: str | None

    @property
    def label(self) -> str:
        return f"{self.module}.{self.functionality} (event {self.seq})"


def _history(plant: PlantDescription, events: list[dict[str, Any]], product: str) -> list[_Step]:
    meanings = _call_meanings(plant)
    steps: list[_Step] = []
    for i, ev in enumerate(events):
        if ev.get("kind") != "call" or ev.get("workpiece") != product:
            continue
        module, func = str(ev.get("module")), str(ev.get("functionality"))
        data = ev.get("data") or {}
        meaning = meanings.get((module, func), _CallMeaning(frozenset(), frozenset(),
                                                            frozenset()))
        feats = set(data.get("added_features") or []) | meaning.features
        chks = set(data.get("added_checks") or []) | meaning.checks
        steps.append(_Step(
            seq=int(ev.get("seq", i)), module=module, functionality=func,
            features=frozenset(feats), checks=frozenset(chks), kinds=meaning.kinds,
            moved_from=_module_of(data.get("moved_from")),
            moved_to=_module_of(data.get("moved_to")),
        ))
    return steps


def _holds_on(expr: str, wp: WorkpieceState) -> bool:
    """Evaluate a rule's ``when`` condition on a workpiece."""

    class _Wp:
        def lookup(self, name: str) -> Any:
            if name == "wp":
                return wp
            raise KeyError(name)

        def call(self, name: str, args: list[Any]) -> Any:
            if name == "len":
                return len(args[0]) if args[0] is not None else 0
            raise ExpressionError(f"{name}() cannot be used in a rule condition")

    return parse_condition(expr).holds(_Wp())


# --- the rules -----------------------------------------------------------------------------


def rule_violations(plant: PlantDescription, events: list[dict[str, Any]], product: str,
                    initial: WorkpieceState) -> list[str]:
    """Every process rule of the plant that the product's history in the event log broke."""
    history = _history(plant, events, product)
    moves = [s for s in history if s.moved_to is not None]
    processing = [i for i, s in enumerate(history) if s.features]
    transports = {m.id for m in plant.modules
                  if any(k.kind in ("transport", "ship") for k in m.skills)}
    # the kinds that end a process: from the plant's ends_with rules, else storing or shipping
    ending = {str(k) for r in plant.rules if r.kind == "ends_with"
              for k in r.params.get("kinds", [])} or {"store", "ship"}
    out: list[str] = []
    for rule in plant.rules:
        out.extend(f"{rule.id} ({rule.kind}): {msg}"
                   for msg in _check_rule(rule, history, moves, processing, transports, ending,
                                          initial))
    return out


def _check_rule(rule: RuleSpec, history: list[_Step], moves: list[_Step], processing: list[int],
                transports: set[str], ending: set[str], initial: WorkpieceState) -> list[str]:
    p = rule.params
    if rule.kind in ("starts_with", "ends_with"):
        kinds = set(p.get("kinds", []))
        if not moves:
            return ["the product never moved"]
        step = moves[0] if rule.kind == "starts_with" else moves[-1]
        if not step.kinds & kinds:
            where = "first" if rule.kind == "starts_with" else "last"
            return [f"the product's {where} movement was {step.label}, not part of a "
                    f"{'/'.join(sorted(kinds))} skill"]
        return []
    if rule.kind == "transport_between_modules":
        return [f"{s.label} moved the product from {s.moved_from} to {s.moved_to} "
                "without a transport"
                for s in moves
                if s.moved_from is not None and s.moved_to is not None
                and s.moved_from != s.moved_to
                and s.moved_from not in transports and s.moved_to not in transports
                and s.moved_to != OUTSIDE]
    if rule.kind == "check_before_processing":
        check = str(p["check"])
        when = p.get("when")
        if when is not None and not _holds_on(str(when), initial):
            return []
        if not processing:
            return []
        first = processing[0]
        if any(check in s.checks for s in history[:first]):
            return []
        return [f"{history[first].label} processed the product before the check {check!r}"]
    if rule.kind == "check_after_processing":
        check = str(p["check"])
        if not processing:
            return []
        last = processing[-1]
        after = [i for i, s in enumerate(history) if i > last and check in s.checks]
        if not after:
            return [f"no check {check!r} after the last processing step "
                    f"{history[last].label}"]
        if moves and moves[-1].kinds & ending:
            end = history.index(moves[-1])
            if after[0] > end:
                return [f"the check {check!r} came after the product was stored or shipped"]
        return []
    if rule.kind == "order":
        first_f, then_f = set(p.get("first", [])), set(p.get("then", []))
        done_then = bool(set(initial.features) & then_f)
        violations: list[str] = []
        for s in history:
            if done_then and s.features & first_f:
                violations.append(f"{s.label} added {', '.join(sorted(s.features & first_f))} "
                                  f"after {', '.join(sorted(then_f))}")
            if s.features & then_f:
                done_then = True
        return violations
    return []  # only_necessary: measured by ``minimal``, not by ``solved``


# --- the verdict ---------------------------------------------------------------------------


def find_product(case: Case, obs: Observation) -> str | None:
    """The workpiece the order produced, from the event log: the one its calls worked on.

    The MES's word decides only where the log does not: no call touched a workpiece, or
    several did (then it must be one of them).
    """
    touched: list[str] = []
    for ev in obs.events:
        wp = ev.get("workpiece")
        if ev.get("kind") == "call" and wp and wp not in touched:
            touched.append(str(wp))
    if len(touched) == 1:
        return touched[0]
    if obs.product and (not touched or obs.product in touched):
        return obs.product
    if case.setup is not None and len(case.setup.workpieces) == 1 and not touched:
        return case.setup.workpieces[0].id
    return touched[0] if touched else None


def judge(case: Case, plant: PlantDescription, obs: Observation,
          min_steps: int | None = None) -> Verdict:
    """Decide executable, solved and minimal for one run of ``case``."""
    reasons: list[str] = []
    expected = case.expect.outcome
    optimum = case.expect.min_steps if case.expect.min_steps is not None else min_steps
    calls = [e for e in obs.events if e.get("kind") == "call"]
    refused_calls = [e for e in obs.events if e.get("kind") == "refused"]

    # executable
    if obs.outcome == REFUSED:
        executable = expected == REFUSED
        if not executable:
            reasons.append(f"the task was refused: {obs.reason or 'no reason given'}")
    else:
        executable = obs.outcome == DONE and not refused_calls
        if obs.outcome != DONE:
            reasons.append(f"the order ended {obs.outcome}: {obs.reason or 'no reason given'}")
        for ev in refused_calls:
            reasons.append(f"the plant refused {ev.get('module')}.{ev.get('functionality')}: "
                           f"{ev.get('message', '')}")

    product = find_product(case, obs) if obs.outcome == DONE else None
    solved = False
    if expected == REFUSED:
        if obs.outcome != REFUSED:
            reasons.append(f"expected a refusal, the order ended {obs.outcome}")
        elif calls:
            reasons.append(f"refused, but {len(calls)} call(s) were executed")
        else:
            solved = True
    elif obs.outcome == DONE:
        problems = _product_problems(case, plant, obs, product)
        reasons.extend(problems)
        solved = executable and not problems

    minimal = False
    if solved:
        if expected == REFUSED:
            minimal = True
        elif optimum is None:
            reasons.append("no minimal step count is known for this case")
        elif obs.steps == optimum:
            minimal = True
        else:
            reasons.append(f"{obs.steps} skill steps, the fewest possible is {optimum}")
    return Verdict(executable=executable, solved=solved, minimal=minimal, product=product,
                   steps=obs.steps, min_steps=optimum, reasons=reasons)


def _product_problems(case: Case, plant: PlantDescription, obs: Observation,
                      product: str | None) -> list[str]:
    exp = case.expect
    if product is None:
        return ["no product: the order worked on no workpiece"]
    wp = obs.final_state.workpieces.get(product)
    if wp is None:
        return [f"the product {product!r} is not in the final plant state"]
    problems: list[str] = []
    if exp.material is not None and wp.material != exp.material:
        problems.append(f"the product is {wp.material}, expected {exp.material}")
    have = frozenset(wp.features)
    sets = exp.feature_sets
    if have not in sets:
        want = " or ".join("[" + ", ".join(sorted(s)) + "]" for s in sets)
        problems.append(f"the product has features [{', '.join(sorted(have))}], expected {want}")
    returned = [w.id for w in (case.setup.workpieces if case.setup else []) if w.returned]
    if returned and product not in returned:
        problems.append(f"the product {product!r} is not the returned product "
                        f"{' or '.join(returned)} of the setup")
    target = case.target_location(plant)
    ref = obs.final_state.location(product)
    if ref is None:
        problems.append(f"the product {product!r} is nowhere (lost)")
    elif target == OUTSIDE:
        if ref.module is not None:
            problems.append(f"the product is at {ref.module}/{ref.place}, expected it shipped "
                            "(outside the production area)")
    elif target is not None:
        mod = plant.module(target)
        stored = mod is not None and (len(mod.places) == 1 or ref.place != mod.working_place)
        if ref.module != target or not stored:
            where = "outside" if ref.module is None else f"{ref.module}/{ref.place}"
            problems.append(f"the product is {where}, expected it in {target}")
    initial = obs.initial.get(product)
    if initial is None:
        problems.append(f"the product {product!r} was not in the initial stock")
    else:
        problems.extend(rule_violations(plant, obs.events, product, initial))
    return problems
