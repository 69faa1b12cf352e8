"""The judge on hand-made event logs: a correct run, and one log breaking each process rule."""

from __future__ import annotations

from typing import Any

import pytest

from flexprod.bench.judge import Observation, judge, rule_violations
from flexprod.bench.suite import Case, case_stock, parse_suite
from flexprod.model import PlantState, WorkpieceState, initial_state, load_description

PLANT = load_description()
WP = "wp-steel-1"
ROBOT = "robotino_7"


class Log:
    """Builds an event log the way the simulator writes it, one skill at a time."""

    def __init__(self, wp: str = WP, at: str = "storage_1/A1") -> None:
        self.wp = wp
        self.at = at
        self.home = at.partition("/")[2]
        self.events: list[dict[str, Any]] = []
        self.steps = 0

    def ev(self, module: str, func: str, *, to: str | None = None, feats: tuple[str, ...] = (),
           checks: tuple[str, ...] = (), wp: str | None = "") -> Log:
        moved_from = self.at if to else None
        if to:
            self.at = to
        self.events.append({
            "seq": len(self.events) + 1, "time_s": float(len(self.events)), "module": module,
            "component": None, "kind": "call", "functionality": func, "params": {},
            "workpiece": self.wp if wp == "" else wp, "message": "",
            "data": {"added_features": list(feats), "added_checks": list(checks),
                     "moved_from": moved_from, "moved_to": to, "duration_s": 1.0}})
        return self

    def retrieve(self) -> Log:
        self.steps += 1
        return self.ev("storage_1", "retrieve", to="storage_1/port")

    def store(self, slot: str | None = None) -> Log:
        self.steps += 1
        return self.ev("storage_1", "store", to=f"storage_1/{slot or self.home}")

    def transport(self, to: str) -> Log:
        self.steps += 1
        self.ev(ROBOT, "move_dock", wp=None).ev(ROBOT, "load", to=f"{ROBOT}/tray")
        self.ev(ROBOT, "undock").ev(ROBOT, "move_dock")
        return self.ev(ROBOT, "unload", to=f"{to}/port")

    def ship(self) -> Log:
        self.steps += 1
        self.ev(ROBOT, "move_dock", wp=None).ev(ROBOT, "load", to=f"{ROBOT}/tray")
        return self.ev(ROBOT, "undock").ev(ROBOT, "leave_area", to="outside")

    def check(self, func: str, check: str) -> Log:
        self.steps += 1
        return self.ev("inspection_1", func, checks=(check,))

    def drill(self) -> Log:
        self.steps += 1
        for f in ("clamp", "close_door", "select_tool", "start_spindle"):
            self.ev("cnc_1", f)
        self.ev("cnc_1", "drill", feats=("drilled",))
        for f in ("stop_spindle", "open_door", "unclamp"):
            self.ev("cnc_1", f)
        return self

    def paint_logo(self) -> Log:
        self.steps += 1
        self.ev("painting_1", "select_color").ev("painting_1", "print_pattern",
                                                  feats=("painted_pattern",))
        return self.ev("painting_1", "dry")


def raw(log: Log) -> Log:
    return log.retrieve().transport("inspection_1").check("check_raw_material",
                                                           "raw_material_checked")


def finish(log: Log) -> Log:
    return log.transport("inspection_1").check("test_quality", "quality_tested") \
        .transport("storage_1").store()


def hole_log() -> Log:
    """The paper's plan S1 T1 I1 T1 M1 T1 I3 T1 S2, call by call."""
    return finish(raw(Log()).transport("cnc_1").drill())


HOLE = parse_suite([{"id": "hole", "task": "produce a steel sheet with a hole",
                     "expect": {"outcome": "done", "material": "steel",
                                "features": ["drilled"], "min_steps": 9}}])[0]


