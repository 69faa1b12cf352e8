"""Issue 10 part 8: the disturbance suite (what a real plant does to an order, and the end
the MES must reach), run through the whole stack."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from flexprod.bench.disturbances import (
    DisturbanceResult,
    load_disturbance_suite,
    run_disturbances,
    summarize_disturbances,
)
from flexprod.cli import app
from flexprod.errors import SuiteError


def test_the_public_suite_covers_every_disturbance() -> None:
    cases = load_disturbance_suite()
    assert len(cases) >= 25
    kinds = {c.kind for c in cases}
    assert {"quality_defect", "faulty_material", "broken_tool", "offline", "recharge",
            "transient", "fault"} <= kinds
    ends = {(c.expect.state, tuple(c.expect.recovery)) for c in cases}
    assert ("done", ("rework",)) in ends and ("done", ("route_around",)) in ends
    assert ("held", ("return_to_storage",)) in ends
    assert any(c.plant == "ias_lab_redundant" for c in cases)


@pytest.mark.parametrize("text, word", [
    ("cases: []", "non-empty"),
    ("cases: [{id: a, kind: x, task: t, faults: [], expect: {state: done}}]", "faults"),
    ("cases: [{id: a, kind: x, task: t, faults: [{module: cnc_1, mode: once}], "
     "expect: {state: done}}]", "functionality"),
    ("cases: [{id: a, kind: x, task: t, plant: nowhere, faults: [{module: cnc_1, "
     "mode: offline}], expect: {state: done}}]", "nowhere"),
    ("cases: [{id: a, kind: x, task: t, faults: [{module: cnc_1, mode: offline}], "
     "expect: {state: fine}}]", "state"),
])
def test_a_bad_suite_names_the_case_and_key(tmp_path: Path, text: str, word: str) -> None:
    path = tmp_path / "suite.yaml"
    path.write_text(text)
    with pytest.raises(SuiteError) as exc:
        load_disturbance_suite(path)
    assert word in str(exc.value) and "suite.yaml" in str(exc.value)


def test_three_kinds_end_as_expected_with_their_overheads() -> None:
    cases = {c.id: c for c in load_disturbance_suite()}
    chosen = [cases["defect-coat"], cases["broken-drill"], cases["recharge-robot"]]
    results = run_disturbances(chosen)
    assert [r.expected for r in results] == [True, True, True], [r.problems for r in results]
    defect, broken, recharge = results
    assert defect.recovery == ["rework"] and defect.extra_steps == 3  # T1, P1, T1 again
    assert defect.makespan_s > defect.baseline_makespan_s
    assert broken.state == "held" and broken.location == "storage_1"
    assert recharge.makespan_s - recharge.baseline_makespan_s >= 100
    summary = summarize_disturbances(results)
    assert summary["total"]["recovery_rate"] == 1.0
    assert summary["kinds"]["broken_tool"]["extra_steps"] is None  # nothing was finished
    assert summary["kinds"]["recharge"]["makespan_overhead_s"] >= 100


def test_a_wrong_expectation_is_reported_not_hidden(tmp_path: Path) -> None:
    path = tmp_path / "suite.yaml"
    path.write_text("cases:\n  - id: wrong\n    kind: broken_tool\n"
                    "    task: produce a steel sheet with a hole\n"
                    "    faults: [{module: cnc_1, functionality: drill, mode: broken_tool}]\n"
                    "    expect: {state: done, recovery: [route_around]}\n")
    result = CliRunner().invoke(app, ["bench", "--disturbances", "--suite", str(path),
                                      "--json"])
    assert result.exit_code == 3, result.output
    case = json.loads(result.output)["cases"][0]
    assert not case["expected"] and case["state"] == "held"
    assert any("expected done" in p for p in case["problems"])


def test_summary_of_no_finished_case_has_no_overheads() -> None:
    res = DisturbanceResult("a", "offline", True, "held", ["return_to_storage"], "storage_1",
                            4, 9, 80.0, 200.0)
    block = summarize_disturbances([res])["kinds"]["offline"]
    assert block["done"] == 0 and block["makespan_overhead_s"] is None
    assert block["recovery_rate"] == 1.0


@pytest.mark.slow
def test_the_public_disturbance_suite_ends_as_expected() -> None:
    result = CliRunner().invoke(app, ["bench", "--disturbances", "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output)
    assert summary["total"]["cases"] >= 25 and summary["total"]["recovery_rate"] == 1.0
