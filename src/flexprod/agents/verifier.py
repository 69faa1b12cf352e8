"""The verifier: nothing reaches the plant unless it passes these checks against the twin.

Every plan, from any backend, is checked here before anything runs, and every violation is
said in plain words (they go back to an LLM in a repair prompt, and to the user on refusal).

Process plans (:func:`verify_process`): skills exist on the named modules; parameters are
valid; the workpiece is in stock and fits the task; step by step from the current state the
workpiece is where the step needs it (transports chain ``from``/``to`` correctly); the twin's
process rules hold (``starts_with``, ``ends_with``, ``transport_between_modules``,
``check_before_processing`` with its ``when`` on the initial workpiece,
``check_after_processing``, ``order``, ``only_necessary``); material limits hold; and the final
features are the ones the task asks for.

Operator plans (:func:`verify_operator`): every functionality exists on the module, every URL
is exactly the one the twin holds for it, parameters are valid, preconditions hold call by call
(simulated with :func:`flexprod.model.semantics.apply_call`, what the plant enforces), the
skill's goal is reached, and nothing is unnecessary: a plan with more calls than the fewest
the built-in operator's search needs is reported, naming each call the goal is reached
without (the twin's ``only_necessary`` rule).
"""

from __future__ import annotations

from typing import Any

from flexprod.agents.operator_search import (
    describe_goal,
    effect_calls,
    given_params,
    goal_test,
)
from flexprod.agents.planner import stock
from flexprod.agents.types import FunctionalityCall, SkillStep
from flexprod.errors import AgentError, OrderError, ParameterError, PlantError
from flexprod.model.description import PlantDescription, RuleSpec
from flexprod.model.order import ProductOrder, resolve_destination
from flexprod.model.rules import Happening, rule_violations
from flexprod.model.semantics import (
    apply_call,
    failed_preconditions,
    skill_applicable,
    validate_params,
)
from flexprod.model.skills import (
    destination_parameter,
    is_mover,
    material_limit_reason,
    order_parameters,
    step_parameters,
)
from flexprod.model.state import OUTSIDE, PlantState, WorkpieceState
from flexprod.twin.view import TwinPlant

__all__ = ["verify_operator", "verify_process"]


def _rule(plant: PlantDescription, kind: str) -> list[RuleSpec]:
    return [r for r in plant.rules if r.kind == kind]


def _label(rule: RuleSpec) -> str:
    return f"{rule.id} ({' '.join(rule.text.split())})"


def _features_text(features: set[str] | frozenset[str]) -> str:
    return ", ".join(sorted(features)) or "no features"


def verify_process(twin: TwinPlant, state: PlantState, steps: list[SkillStep], *,
                   product: ProductOrder | None = None, minimal: int | None = None,
                   deep: bool = False) -> list[str]:
    """The violations of a process plan (``[]`` if it is valid); see the module doc.

    With ``deep`` each step is also realised by the built-in operator from the state the
    previous steps leave, call by call: a step the plant could not carry out now (a full
    storage, an occupied module) is a violation too.
    """
    plant = twin.description
    out: list[str] = []
    if not steps:
        return ["the plan has no steps"]
    # -- static: modules, skills, parameters
    kinds: list[str | None] = []
    for i, step in enumerate(steps, start=1):
        mod = plant.module(step.module)
        if mod is None:
            out.append(f"step {i} ({step.skill}): there is no module {step.module!r} "
                       f"(modules: {', '.join(m.id for m in plant.modules)})")
            kinds.append(None)
            continue
        skill = mod.skill(step.skill)
        if skill is None:
            owners = [m.id for m in plant.modules if m.skill(step.skill)]
            where = f"; {step.skill} is a skill of {', '.join(owners)}" if owners else \
                f"; no module has a skill {step.skill}"
            out.append(f"step {i}: the {mod.name} ({mod.id}) has no skill {step.skill} "
                       f"(its skills: {', '.join(s.id for s in mod.skills) or 'none'}){where}")
            kinds.append(None)
            continue
        kinds.append(skill.kind)
        try:
            validate_params(step_parameters(mod, skill), step.params, plant)
        except ParameterError as exc:
            out.append(f"step {i} ({step.skill} on {step.module}): {exc}")
    if out:
        return out
    # -- the workpiece
    wp_id = steps[0].params.get("workpiece")
    home = None
    for wp, mod in stock(plant, state):
        if wp.id == wp_id:
            home = mod
    if wp_id is None or wp_id not in state.workpieces:
        return out + [f"step 1 ({steps[0].skill}): names no workpiece that exists "
                      f"(got {wp_id!r})"]
    initial = state.workpieces[str(wp_id)]
    loc_ref = state.location(initial.id)
    if home is None:
        where = f"{loc_ref.module}/{loc_ref.place}" if loc_ref else "nowhere"
        out.append(f"workpiece {initial.id} is not in stock in a storage (it is at {where})")
    if product is not None:
        out.extend(_fits_product(initial, product))
    if product is not None:
        if product.ships and kinds[-1] != "ship":
            out.append("the task asks to send the product out, but the plan does not end by "
                       "leaving the production area")
        if not product.ships and kinds[-1] == "ship":
            out.append("the plan ships the product out, but the task does not ask for that")
        out.extend(_honours(plant, steps, kinds, product))
    out.extend(_walk(twin, state, steps, kinds, initial, product))
    if not out and minimal is not None and len(steps) > minimal:
        label = "; ".join(_label(r) for r in _rule(plant, "only_necessary")) or "only necessary"
        out.append(f"{label}: the plan has {len(steps)} steps, but the task needs only "
                   f"{minimal}")
    if not out and deep:
        out.extend(_realisable(twin, state, steps))
    return out