def _replay(start: PlantState, events: list[dict[str, Any]]) -> PlantState:
    """The state a log's call events leave: what they added, where they moved each piece."""
    state = start.copy()
    for ev in events:
        wp = state.workpieces.get(ev["workpiece"]) if ev["workpiece"] else None
        if wp is None:
            continue
        wp.features += [f for f in ev["data"]["added_features"] if f not in wp.features]
        wp.checks += [c for c in ev["data"]["added_checks"] if c not in wp.checks]
        src, dst = ev["data"]["moved_from"], ev["data"]["moved_to"]
        if dst:
            m, _, p = src.partition("/")
            state.places[m][p] = None
            if dst == "outside":
                state.outside.append(wp.id)
            else:
                m, _, p = dst.partition("/")
                state.places[m][p] = wp.id
    state.check_invariant()
    return state


def observe(case: Case, log: Log, outcome: str = "done",
            extra: list[dict[str, Any]] | None = None) -> Observation:
    """The final state follows from the log: the product's features, checks and place."""
    stock = case_stock(case, PLANT)
    desc = PLANT.model_copy(update={"stock": stock})
    start = initial_state(desc)
    initial = {k: WorkpieceState.from_dict(w.to_dict()) for k, w in start.workpieces.items()}
    state = _replay(start, [ev for ev in log.events if ev["workpiece"] == log.wp])
    return Observation(outcome=outcome, final_state=state, events=log.events + (extra or []),
                       initial=initial, steps=log.steps)


def violations(log: Log, wp: WorkpieceState | None = None) -> list[str]:
    init = wp or WorkpieceState(id=log.wp, material="steel")
    return rule_violations(PLANT, log.events, log.wp, init)


def test_paper_plan_is_executable_solved_minimal() -> None:
    log = hole_log()
    assert log.steps == 9
    assert violations(log) == []
    verdict = judge(HOLE, PLANT, observe(HOLE, log))
    assert (verdict.executable, verdict.solved, verdict.minimal) == (True, True, True), verdict
    assert verdict.product == WP and verdict.steps == 9


def test_not_minimal_with_an_extra_step() -> None:
    log = finish(raw(Log()).check("test_quality", "quality_tested").transport("cnc_1").drill())
    verdict = judge(HOLE, PLANT, observe(HOLE, log))
    assert verdict.solved and not verdict.minimal
    assert "10 skill steps, the fewest possible is 9" in verdict.reasons


def test_min_steps_from_the_planner_when_the_case_has_none() -> None:
    case = HOLE.model_copy(update={"expect": HOLE.expect.model_copy(update={"min_steps": None})})
    assert judge(case, PLANT, observe(case, hole_log()), min_steps=9).minimal
    assert not judge(case, PLANT, observe(case, hole_log()), min_steps=8).minimal
    unknown = judge(case, PLANT, observe(case, hole_log()))
    assert unknown.solved and not unknown.minimal


def test_rule_starts_with() -> None:
    # the product starts on the inspection table: the first movement is a transport
    log = Log(at="inspection_1/port").check("check_raw_material", "raw_material_checked")
    log = finish(log.transport("cnc_1").drill())
    found = violations(log)
    assert any(v.startswith("R1 (starts_with)") for v in found), found
    assert not any(v.startswith("R1b") for v in found)


def test_rule_ends_with() -> None:
    log = raw(Log()).transport("cnc_1").drill().transport("inspection_1") \
        .check("test_quality", "quality_tested").transport("storage_1")
    found = violations(log)
    assert any(v.startswith("R1b (ends_with)") for v in found), found
    verdict = judge(HOLE, PLANT, observe(HOLE, log))
    assert not verdict.solved
    assert any("expected it in storage_1" in r for r in verdict.reasons)


def test_rule_transport_between_modules() -> None:
    log = raw(Log())
    log.steps += 1
    log.ev("inspection_1", "check_raw_material", to="cnc_1/port")  # teleported
    log = finish(log.drill())
    found = violations(log)
    assert any(v.startswith("R2 (transport_between_modules)") and "inspection_1 to cnc_1" in v
               for v in found), found


