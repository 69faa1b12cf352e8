"""The judge: did a run do what the case asked? Decided from what the plant saw, not the plan.

Pure: it reads the case, the plant description, the workpieces the run started with, the final
:class:`~flexprod.model.state.PlantState` (``GET /state``) and the plant's event log
(``GET /events``), plus the order's outcome and its skill-step count from the MES. It yields
three verdicts, as in the paper's evaluation (DESIGN.md §5):

- **executable**: no call of the order was refused by the plant (a precondition or parameter
  error) and the order did not end failed or held. A refused order counts as executable only
  when the case expects a refusal: refusing a feasible task yields no executable plan.
- **solved**: the outcome is the expected one; for ``done`` the order made as many products as
  asked (``quantity`` or ``products``, matched in any order), each has exactly the asked
  features, the material, the location (module, slot or shipped), the stock piece it was to
  be made from and the parameters the plant applied (read back from the event log with
  :func:`~flexprod.model.skills.applied_parameters`), no call touched a workpiece that is not
  one of the order's products, and every process rule of the plant held over each product's
  history in the event log; for ``refused`` nothing was executed and the refusal kind is the
  expected one (``refusal``; a missing kind counts as unknown).
- **minimal**: solved with the fewest skill steps (``min_steps`` or the planner's optimum).
  The steps are counted from the event log (each call that completes a skill, its last
  functionality) when the log shows every skill complete; otherwise (a log on paper) the
  MES's step count is used.

The process rules are checked generically from their data (``rules:`` of the description):
which calls add which features and checks, and which skills a call belongs to, are read from
the description's functionalities and skills, never from code written for one plant.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

from flexprod.bench.suite import Case, Expect, ProductExpect, storage_module
from flexprod.model.description import PlantDescription
from flexprod.model.rules import Happening
from flexprod.model.rules import rule_violations as broken_rules
from flexprod.model.skills import CallMeaning, applied_parameters, call_meaning, same_value
from flexprod.model.state import OUTSIDE, PlantState, WorkpieceState

__all__ = ["Observation", "Verdict", "find_product", "find_products", "judge", "log_steps",
           "params_match", "rule_violations"]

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
    products: list[str] | None = None  # the workpieces the order made, if the MES says
    kind: str | None = None  # the refusal kind the MES reports (None: unknown)
    count_steps: bool = True  # count the skill steps from the log (False: a log on paper)


@dataclass
class Verdict:
    executable: bool
    solved: bool
    minimal: bool
    product: str | None
    steps: int
    min_steps: int | None
    reasons: list[str] = field(default_factory=list)
    products: list[str] = field(default_factory=list)
    refusal_expected: str | None = None  # the refusal kind the case asks for
    refusal_kind: str | None = None  # the refusal kind the MES reported

    def to_dict(self) -> dict[str, Any]:
        return {
            "executable": self.executable, "solved": self.solved, "minimal": self.minimal,
            "product": self.product, "products": list(self.products), "steps": self.steps,
            "min_steps": self.min_steps, "refusal_expected": self.refusal_expected,
            "refusal_kind": self.refusal_kind, "reasons": list(self.reasons),
        }


# --- what the description says about calls ------------------------------------------------


def _call_meanings(plant: PlantDescription) -> dict[tuple[str, str], CallMeaning]:
    """For every (module, functionality): what it adds and which skill kinds it is part of."""
    return {(mod.id, func.name): call_meaning(mod, func)
            for mod in plant.modules for func in mod.functionalities}


_NOTHING = CallMeaning(frozenset(), frozenset(), frozenset())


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


def _history(plant: PlantDescription, events: list[dict[str, Any]],
             product: str) -> list[Happening]:
    """The product's calls in the event log, with what each made and where it moved it."""
    meanings = _call_meanings(plant)
    steps: list[Happening] = []
    for i, ev in enumerate(events):
        if ev.get("kind") != "call" or ev.get("workpiece") != product:
            continue
        module, func = str(ev.get("module")), str(ev.get("functionality"))
        data = ev.get("data") or {}
        meaning = meanings.get((module, func), _NOTHING)
        feats = set(data.get("added_features") or []) | meaning.features
        chks = set(data.get("added_checks") or []) | meaning.checks
        steps.append(Happening(
            label=f"{module}.{func} (event {int(ev.get('seq', i))})", kinds=meaning.kinds,
            features=frozenset(feats), checks=frozenset(chks),
            moved_from=_module_of(data.get("moved_from")),
            moved_to=_module_of(data.get("moved_to"))))
    return steps


# --- the rules -----------------------------------------------------------------------------


def rule_violations(plant: PlantDescription, events: list[dict[str, Any]], product: str,
                    initial: WorkpieceState) -> list[str]:
    """Every process rule of the plant that the product's history in the event log broke
    (the rules' meaning: :mod:`flexprod.model.rules`)."""
    return [f"{rule.id} ({rule.kind}): {msg}"
            for rule, msg in broken_rules(plant, _history(plant, events, product), initial)]