def _realisable(twin: TwinPlant, state: PlantState, steps: list[SkillStep]) -> list[str]:
    """Realise every step with the built-in operator and apply its calls."""
    from flexprod.agents.operator_search import search_calls

    cur = state
    for i, step in enumerate(steps, start=1):
        try:
            calls = search_calls(twin, cur, step)
            for call in calls:
                cur = apply_call(twin.description, cur, step.module, call.action,
                                 call.params).state
        except (AgentError, PlantError) as exc:
            return [f"step {i} ({step.skill} on {step.module}) cannot be carried out from the "
                    f"current state: {exc}"]
    return []


def _fits_product(wp: WorkpieceState, product: ProductOrder) -> list[str]:
    out = []
    if product.workpiece is not None and wp.id != product.workpiece:
        out.append(f"the order names workpiece {product.workpiece}, but the plan uses {wp.id}")
    if product.material is not None and wp.material != product.material:
        out.append(f"the task asks for {product.material}, but workpiece {wp.id} is "
                   f"{wp.material}")
    if product.shape is not None and wp.shape != product.shape:
        out.append(f"the task asks for a {product.shape}, but workpiece {wp.id} is a "
                   f"{wp.shape}")
    if product.returned and not wp.returned:
        out.append(f"the task is about a returned product, but workpiece {wp.id} is not one")
    if not product.returned and product.workpiece is None:
        if wp.returned:
            out.append(f"workpiece {wp.id} is a returned product; the task asks for new "
                       "material")
        elif wp.features:
            out.append(f"workpiece {wp.id} is already processed ({', '.join(wp.features)}); "
                       "a new product is made from raw stock")
    return out


def _honours(plant: PlantDescription, steps: list[SkillStep], kinds: list[str | None],
             product: ProductOrder) -> list[str]:
    """Every parameter of the order is carried by the step that makes its feature, and the
    product is stored where the order says."""
    out = []
    for feature, params in product.features.items():
        for name, value in params.items():
            carriers = [(i, s) for i, (s, k) in enumerate(zip(steps, kinds, strict=True),
                                                          start=1)
                        if k == "process" and _adds(plant, s, feature)
                        and name in _order_names(plant, s)]
            for i, step in carriers:
                if step.params.get(name) != value:
                    got = step.params.get(name)
                    out.append(f"step {i} ({step.skill} on {step.module}): the order asks for "
                               f"{feature} with {name} {value}, the step carries "
                               + (f"{name} {got}" if got is not None else f"no {name}"))
    try:
        module, slot = resolve_destination(plant, product.destination)
    except OrderError as exc:
        return [*out, str(exc)]
    if kinds and kinds[-1] == "store":
        last = steps[-1]
        if product.destination is not None and last.module != module:
            out.append(f"the order asks for the product in {module}, the plan stores it in "
                       f"{last.module}")
        mod = plant.module(last.module)
        skill = mod.skill(last.skill) if mod else None
        dest = destination_parameter(mod, skill) if mod and skill else None
        if slot is not None and (dest is None or last.params.get(dest.name) != slot):
            out.append(f"the order asks for slot {slot}, the store step does not put the "
                       "product there")
    return out


def _adds(plant: PlantDescription, step: SkillStep, feature: str) -> bool:
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    return skill is not None and feature in skill.adds_features


def _order_names(plant: PlantDescription, step: SkillStep) -> set[str]:
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    return {p.name for p in order_parameters(mod, skill)} if mod and skill else set()