def test_rule_raw_material_check_before_processing() -> None:
    log = finish(Log().retrieve().transport("cnc_1").drill())
    found = violations(log)
    assert [v for v in found if v.startswith("R3")], found
    assert not [v for v in found if v.startswith("R4")]
    verdict = judge(HOLE, PLANT, observe(HOLE, log))
    assert verdict.executable and not verdict.solved and not verdict.minimal


def test_rule_check_of_a_returned_product() -> None:
    returned = WorkpieceState(id=WP, material="wood", features=["milled"], returned=True)
    log = finish(Log().retrieve().transport("painting_1").paint_logo())
    found = violations(log, returned)
    assert [v for v in found if v.startswith("R4")] and not [v for v in found
                                                             if v.startswith("R3")], found
    good = finish(Log().retrieve().transport("inspection_1")
                  .check("check_faulty_material", "faulty_checked")
                  .transport("painting_1").paint_logo())
    assert violations(good, returned) == []


def test_rule_quality_test_after_processing() -> None:
    # no I3 at all
    log = raw(Log()).transport("cnc_1").drill().transport("storage_1").store()
    assert [v for v in violations(log) if v.startswith("R5")]
    # I3 only before processing
    log = raw(Log()).check("test_quality", "quality_tested").transport("cnc_1").drill() \
        .transport("storage_1").store()
    assert [v for v in violations(log) if v.startswith("R5")]
    # the check after storing does not count
    log = raw(Log()).transport("cnc_1").drill().transport("storage_1").store()
    log.ev("inspection_1", "test_quality", checks=("quality_tested",))
    found = [v for v in violations(log) if v.startswith("R5")]
    assert found and "after the product was stored" in found[0]


def test_rule_painting_after_cnc() -> None:
    log = finish(raw(Log()).transport("painting_1").paint_logo().transport("cnc_1").drill())
    found = [v for v in violations(log) if v.startswith("R6")]
    assert found and "drilled" in found[0]
    ok = finish(raw(Log()).transport("cnc_1").drill().transport("painting_1").paint_logo())
    assert violations(ok) == []
    # a returned product that is already painted must not be drilled afterwards
    painted = WorkpieceState(id=WP, material="steel", features=["painted_pattern"],
                             returned=True)
    log = finish(Log().retrieve().transport("inspection_1")
                 .check("check_faulty_material", "faulty_checked").transport("cnc_1").drill())
    assert [v for v in violations(log, painted) if v.startswith("R6")]


def test_wrong_features_and_material() -> None:
    log = finish(raw(Log()).transport("cnc_1").drill().transport("painting_1").paint_logo())
    verdict = judge(HOLE, PLANT, observe(HOLE, log))
    assert verdict.executable and not verdict.solved
    assert any("expected [drilled]" in r for r in verdict.reasons)
    wood = finish(raw(Log(wp="wp-wood-1", at="storage_1/A7")).transport("cnc_1").drill())
    verdict = judge(HOLE, PLANT, observe(HOLE, wood))
    assert any("is wood, expected steel" in r for r in verdict.reasons)


def test_one_of_feature_sets() -> None:
    case = parse_suite([{"id": "logo", "task": "a steel sheet with a logo",
                         "expect": {"outcome": "done",
                                    "one_of": [["painted_pattern"], ["engraved_pattern"]],
                                    "min_steps": 9}}])[0]
    log = finish(raw(Log()).transport("painting_1").paint_logo())
    assert judge(case, PLANT, observe(case, log)).minimal


def test_shipping() -> None:
    case = parse_suite([{"id": "ship", "task": "drill a steel sheet and ship it",
                         "expect": {"outcome": "done", "features": ["drilled"],
                                    "location": "outside", "min_steps": 8}}])[0]
    log = raw(Log()).transport("cnc_1").drill().transport("inspection_1") \
        .check("test_quality", "quality_tested").ship()
    assert log.steps == 8
    verdict = judge(case, PLANT, observe(case, log))
    assert verdict.minimal, verdict.reasons
    stored = judge(case, PLANT, observe(case, hole_log()))
    assert not stored.solved and any("expected it shipped" in r for r in stored.reasons)


