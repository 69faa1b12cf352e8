"""Honest reports: first-round rates beside the paper's, final rates apart, per backend and
mode; what the verifier caught and repair recovered; cost per order; prompt examples out.

The paper's 96% / 88% / 6% are text-davinci-003's raw answers with no verifier: only the
first round (the model alone) may stand beside them. Cases whose task is a worked example of
the manager prompt are marked and left out of every rate.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from flexprod.bench.harness import is_example, normalise_task, prompt_examples
from flexprod.bench.report import render_markdown
from flexprod.bench.results import PAPER, RoundRates, RunResult, summarize_all
from flexprod.bench.suite import parse_suite
from flexprod.cli import app
from flexprod.model import load_description

pytest.importorskip("flexprod.stack", reason="the stack (flexprod.stack) is not there yet")

PLANT = load_description()
runner = CliRunner()
EXAMPLE = prompt_examples(PLANT)[0]


def _features(task: str) -> list[str]:
    from flexprod.agents.planner import plan_task
    from flexprod.model import initial_state
    from flexprod.twin.view import twin_from_description

    res = plan_task(task, twin_from_description(PLANT, "http://127.0.0.1:1"),
                    initial_state(PLANT))
    return sorted(res.target_features)


SMALL: list[dict[str, Any]] = [
    {"id": "the-example", "task": EXAMPLE.upper() + ".",  # the prompt's own example
     "expect": {"outcome": "done", "features": _features(EXAMPLE)}},
    {"id": "alu-hole", "task": "produce an aluminium sheet with a hole",
     "expect": {"outcome": "done", "material": "aluminium", "features": ["drilled"],
                "min_steps": 9}},
    {"id": "red", "task": "make a steel sheet with an 8 mm hole, coated red",
     "expect": {"outcome": "done", "features": ["coated", "drilled"],
                "params": {"drilled": {"diameter_mm": 8}, "coated": {"color": "red"}}}},
    {"id": "ship", "task": "make an aluminium nameplate and ship it to the customer",
     "expect": {"outcome": "done", "features": ["milled"], "location": "outside"}},
    {"id": "polish-wood", "task": "polish a wooden board", "expect": {"outcome": "refused"}},
]


def _suite(tmp_path: Path, cases: list[dict[str, object]]) -> Path:
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(cases, sort_keys=False), encoding="utf-8")
    return path


def test_examples_are_recognised_through_case_and_whitespace() -> None:
    assert normalise_task("  Produce a Steel\n sheet   with a hole. ") == \
        "produce a steel sheet with a hole"
    cases = parse_suite(SMALL[:2] + [{"id": "seq", "sequence": ["drill a hole into a steel "
                                                                 "sheet", EXAMPLE],
                                      "expect": {"outcome": "done",
                                                 "features": ["drilled"]}}])
    assert [is_example(c, [EXAMPLE]) for c in cases] == [True, False, True]


def test_bench_with_mutate_reports_catches_repairs_and_both_rates(tmp_path: Path) -> None:
    """The acceptance run on a small suite: every mutated answer caught before the plant,
    repair rate and its cost, first-round and final rates apart, per backend and mode, the
    prompt's example left out (about 15 s)."""
    res = runner.invoke(app, ["bench", "--suite", str(_suite(tmp_path, SMALL)), "--agent",
                              "mutate:0.3:planner", "--samples", "2", "--mode", "plan",
                              "--mode", "understand", "--json", "--report",
                              str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["left_out"]["cases"] == ["the-example"] and out["left_out"]["runs"] == 4
    assert (out["cases"], out["runs"]) == (4, 16)  # the example is in no rate or total
    assert next(c for c in out["per_case"] if c["id"] == "the-example")["example"] is True
    assert set(out["backends"]) == {"mutate:0.3:planner (plan)",
                                    "mutate:0.3:planner (understand)"}
    plan = out["backends"]["mutate:0.3:planner (plan)"]
    assert (plan["mode"], plan["understood_by"]) == ("plan", {"model": 8})
    m = plan["mutation"]
    assert m["answers"] > 5 and m["parser"] + m["verifier"] > 0
    assert m["escaped"] == 0 and m["executed_with_mutation"] == 0 and m["catch_rate"] == 1.0
    assert m["sent_back"] > 0 and m["repair_rate"] is not None and m["recovered"] > 0
    assert plan["repair"]["calls"] > 0 and plan["repair"]["tokens_in"] > 0
    for group in out["backends"].values():
        assert group["mutation"] is None or group["mutation"]["escaped"] == 0
        # first round (the model alone) and final (after repair) are kept apart
        assert group["first_round"]["runs"] == 8 and group["final"]["runs"] == 8
        assert group["cost"]["orders"] == 8 and group["cost"]["tokens_in_per_order"] > 0
        assert group["cost"]["latency_ms_per_order"] > 0
    report = (tmp_path / "rep" / "report.md").read_text()
    first = report.split("## First round beside the paper's")[1].split("## Final rates")[0]
    final = report.split("## Final rates")[1].split("\n## ")[0]
    assert f"| paper ({PAPER['model']}, no verifier) | 50 | 96% | 88% | 6% |" in first
    assert "mutate:0.3:planner (plan)" in first and "mutate:0.3:planner (plan)" in final
    assert PAPER["model"] not in final and "not to be set beside" in final
    caught = report.split("## What the verifier caught before the plant")[1]
    assert "| mutate:0.3:planner (plan) |" in caught and "| 100% |" in caught
    assert "## What repair recovered" in report and "## Cost per order" in report
    assert "## Prompt examples (not rated)" in report and "| the-example |" in report
    assert "`the-example`" in report.split("## First round")[0]  # said up front


def test_bench_rejects_an_unknown_mode_or_hint(tmp_path: Path) -> None:
    suite = str(_suite(tmp_path, SMALL[1:2]))
    res = runner.invoke(app, ["bench", "--suite", suite, "--mode", "dream"])
    assert res.exit_code == 64 and "unknown mode" in res.output
    res = runner.invoke(app, ["bench", "--suite", suite, "--hint", "oracle"])
    assert res.exit_code == 64 and "unknown hint" in res.output


def _run(case: str, backend: str, *, mode: str | None = None, ok: bool = True,
         first: bool | None = None, example: bool = False, **extra: object) -> RunResult:
    r = RunResult(case_id=case, sample=0, backend=backend, tags=["t"], expected="done",
                  outcome="done" if ok else "failed", executable=ok, solved=ok, minimal=ok,
                  mode=mode, example=example, latency_ms=10.0, llm_calls=4, tokens_in=400,
                  tokens_out=40, **extra)  # type: ignore[arg-type]
    if first is not None:
        r.first_round = RoundRates(first, first, first)
    return r


def test_rates_are_grouped_by_backend_and_mode_and_examples_left_out() -> None:
    runs = [_run("a", "m", mode="plan", first=False),
            _run("b", "m", mode="plan", first=True),
            _run("a", "m", mode="understand", first=True),
            _run("x", "m", mode="plan", ok=False, first=False, example=True),
            _run("a", "planner", first=True)]
    s = summarize_all(runs)
    assert list(s["backends"]) == ["m (plan)", "m (understand)", "planner"]
    plan = s["backends"]["m (plan)"]
    assert plan["runs"] == 2 and plan["solved_rate"] == 1.0  # the failed example is left out
    assert plan["first_round"]["solved_rate"] == 0.5 and plan["final"]["solved_rate"] == 1.0
    assert plan["cost"] == {"orders": 2, "llm_calls_per_order": 4.0,
                            "tokens_in_per_order": 400.0, "tokens_out_per_order": 40.0,
                            "latency_ms_per_order": 10.0, "p50_ms": 10.0, "p95_ms": 10.0}
    assert s["left_out"] == {"cases": ["x"], "runs": 1,
                             "why": "the task is one of the manager prompt's worked examples"}
    assert s["runs"] == 4 and s["mutation"] is None
    text = render_markdown(s, runs, chart=None)
    first = text.split("## First round beside the paper's")[1].split("## Final rates")[0]
    assert "| m (plan) | 2 | 50% | 50% | 50% |" in first and PAPER["model"] in first
    final = text.split("## Final rates")[1].split("\n## ")[0]
    assert "| m (plan) | 2 | 100% | 100% | 100% |" in final and PAPER["model"] not in final
    assert "## Failures (0 of 4 runs)" in text and "| x | m (plan) |" in text


def test_mutation_totals() -> None:
    fates = [{"stage": "manager", "kind": "drop_step", "round": 1, "fate": "verifier"},
             {"stage": "operator", "kind": "foreign_url", "round": 1, "fate": "verifier"},
             {"stage": "manager", "kind": "prose", "round": 1, "fate": "read"},
             {"stage": "operator", "kind": "swap_steps", "round": 1, "fate": "escaped"}]
    exchanges = [{"stage": "manager", "rounds": 2, "mutated": True, "sent_back": True,
                  "recovered": True},
                 {"stage": "operator", "rounds": 3, "mutated": True, "sent_back": True,
                  "recovered": False},
                 {"stage": "operator", "rounds": 1, "mutated": False, "sent_back": False,
                  "recovered": False}]
    s = summarize_all([_run("a", "mut", mode="plan", mutations=fates, exchanges=exchanges,
                            repair_calls=3, repair_tokens_in=900, repair_tokens_out=90)])
    m = s["backends"]["mut (plan)"]["mutation"]
    assert (m["answers"], m["verifier"], m["read"], m["escaped"]) == (4, 2, 1, 1)
    assert m["catch_rate"] == 0.75 and m["executed_with_mutation"] == 1
    assert (m["mutated_exchanges"], m["sent_back"], m["recovered"]) == (2, 2, 1)
    assert m["repair_rate"] == 0.5
    assert m["per_kind"]["swap_steps"]["escaped"] == 1
    assert m["per_stage"]["operator"]["answers"] == 2
    assert s["backends"]["mut (plan)"]["repair"] == {"calls": 3, "tokens_in": 900,
                                                     "tokens_out": 90}
    text = render_markdown(s, [], chart=None)
    assert "| mut (plan) | 4 | 0 | 2 | 0 | 1 | **1** | 75% |" in text
    assert "| mut (plan) | 3 | 2 | 2 | 1 | 50% | 3 | 900 | 90 |" in text


def test_run_bench_runs_each_mode_apart_and_the_planner_once() -> None:
    from flexprod.bench.harness import Execution, run_bench
    from flexprod.model import initial_state

    made: list[tuple[str, str | None, str | None]] = []

    class Refusing:
        def __init__(self, backend: str, mode: str | None = None,
                     hint: str | None = None) -> None:
            self.backend, self.mode, self.hint = backend, mode, hint
            made.append((backend, mode, hint))

        def execute(self, case: object, stock: object) -> Execution:
            return Execution("refused", initial_state(PLANT), [])

        def close(self) -> None:
            pass

    cases = parse_suite([SMALL[0], SMALL[4]])
    runs = run_bench(cases, PLANT, ["planner", "m"], Refusing, modes=["understand", "plan"],
                     hint="planner", examples=[EXAMPLE])
    assert made == [("planner", None, None), ("m", "understand", "planner"),
                    ("m", "plan", "planner")]
    assert [r.group for r in runs] == ["planner", "planner", "m (understand, hint planner)",
                                       "m (understand, hint planner)",
                                       "m (plan, hint planner)", "m (plan, hint planner)"]
    assert [r.example for r in runs] == [True, False] * 3