def _walk(twin: TwinPlant, state: PlantState, steps: list[SkillStep], kinds: list[str | None],
          initial: WorkpieceState, req: ProductOrder | None) -> list[str]:
    """Follow the workpiece step by step: where it is, what each step adds, what the order
    asks; the process rules are checked on the resulting history (:mod:`model.rules`)."""
    plant = twin.description
    out: list[str] = []
    ref = state.location(initial.id)
    loc = ref.module if ref else None
    features, checks = set(initial.features), set(initial.checks)
    fresh: set[str] = set()
    processed = False
    rework = set(req.rework) & set(initial.features) if req else set()
    redone: set[str] = set()
    ruled = {str(r.params["check"]) for r in plant.rules
             if r.kind in ("check_before_processing", "check_after_processing")}
    after = {str(r.params["check"]) for r in _rule(plant, "check_after_processing")}
    history: list[Happening] = []
    prev_kind: str | None = None
    ended_at: int | None = None
    for i, (step, kind) in enumerate(zip(steps, kinds, strict=True), start=1):
        mod = plant.module(step.module)
        assert mod is not None and kind is not None
        skill = mod.skill(step.skill)
        assert skill is not None
        tag = f"step {i} ({step.skill} on {step.module})"
        if ended_at is not None:
            out.append(f"{tag}: comes after the process ended with step {ended_at}")
            break
        wp = WorkpieceState(initial.id, initial.material, initial.shape, sorted(features),
                            sorted(checks), initial.returned)
        moved: tuple[str | None, str | None] = (None, None)
        made: set[str] = set()
        passed: set[str] = set()
        if kind == "retrieve":
            if i != 1:
                out.append(f"{tag}: a workpiece can only be retrieved at the start")
            elif loc != mod.id:
                out.append(f"{tag}: workpiece {initial.id} is not in the {mod.name}")
            moved, loc = (mod.id, mod.id), mod.id
        elif kind == "transport":
            src, dst = step.params.get("from"), step.params.get("to")
            if prev_kind == "transport":
                out.append(f"{tag}: a transport right after a transport is unnecessary")
            if src != loc:
                out.append(f"{tag}: takes the workpiece from {src}, but it is at {loc}")
            dmod = plant.module(str(dst))
            if dst == src:
                out.append(f"{tag}: transports from {src} to the same module")
            elif dmod is not None and is_mover(dmod):
                out.append(f"{tag}: the destination {dst} is not a production module")
            moved, loc = (str(src), str(dst)), str(dst)
        elif kind == "ship":
            src = step.params.get("from")
            if src != loc:
                out.append(f"{tag}: takes the product from {src}, but it is at {loc}")
            moved, ended_at = (str(src), OUTSIDE), i
        else:
            if loc != mod.id:  # reported by the transport rule on the history
                moved, loc = (loc, mod.id), mod.id
            failed = skill_applicable(skill, wp)
            if failed:
                out.append(f"{tag}: cannot be applied to {initial.id}: {'; '.join(failed)}")
            limit = material_limit_reason(mod, skill, initial.material)
            if limit is not None:
                out.append(f"{tag}: {limit}")
            if kind == "store":
                ended_at = i
                if moved == (None, None):
                    moved = (mod.id, mod.id)
            elif kind == "process":
                made = set(skill.adds_features)
                if made <= features and not made & rework - redone:
                    out.append(f"{tag}: adds nothing: the workpiece is already "
                               f"{_features_text(made)}")
                features |= made
                redone |= made & rework
                fresh, processed = set(), True
            elif kind == "check":
                passed = set(skill.adds_checks)
                wanted = ruled | (set(req.checks) if req is not None else set())
                if passed <= checks and passed <= fresh:
                    out.append(f"{tag}: adds nothing: the check was already passed")
                elif not passed & wanted and not (processed and passed & after):
                    out.append(f"{tag}: the check {_features_text(passed)} is not needed "
                               "by the task or the rules")
                checks |= passed
                fresh |= passed
        history.append(Happening(tag, frozenset({kind}), frozenset(made), frozenset(passed),
                                 *moved))
        prev_kind = kind
    out.extend(f"{_label(rule)}: {msg}" for rule, msg in rule_violations(plant, history,
                                                                         initial))
    if req is not None:
        want = set(initial.features) | set(req.features)
        if features != want:
            out.append(f"the product would be {_features_text(features)}, but the task asks "
                       f"for {_features_text(want)}")
        if rework - redone:
            out.append(f"the task asks to do {_features_text(rework - redone)} again, which "
                       "the plan does not")
        for check in req.checks:
            if check not in checks:
                out.append(f"the task asks for the check {check}, which the plan lacks")
    return out