def test_returned_product_must_be_the_setup_piece() -> None:
    case = parse_suite([{"id": "ret", "task": "the returned nameplate needs a painted logo",
                         "setup": {"workpieces": [{"id": "wp-ret", "material": "wood",
                                                   "shape": "nameplate", "location": "storage_1",
                                                   "features": ["milled"], "returned": True}]},
                         "expect": {"outcome": "done", "features": ["milled", "painted_pattern"],
                                    "min_steps": 9}}])[0]
    slot = next(w.location.place for w in case_stock(case, PLANT) if w.id == "wp-ret")
    good = Log(wp="wp-ret", at=f"storage_1/{slot}").retrieve().transport("inspection_1") \
        .check("check_faulty_material", "faulty_checked").transport("painting_1").paint_logo()
    good = finish(good)
    assert judge(case, PLANT, observe(case, good)).minimal
    # a fresh piece milled and painted has the features but is not the returned product
    fresh = Log(wp="wp-wood-1", at="storage_1/A7").retrieve().transport("inspection_1") \
        .check("check_raw_material", "raw_material_checked").transport("cnc_1")
    fresh.steps += 1
    fresh.ev("cnc_1", "mill", feats=("milled",))
    fresh = finish(fresh.transport("painting_1").paint_logo())
    verdict = judge(case, PLANT, observe(case, fresh))
    assert not verdict.solved and any("not the returned product" in r for r in verdict.reasons)


def test_refused_call_is_not_executable() -> None:
    bad = {"seq": 99, "kind": "refused", "module": "cnc_1", "functionality": "start_spindle",
           "workpiece": WP, "message": "the door must be closed", "data": {}}
    verdict = judge(HOLE, PLANT, observe(HOLE, hole_log(), extra=[bad]))
    assert not verdict.executable and not verdict.solved
    assert any("door must be closed" in r for r in verdict.reasons)
    failed = judge(HOLE, PLANT, observe(HOLE, raw(Log()), outcome="failed"))
    assert not failed.executable and not failed.solved


REFUSE = parse_suite([{"id": "polish-wood", "task": "polish a wooden board",
                       "expect": {"outcome": "refused"}}])[0]


def test_refusals() -> None:
    verdict = judge(REFUSE, PLANT, observe(REFUSE, Log(), outcome="refused"))
    assert (verdict.executable, verdict.solved, verdict.minimal) == (True, True, True)
    # calls executed although the order was refused
    ran = judge(REFUSE, PLANT, observe(REFUSE, Log().retrieve(), outcome="refused"))
    assert not ran.solved
    # the order was carried out instead of refused
    done = judge(REFUSE, PLANT, observe(REFUSE, hole_log()))
    assert not done.solved and any("expected a refusal" in r for r in done.reasons)
    # a feasible task refused: no executable plan
    feasible = judge(HOLE, PLANT, observe(HOLE, Log(), outcome="refused"))
    assert not feasible.executable and not feasible.solved


def _run_on_simulator(steps: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], PlantState,
                                                             list[str]]:
    """Carry out skill steps call by call on the real simulator; its own event log back."""
    import asyncio

    from flexprod.agents.operator_search import search_calls
    from flexprod.agents.types import SkillStep
    from flexprod.errors import PlantError
    from flexprod.plant.simulator import SimulatedPlant
    from flexprod.twin.view import twin_from_description

    plant = SimulatedPlant(PLANT, time_scale="instant")
    twin = twin_from_description(PLANT, "http://127.0.0.1:1")
    refused: list[str] = []

    async def go() -> None:
        for raw in steps:
            step = SkillStep(**raw)
            for call in search_calls(twin, plant.state, step):
                try:
                    await plant.call(step.module, call.action, call.params)
                except PlantError as exc:
                    refused.append(str(exc))

    asyncio.run(go())
    return [e.to_dict() for e in plant.events.since(0)], plant.state, refused


