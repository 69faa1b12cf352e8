"""``flexprod bench`` through the whole stack: plant, AAS server, MES, agents, real HTTP.

A small suite with the built-in planner gives 100% on all three rates; ``--agent openai:…``
runs against a local fake OpenAI-compatible server whose first manager answer needs a repair
round, so the report shows the verifier's effect; and the full public suite with the planner.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from flexprod.bench.suite import case_stock, parse_suite
from flexprod.cli import app
from flexprod.model import initial_state, load_description
from testkit import FakeOpenAI

from .scripts import script_for

pytest.importorskip("flexprod.stack", reason="the stack (flexprod.stack) is not there yet")

PLANT = load_description()
runner = CliRunner()

SMALL = [
    {"id": "paper-hole", "task": "produce a steel sheet with a hole",
     "expect": {"outcome": "done", "material": "steel", "features": ["drilled"], "min_steps": 9},
     "tags": ["paper"]},
    {"id": "paper-returned",
     "task": "the customer returned a wood nameplate and said there should be a painted "
             "customer logo on the backside. The wood nameplate is now in the storage module.",
     "setup": {"workpieces": [{"id": "wp-ret", "material": "wood", "shape": "nameplate",
                               "location": "storage_1", "features": ["milled"],
                               "returned": True}]},
     "expect": {"outcome": "done", "features": ["milled", "painted_pattern"], "min_steps": 9},
     "tags": ["paper", "returned"]},
    {"id": "ship", "task": "make an aluminium nameplate and ship it to the customer",
     "expect": {"outcome": "done", "features": ["milled"], "location": "outside"},
     "tags": ["shipping"]},
    {"id": "polish-wood", "task": "polish a wooden board", "expect": {"outcome": "refused"},
     "tags": ["infeasible"]},
]


def _suite(tmp_path: Path, cases: list[dict[str, object]]) -> Path:
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(cases, sort_keys=False), encoding="utf-8")
    return path


def test_small_suite_with_planner_is_perfect(tmp_path: Path) -> None:
    suite = _suite(tmp_path, SMALL)
    res = runner.invoke(app, ["bench", "--suite", str(suite), "--agent", "planner", "--json",
                              "--report", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert (out["cases"], out["runs"]) == (4, 4)
    assert out["executable_rate"] == out["solved_rate"] == out["minimal_rate"] == 1.0, \
        [c["reasons"] for c in out["per_case"]]
    assert out["refused_correctly"] == 1.0
    ship = next(c for c in out["per_case"] if c["id"] == "ship")
    assert ship["min_steps"] == 8 and ship["steps"] == [8]  # the planner's optimum: T2 at the end
    assert out["p50_ms"] > 0 and out["p95_ms"] >= out["p50_ms"]
    assert out["tokens_in"] == 0 and out["llm_calls"] == 0
    report = (tmp_path / "rep" / "report.md").read_text()
    assert "None: every run was executable, solved and minimal." in report
    assert (tmp_path / "rep" / "rates.png").stat().st_size > 5000


def test_malformed_suite_fails_with_case_and_key(tmp_path: Path) -> None:
    bad = [dict(SMALL[0]), {"id": "typo", "task": "drill a hole into a wooden sheet",
                            "expect": {"outcome": "done", "featurs": ["drilled"]}}]
    res = runner.invoke(app, ["bench", "--suite", str(_suite(tmp_path, bad))])
    text = " ".join(res.output.split())  # the console may wrap long paths
    assert res.exit_code == 1
    assert "case 'typo': expect.featurs: unknown key 'featurs'" in text
    res = runner.invoke(app, ["bench", "--suite", str(tmp_path / "missing.yaml")])
    assert res.exit_code == 1 and "cannot read" in " ".join(res.output.split())


def test_openai_backend_against_a_fake_server(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    cases = [SMALL[0], SMALL[3]]
    hole = parse_suite(cases)[0]
    start = initial_state(PLANT.model_copy(update={"stock": case_stock(hole, PLANT)}))
    # first answer: the chain without the raw-material check (breaks rule R3), then the repair
    answers, _ = script_for(hole.task, PLANT, start,
                            flawed_first=["S1", "T1", "M1", "T1", "I3", "T1", "S2"])
    answers.append("Refused: wood cannot be polished (the CNC polishes steel and aluminium).")
    with FakeOpenAI(answers, when_out="Refused: the script ran out") as fake:
        monkeypatch.setenv("OPENAI_BASE_URL", fake.base_url)
        monkeypatch.setenv("OPENAI_API_KEY", "test")
        # the paper's mode, checked against the keyword reader's reading (the fake answers
        # chains, not orders)
        res = runner.invoke(app, ["bench", "--suite", str(_suite(tmp_path, cases)), "--agent",
                                  "openai:fake-model", "--mode", "plan", "--hint", "planner",
                                  "--json", "--report", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert len(fake.prompts) == len(answers) == 12
    assert out["executable_rate"] == out["solved_rate"] == out["minimal_rate"] == 1.0, \
        [c["reasons"] for c in out["per_case"]]
    backend = out["backends"]["openai:fake-model (plan, hint planner)"]
    assert (backend["backend"], backend["mode"], backend["hint"]) == (
        "openai:fake-model", "plan", "planner")
    assert backend["understood_by"] == {"keyword reader": 2}
    assert backend["llm_calls"] == 12 and out["tokens_in"] > 1000 and out["tokens_out"] > 50
    # before repair the hole plan skipped I1: executable on paper, but not solved
    first = backend["first_round"]
    assert first == {"runs": 2, "executable_rate": 1.0, "solved_rate": 0.5, "minimal_rate": 0.5}
    assert backend["mean_rounds"] == 1.5
    assert backend["repair"]["calls"] == 1 and backend["repair"]["tokens_in"] > 0
    report = (tmp_path / "rep" / "report.md").read_text()
    first_table = report.split("## First round beside the paper's")[1].split("## Final")[0]
    assert "| openai:fake-model (plan, hint planner) | 2 | 100% | 50% | 50% |" in first_table
    final_table = report.split("## Final rates")[1].split("##")[0]
    assert "| openai:fake-model (plan, hint planner) | 2 | 100% | 100% | 100% |" in final_table
    assert "text-davinci-003" not in final_table


@pytest.mark.slow  # the whole public suite through a real stack: ~30 s on 2 cores
def test_public_suite_with_planner_is_perfect() -> None:
    """The acceptance run: the whole public suite with the planner backend (about 25 s).

    Anything below 100% is a defect of the stack (agents, MES, plant), never of this test.
    """
    res = runner.invoke(app, ["bench", "--agent", "planner", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    failing = {c["id"]: c["reasons"] for c in out["per_case"]
               if min(c["executable_rate"], c["solved_rate"], c["minimal_rate"]) < 1}
    assert failing == {}
    assert out["executable_rate"] == out["solved_rate"] == out["minimal_rate"] == 1.0


def test_a_held_order_does_not_leak_into_the_next_run() -> None:
    """A held order keeps its workpiece claimed in the MES: the executor starts afresh."""
    from flexprod.bench.harness import run_case
    from flexprod.bench.stack_executor import StackExecutor
    from flexprod.plant.faults import FaultSpec

    only_steel = parse_suite([{
        "id": "one-steel", "task": "produce a steel sheet with a hole",
        "setup": {"stock": "empty", "workpieces": [
            {"id": "wp-steel-9", "material": "steel", "location": "storage_1"}]},
        "expect": {"outcome": "done", "features": ["drilled"], "min_steps": 9}}])[0]
    ex = StackExecutor("planner", PLANT, timeout_s=60)
    try:
        first_stack = ex.stack
        reset = first_stack.plant.reset

        def reset_with_fault(stock: object = None) -> None:
            reset(stock)  # type: ignore[arg-type]
            first_stack.plant.inject_fault(FaultSpec(module="cnc_1", functionality="drill",
                                                     mode="always", retryable=False))

        first_stack.plant.reset = reset_with_fault  # type: ignore[method-assign]
        broken = run_case(ex, only_steel, PLANT, 0)
        assert broken.outcome in ("held", "failed") and not broken.executable
        assert broken.reasons
        assert ex.stack is not first_stack  # started afresh
        again = run_case(ex, only_steel, PLANT, 1)
        assert (again.executable, again.solved, again.minimal) == (True, True, True), \
            again.reasons
    finally:
        ex.close()


def test_the_first_plan_is_read_from_the_orders_plan() -> None:
    from flexprod.bench.harness import FirstPlan
    from flexprod.bench.stack_executor import StackExecutor

    steps = [{"skill": "S1", "module": "storage_1", "params": {"workpiece": "wp-7"}},
             {"skill": "T1", "module": "robotino_7", "params": {"from": "storage_1"}}]
    detail = {"workpiece": "wp-1", "plan": {"outcome": "planned", "workpiece": "wp-1",
                                            "first_round": "planned",
                                            "first_round_steps": steps}}
    # the first round's own workpiece, not the final plan's
    assert StackExecutor._first_plan(detail, 2) == FirstPlan("planned", steps, "wp-7")
    refused = {"plan": {"outcome": "refused", "first_round": "unreadable"}}
    assert StackExecutor._first_plan(refused, 3) == FirstPlan("unreadable")
    # the model was asked but the order has no plan (the backend failed): unreadable
    assert StackExecutor._first_plan({"plan": None}, 1) == FirstPlan("unreadable")
    assert StackExecutor._first_plan({"plan": None}, 0) is None