def verify_operator(twin: TwinPlant, state: PlantState, step: SkillStep,
                    calls: list[FunctionalityCall], *, minimal: int | None = None,
                    necessary: bool = True) -> list[str]:
    """The violations of an operator plan for one skill step (``[]`` if it is valid).

    With ``necessary`` (the default, the twin's ``only_necessary`` rule) a valid plan that
    has more calls than the fewest the skill needs (``minimal``, else found by the built-in
    operator's search) is a violation too, naming each call the goal is reached without.
    """
    plant = twin.description
    mod = plant.module(step.module)
    if mod is None:
        return [f"there is no module {step.module!r}"]
    skill = mod.skill(step.skill)
    if skill is None:
        return [f"the {mod.name} has no skill {step.skill}"]
    if not calls:
        return ["the plan has no calls"]
    out: list[str] = []
    allowed = twin.allowed_urls
    for call in calls:
        tag = f"call {call.step} ({call.action})"
        func = mod.functionality(call.action)
        if func is None:
            out.append(f"{tag}: the {mod.name} has no functionality {call.action!r} (it has: "
                       f"{', '.join(f.name for f in mod.functionalities)})")
        expected = twin.url(mod.id, call.action)
        if call.url != expected:
            if call.url in allowed:
                out.append(f"{tag}: the URL \"{call.url}\" belongs to another functionality; "
                           f"the digital twin holds \"{expected}\" for {call.action}")
            else:
                out.append(f"{tag}: the URL \"{call.url}\" is not a URL the digital twin holds"
                           + (f"; use \"{expected}\"" if expected else ""))
        if func is not None and call.action not in skill.realised_by:
            out.append(f"{tag}: {call.action} is not one of the functionalities that realise "
                       f"{skill.id} ({', '.join(dict.fromkeys(skill.realised_by))})")
    if out:
        return out
    try:
        goal = goal_test(plant, state, step)
    except AgentError as exc:
        return [str(exc)]
    cur = state
    for call in calls:
        tag = f"call {call.step} ({call.action})"
        func = mod.functionality(call.action)
        assert func is not None
        try:
            params: dict[str, Any] = validate_params(func, call.params, plant)
        except ParameterError as exc:
            return out + [f"{tag}: {exc}"]
        failed = failed_preconditions(plant, cur, mod.id, call.action, params)
        if failed:
            return out + [f"{tag}: precondition not met: {'; '.join(failed)}"]
        try:
            cur = apply_call(plant, cur, mod.id, call.action, params).state
        except PlantError as exc:
            return out + [f"{tag}: {exc}"]
    must = effect_calls(plant, state, step)
    for name, value in given_params(plant, step).items():
        passed = [c for c in calls if name in c.params]
        if not any(c.params[name] == value for c in passed):
            got = ", ".join(f"call {c.step} ({c.action}) passes {c.params[name]}"
                            for c in passed) or "no call passes it"
            out.append(f"the step asks for {name} {value}: {got}")
    if out:
        return out
    if not goal(cur):
        out.append(f"after the last call the skill is not done: {describe_goal(plant, step)} "
                   "does not hold")
    elif must and not any(c.action in must for c in calls):
        out.append(f"{step.skill} must be carried out again, but the plan never calls "
                   f"{' or '.join(sorted(must))}")
    elif necessary:
        out.extend(_unnecessary_calls(twin, state, step, calls, goal, minimal))
    return out


def _runs(plant: PlantDescription, state: PlantState, module: str,
          calls: list[FunctionalityCall], goal: Any, must: frozenset[str]) -> bool:
    """Whether the calls run from the state (every precondition holds) and reach the goal."""
    if must and not any(c.action in must for c in calls):
        return False
    cur = state
    for call in calls:
        try:
            cur = apply_call(plant, cur, module, call.action, call.params).state
        except PlantError:
            return False
    return bool(goal(cur))


def _unnecessary_calls(twin: TwinPlant, state: PlantState, step: SkillStep,
                       calls: list[FunctionalityCall], goal: Any,
                       minimal: int | None) -> list[str]:
    """Calls the skill does not need: more than the fewest, each one named if it can go."""
    from flexprod.agents.operator_search import search_calls

    plant = twin.description
    if minimal is None:
        try:
            minimal = len(search_calls(twin, state, step))
        except (AgentError, PlantError):
            return []  # the search cannot tell; the plan itself is valid
    if len(calls) <= minimal:
        return []
    label = "; ".join(_label(r) for r in _rule(plant, "only_necessary")) or "only necessary"
    out = []
    for i, call in enumerate(calls):
        if _runs(plant, state, step.module, calls[:i] + calls[i + 1:], goal,
                 effect_calls(plant, state, step)):
            out.append(f"{label}: call {call.step} ({call.action}) is unnecessary: the skill's "
                       "goal is reached without it")
    if not out:
        out.append(f"{label}: the plan has {len(calls)} calls, but the skill needs only "
                   f"{minimal}")
    return out