def test_judge_reads_the_simulators_own_event_log() -> None:
    """The record format the judge reads is the plant's, not only the hand-made one."""
    pytest.importorskip("flexprod.plant.simulator", reason="the simulator is not there yet")
    good = [
        {"skill": "S1", "module": "storage_1", "params": {"workpiece": WP}},
        {"skill": "T1", "module": ROBOT, "params": {"from": "storage_1", "to": "inspection_1"}},
        {"skill": "I1", "module": "inspection_1"},
        {"skill": "T1", "module": ROBOT, "params": {"from": "inspection_1", "to": "cnc_1"}},
        {"skill": "M1", "module": "cnc_1"},
        {"skill": "T1", "module": ROBOT, "params": {"from": "cnc_1", "to": "inspection_1"}},
        {"skill": "I3", "module": "inspection_1"},
        {"skill": "T1", "module": ROBOT, "params": {"from": "inspection_1", "to": "storage_1"}},
        {"skill": "S2", "module": "storage_1", "params": {"workpiece": WP}},
    ]
    initial = {k: WorkpieceState.from_dict(w.to_dict())
               for k, w in initial_state(PLANT).workpieces.items()}
    events, state, refused = _run_on_simulator(good)
    assert refused == []
    obs = Observation("done", state, events, initial, steps=9, product=WP)
    verdict = judge(HOLE, PLANT, obs)
    assert (verdict.executable, verdict.solved, verdict.minimal) == (True, True, True), \
        verdict.reasons
    # the same plant without the raw-material check: the log shows R3 broken
    skip = [good[0], {"skill": "T1", "module": ROBOT,
                      "params": {"from": "storage_1", "to": "cnc_1"}}, *good[4:]]
    events, state, refused = _run_on_simulator(skip)
    assert refused == []
    verdict = judge(HOLE, PLANT, Observation("done", state, events, initial, steps=7,
                                             product=WP))
    assert verdict.executable and not verdict.solved
    assert [r for r in verdict.reasons if r.startswith("R3")], verdict.reasons


def test_the_product_is_read_from_the_event_log_not_the_mes() -> None:
    """The MES naming another workpiece does not change what the plant saw produced."""
    log = hole_log()
    obs = observe(HOLE, log)
    other = next(w for w in obs.initial if w != WP)
    obs.product = other  # a wrong word from the MES
    verdict = judge(HOLE, PLANT, obs)
    assert verdict.product == WP
    assert (verdict.executable, verdict.solved, verdict.minimal) == (True, True, True), \
        verdict.reasons
    # with no call on any workpiece, the MES's word is all there is
    empty = Observation("done", obs.final_state, [], obs.initial, steps=0, product=other)
    assert judge(HOLE, PLANT, empty).product == other


# --- orders as data: parameters, quantities, several products, stock pieces, slots, kinds ----


def coat(log: Log, **params: Any) -> Log:
    """P1 (coat) with the parameters the plant applied on its calls."""
    log.steps += 1
    log.ev("painting_1", "select_color").ev("painting_1", "coat", feats=("coated",))
    log.ev("painting_1", "dry")
    for ev in log.events[-3:]:
        ev["params"] = dict(params)
    return log


def observe_all(case: Case, logs: list[Log], outcome: str = "done",
                products: list[str] | None = None) -> Observation:
    """Like :func:`observe`, for logs of several workpieces (in the order given)."""
    stock = case_stock(case, PLANT)
    start = initial_state(PLANT.model_copy(update={"stock": stock}))
    initial = {k: WorkpieceState.from_dict(w.to_dict()) for k, w in start.workpieces.items()}
    events = [ev for log in logs for ev in log.events]
    state = _replay(start, events)
    return Observation(outcome=outcome, final_state=state, events=events, initial=initial,
                       steps=sum(log.steps for log in logs), products=products)