# --- what the log shows -------------------------------------------------------------------


def _touched(events: list[dict[str, Any]]) -> list[str]:
    """The workpieces the calls of the log worked on, in the order first touched."""
    out: list[str] = []
    for ev in events:
        wp = ev.get("workpiece")
        if ev.get("kind") == "call" and wp and str(wp) not in out:
            out.append(str(wp))
    return out


def log_steps(plant: PlantDescription, events: list[dict[str, Any]]) -> int | None:
    """The skill executions in the event log: the calls that complete a skill (its last
    functionality), or ``None`` when the log cannot be read so (a module whose skills share
    a last functionality with another's middle, or a skill begun and never completed, as in
    a log written on paper)."""
    last: dict[str, set[str]] = {}
    middle: dict[str, set[str]] = {}
    for mod in plant.modules:
        last[mod.id] = {s.realised_by[-1] for s in mod.skills if s.realised_by}
        middle[mod.id] = {f for s in mod.skills for f in s.realised_by[:-1]}
    count = 0
    open_at: set[str] = set()
    for ev in events:
        if ev.get("kind") != "call":
            continue
        module, func = str(ev.get("module")), str(ev.get("functionality"))
        if module not in last:
            continue
        if last[module] & middle[module]:
            return None
        if func in last[module]:
            count += 1
            open_at.discard(module)
        elif func in middle[module]:
            open_at.add(module)
    if open_at:
        return None
    return count


def params_match(want: dict[str, dict[str, Any]], applied: dict[str, dict[str, Any]]
                 ) -> list[str]:
    """What differs between the parameters asked for and those the plant applied."""
    out: list[str] = []
    for feature, values in want.items():
        have = applied.get(feature)
        for name, value in values.items():
            got = None if have is None else have.get(name)
            if got is None:
                out.append(f"{feature} {name}: expected {value}, the plant applied none")
            elif not same_value(value, got):
                out.append(f"{feature} {name}: expected {value}, the plant applied {got}")
    return out


# --- the verdict ---------------------------------------------------------------------------


def find_product(case: Case, obs: Observation) -> str | None:
    """The workpiece the order produced, from the event log: the one its calls worked on.

    The MES's word decides only where the log does not: no call touched a workpiece, or
    several did (then it must be one of them).
    """
    touched = _touched(obs.events)
    if len(touched) == 1:
        return touched[0]
    if obs.product and (not touched or obs.product in touched):
        return obs.product
    if case.setup is not None and len(case.setup.workpieces) == 1 and not touched:
        return case.setup.workpieces[0].id
    return touched[0] if touched else None


def _ended(obs: Observation, plant: PlantDescription, wp: str) -> bool:
    """Whether a workpiece ended stored (in a slot of a storing module) or shipped."""
    ref = obs.final_state.location(wp)
    if ref is None:
        return False
    if ref.module is None:
        return True
    mod = plant.module(ref.module)
    return mod is not None and any(s.kind == "store" for s in mod.skills) \
        and (len(mod.places) == 1 or ref.place != mod.working_place)


def find_products(case: Case, plant: PlantDescription, obs: Observation,
                  expect: Expect | None = None) -> list[str]:
    """The workpieces the order made: those its calls worked on that ended stored or
    shipped (in the order first touched); the MES's word only where the log shows none."""
    exp = expect or case.expect
    touched = _touched(obs.events)
    if not touched:
        if obs.products:
            return list(obs.products)
        one = find_product(case, obs)
        return [one] if one else []
    if len(exp.product_expectations()) == 1 and len(touched) == 1:
        return touched
    made = [w for w in touched if _ended(obs, plant, w)]
    return made or touched