def one(expect: dict[str, Any], task: str = "a task") -> Case:
    return parse_suite([{"id": "c", "task": task, "expect": expect}])[0]


def coat_log(wp: str = "wp-plastic-1", at: str = "storage_1/B2", **params: Any) -> Log:
    return finish(coat(raw(Log(wp=wp, at=at)).transport("painting_1"), **params))


def test_params_are_read_from_the_event_log() -> None:
    case = one({"outcome": "done", "material": "plastic", "features": ["coated"],
                "params": {"coated": {"color": "red"}}, "min_steps": 9})
    good = judge(case, PLANT, observe(case, coat_log(color="red")))
    assert (good.executable, good.solved, good.minimal) == (True, True, True), good.reasons
    wrong = judge(case, PLANT, observe(case, coat_log(color="blue")))
    assert not wrong.solved
    assert any("coated color: expected red, the plant applied blue" in r
               for r in wrong.reasons), wrong.reasons
    none = judge(case, PLANT, observe(case, coat_log()))
    assert not none.solved and any("applied none" in r for r in none.reasons)


def test_numeric_params_have_a_small_tolerance() -> None:
    case = one({"outcome": "done", "features": ["coated"],
                "params": {"coated": {"thickness_um": 80}}, "min_steps": 9})
    assert judge(case, PLANT, observe(case, coat_log(thickness_um=80.00001))).solved
    assert judge(case, PLANT, observe(case, coat_log(thickness_um="80"))).solved
    off = judge(case, PLANT, observe(case, coat_log(thickness_um=81)))
    assert not off.solved and any("thickness_um" in r for r in off.reasons)


def _steel(i: int) -> Log:
    return finish(raw(Log(wp=f"wp-steel-{i}", at=f"storage_1/A{i}")).transport("cnc_1").drill())


def test_quantity_counts_the_products_made() -> None:
    case = one({"outcome": "done", "material": "steel", "features": ["drilled"],
                "quantity": 2, "min_steps": 18})
    both = judge(case, PLANT, observe_all(case, [_steel(1), _steel(2)]))
    assert (both.executable, both.solved, both.minimal) == (True, True, True), both.reasons
    assert both.products == ["wp-steel-1", "wp-steel-2"] and both.steps == 18
    half = judge(case, PLANT, observe_all(case, [_steel(1)]))
    assert not half.solved
    assert any("made 1 product(s) (wp-steel-1), expected 2" in r for r in half.reasons)
    # each product is judged like the single product
    bad = finish(raw(Log(wp="wp-steel-2", at="storage_1/A2")))
    mixed = judge(case, PLANT, observe_all(case, [_steel(1), bad]))
    assert not mixed.solved and any("'wp-steel-2' has features []" in r
                                    for r in mixed.reasons), mixed.reasons


def test_several_products_match_in_any_order() -> None:
    case = one({"outcome": "done", "min_steps": 18, "products": [
        {"material": "aluminium", "features": ["drilled"]},
        {"material": "steel", "features": ["drilled"]}]})
    alu = finish(raw(Log(wp="wp-alu-1", at="storage_1/A4")).transport("cnc_1").drill())
    verdict = judge(case, PLANT, observe_all(case, [_steel(1), alu]))
    assert (verdict.executable, verdict.solved, verdict.minimal) == (True, True, True), \
        verdict.reasons
    two_steel = judge(case, PLANT, observe_all(case, [_steel(1), _steel(2)]))
    assert not two_steel.solved
    assert any("expected aluminium" in r for r in two_steel.reasons), two_steel.reasons


def test_the_named_workpiece_must_be_the_product() -> None:
    case = one({"outcome": "done", "features": ["drilled"], "workpiece": "wp-steel-2",
                "min_steps": 9})
    assert judge(case, PLANT, observe(case, _steel(2))).solved
    other = judge(case, PLANT, observe(case, _steel(1)))
    assert not other.solved
    assert any("expected it made from 'wp-steel-2'" in r for r in other.reasons)


def test_a_foreign_workpiece_touched_is_named() -> None:
    # the order also took wp-alu-1 out and put it back: not one of its products
    stray = Log(wp="wp-alu-1", at="storage_1/A4").retrieve().store()
    obs = observe_all(HOLE, [hole_log(), stray], products=[WP])
    verdict = judge(HOLE, PLANT, obs)
    assert verdict.executable and not verdict.solved
    assert any("a call worked on 'wp-alu-1', which is not one of the order's products" in r
               for r in verdict.reasons), verdict.reasons
    # without the MES's word, the count shows it (it ended stored, like a product)
    blind = judge(HOLE, PLANT, observe_all(HOLE, [hole_log(), stray]))
    assert not blind.solved and any("made 2 product(s)" in r for r in blind.reasons)
    # the MES naming a product no call worked on
    ghost = judge(HOLE, PLANT, observe_all(HOLE, [hole_log()], products=[WP, "wp-steel-2"]))
    assert not ghost.solved
    assert any("names 'wp-steel-2' a product, but no call" in r for r in ghost.reasons)


def test_location_may_be_a_slot() -> None:
    case = one({"outcome": "done", "features": ["drilled"], "location": "storage_1/B8",
                "min_steps": 9})
    log = raw(Log()).transport("cnc_1").drill().transport("inspection_1") \
        .check("test_quality", "quality_tested").transport("storage_1").store("B8")
    assert judge(case, PLANT, observe(case, log)).minimal
    home = judge(case, PLANT, observe(case, hole_log()))
    assert not home.solved
    assert any("storage_1/A1, expected it in storage_1/B8" in r for r in home.reasons)


def test_refusal_kind_must_match() -> None:
    case = one({"outcome": "refused", "refusal": "material"})
    obs = observe(case, Log(), outcome="refused")
    obs.kind = "material"
    good = judge(case, PLANT, obs)
    assert good.solved and good.refusal_expected == good.refusal_kind == "material"
    obs.kind = "parameter"
    wrong = judge(case, PLANT, obs)
    assert wrong.executable and not wrong.solved
    assert "refused as parameter, expected a refusal of kind material" in wrong.reasons
    obs.kind = None
    unknown = judge(case, PLANT, obs)
    assert not unknown.solved and any("refused as unknown" in r for r in unknown.reasons)
    # a case without a refusal kind accepts any
    assert judge(REFUSE, PLANT, obs).solved


def test_steps_are_counted_from_the_event_log() -> None:
    from flexprod.bench.judge import log_steps

    log = hole_log()
    assert log_steps(PLANT, log.events) == 9
    obs = observe(HOLE, log)
    obs.steps = 7  # the MES's count is wrong: the log decides
    verdict = judge(HOLE, PLANT, obs)
    assert verdict.steps == 9 and verdict.minimal
    assert "the MES reported 7 skill steps, the event log shows 9" in verdict.reasons
    # an extra step the MES did not count still makes the run not minimal
    extra = finish(raw(Log()).check("test_quality", "quality_tested").transport("cnc_1")
                   .drill())
    obs = observe(HOLE, extra)
    obs.steps = 9
    v = judge(HOLE, PLANT, obs)
    assert v.solved and not v.minimal and v.steps == 10
    # a skill begun and never completed (a log on paper): the MES's count is used
    paper = [e for e in log.events if e["functionality"] != "unclamp"]
    assert log_steps(PLANT, paper) is None
    obs = observe(HOLE, log)
    obs.events, obs.steps = paper, 9
    assert judge(HOLE, PLANT, obs).steps == 9
    obs.count_steps, obs.events, obs.steps = False, log.events, 4
    assert judge(HOLE, PLANT, obs).steps == 4