def judge(case: Case, plant: PlantDescription, obs: Observation,
          min_steps: int | None = None, expect: Expect | None = None) -> Verdict:
    """Decide executable, solved and minimal for one run of ``case`` (or of one order of a
    sequence, with its ``expect``)."""
    exp = expect or case.expect
    reasons: list[str] = []
    expected = exp.outcome
    optimum = exp.min_steps if exp.min_steps is not None else min_steps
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

    products = find_products(case, plant, obs, exp) if obs.outcome == DONE else []
    product = products[0] if products else None
    solved = False
    if expected == REFUSED:
        if obs.outcome != REFUSED:
            reasons.append(f"expected a refusal, the order ended {obs.outcome}")
        elif calls:
            reasons.append(f"refused, but {len(calls)} call(s) were executed")
        elif exp.refusal is not None and obs.kind != exp.refusal:
            reasons.append(f"refused as {obs.kind or 'unknown'}, expected a refusal of kind "
                           f"{exp.refusal}")
        else:
            solved = True
    elif obs.outcome == DONE:
        problems = _order_problems(case, plant, obs, exp, products)
        reasons.extend(problems)
        solved = executable and not problems

    counted = log_steps(plant, obs.events) if obs.count_steps else None
    steps = obs.steps if counted is None else counted
    if counted is not None and obs.steps and counted != obs.steps:
        reasons.append(f"the MES reported {obs.steps} skill steps, the event log shows "
                       f"{counted}")
    minimal = False
    if solved:
        if expected == REFUSED:
            minimal = True
        elif optimum is None:
            reasons.append("no minimal step count is known for this case")
        elif steps == optimum:
            minimal = True
        else:
            reasons.append(f"{steps} skill steps, the fewest possible is {optimum}")
    return Verdict(executable=executable, solved=solved, minimal=minimal, product=product,
                   steps=steps, min_steps=optimum, reasons=reasons, products=products,
                   refusal_expected=exp.refusal if expected == REFUSED else None,
                   refusal_kind=obs.kind if obs.outcome == REFUSED else None)


def _order_problems(case: Case, plant: PlantDescription, obs: Observation, exp: Expect,
                    products: list[str]) -> list[str]:
    """Everything wrong with what a done order made (the count, foreign workpieces, each
    product matched to an expectation in the best order)."""
    wanted = exp.product_expectations()
    if not products:
        return ["no product: the order worked on no workpiece"]
    problems: list[str] = []
    if len(products) != len(wanted):
        problems.append(f"the order made {len(products)} product(s) "
                        f"({', '.join(products)}), expected {len(wanted)}")
    touched = _touched(obs.events)
    if obs.products:
        for wp in obs.products:
            if touched and wp not in touched:
                problems.append(f"the MES names {wp!r} a product, but no call worked on it")
    mine = set(obs.products) if obs.products else set(products)
    for wp in touched:
        if wp not in mine:
            problems.append(f"a call worked on {wp!r}, which is not one of the order's "
                            "products")
    # match expectations to products: the assignment with the fewest problems
    best: list[str] | None = None
    n = min(len(products), len(wanted))
    orders = itertools.permutations(range(len(products)), n) if len(products) <= 6 \
        else iter([tuple(range(n))])
    for perm in orders:
        found: list[str] = []
        for pe, i in zip(wanted, perm, strict=False):
            found.extend(_product_problems(case, plant, obs, pe, products[i]))
        if best is None or len(found) < len(best):
            best = found
        if not found:
            break
    problems.extend(best or [])
    return problems


def _product_problems(case: Case, plant: PlantDescription, obs: Observation,
                      pe: ProductExpect, product: str) -> list[str]:
    wp = obs.final_state.workpieces.get(product)
    if wp is None:
        return [f"the product {product!r} is not in the final plant state"]
    problems: list[str] = []
    if pe.workpiece is not None and product != pe.workpiece:
        problems.append(f"the product is {product!r}, expected it made from {pe.workpiece!r}")
    if pe.material is not None and wp.material != pe.material:
        problems.append(f"the product {product!r} is {wp.material}, expected {pe.material}")
    have = frozenset(wp.features)
    sets = pe.feature_sets
    if have not in sets:
        want = " or ".join("[" + ", ".join(sorted(s)) + "]" for s in sets)
        problems.append(f"the product {product!r} has features [{', '.join(sorted(have))}], "
                        f"expected {want}")
    if pe.params:
        applied = applied_parameters(plant, obs.events, product)
        problems.extend(f"the product {product!r}: {msg}"
                        for msg in params_match(pe.params, applied))
    returned = [w.id for w in (case.setup.workpieces if case.setup else []) if w.returned]
    if returned and product not in returned:
        problems.append(f"the product {product!r} is not the returned product "
                        f"{' or '.join(returned)} of the setup")
    target = pe.location or storage_module(plant)
    target_mod, _, target_slot = target.partition("/")
    ref = obs.final_state.location(product)
    if ref is None:
        problems.append(f"the product {product!r} is nowhere (lost)")
    elif target == OUTSIDE:
        if ref.module is not None:
            problems.append(f"the product is at {ref.module}/{ref.place}, expected it shipped "
                            "(outside the production area)")
    else:
        mod = plant.module(target_mod)
        stored = mod is not None and (len(mod.places) == 1 or ref.place != mod.working_place)
        in_slot = not target_slot or ref.place == target_slot
        if ref.module != target_mod or not stored or not in_slot:
            where = "outside" if ref.module is None else f"{ref.module}/{ref.place}"
            problems.append(f"the product is {where}, expected it in {target}")
    initial = obs.initial.get(product)
    if initial is None:
        problems.append(f"the product {product!r} was not in the initial stock")
    else:
        problems.extend(rule_violations(plant, obs.events, product, initial))
    return problems
