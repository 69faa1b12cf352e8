"""Parsing the paper's formats and JSON, tolerant of what models emit."""

from __future__ import annotations

import json

import pytest

from flexprod.agents.parsing import (
    extract_json,
    format_operator_text,
    parse_operator_answer,
    parse_operator_text,
    parse_process_answer,
    parse_skill_chain,
)
from flexprod.errors import ParseError

from .paper import TABLE2_COMPLETION, TABLE3_COMPLETION, TABLE3_JSON


def test_table2_completion_parses_to_its_chain_and_explanations() -> None:
    parsed = parse_skill_chain(TABLE2_COMPLETION)
    assert [s.skill for s in parsed.steps] == ["S1", "T1", "P2", "T1", "I3", "T1", "S2"]
    assert parsed.steps[2].explanation.startswith("print the customer logo")
    assert parsed.steps[-2].explanation.startswith("transport the material back to storage")
    assert parsed.steps[-1].explanation == ""  # the paper's list has no line for (S2)


@pytest.mark.parametrize("sep", [" – ", " — ", " - ", " -> ", " → ", ", ", "-", " "])
def test_chain_dash_variants(sep: str) -> None:
    text = "Sure! Here is the process:\n{" + sep.join(["(S1)", "(T1)", "(M1)", "(S2)"]) + "}"
    assert [s.skill for s in parse_skill_chain(text).steps] == ["S1", "T1", "M1", "S2"]


def test_chain_without_braces_and_refusal() -> None:
    assert [s.skill for s in parse_skill_chain("Output: (S1) → (T1) → (S2)").steps] == \
        ["S1", "T1", "S2"]
    refused = parse_process_answer("Refused: wood cannot be polished on this CNC.")
    assert refused.refused and refused.reason == "wood cannot be polished on this CNC."
    with pytest.raises(ParseError):
        parse_skill_chain("I do not know.")


def test_table3_completion_parses_to_exactly_the_papers_json() -> None:
    assert parse_operator_text(TABLE3_COMPLETION) == json.loads(TABLE3_JSON)
    assert parse_operator_answer(TABLE3_COMPLETION) == json.loads(TABLE3_JSON)
    # the table's own <br> separators work as well
    assert parse_operator_text(TABLE3_COMPLETION.replace("\n", "<br>")) == json.loads(TABLE3_JSON)


def test_operator_text_with_parameters_round_trips() -> None:
    calls = [{"step": 1, "description": "Move to the CNC", "action": "move_dock",
              "url": "http://h/robotino_7/functionalities/move_dock",
              "params": {"target": "cnc_1"}},
             {"step": 2, "description": "Load it", "action": "load",
              "url": "http://h/robotino_7/functionalities/load", "params": {}}]
    parsed = parse_operator_text(format_operator_text("To do it:", calls))
    assert parsed[0] == calls[0]
    assert parsed[1] == {k: v for k, v in calls[1].items() if k != "params"}


@pytest.mark.parametrize("wrap", [
    "{}",
    "```json\n{}\n```",
    "Here is the plan you asked for:\n```\n{}\n```\nHope this helps.",
    "The plan: {} -- done.",
])
def test_json_plain_fenced_and_in_prose(wrap: str) -> None:
    body = json.dumps({"outcome": "planned", "steps": [
        {"skill": "S1", "module": "storage_1", "params": {"workpiece": "wp-steel-1"}},
        {"skill": "(T1)", "params": {"from": "storage_1", "to": "cnc_1"},
         "explanation": "carry it"}]})
    parsed = parse_process_answer(wrap.replace("{}", body))
    assert parsed.source == "json"
    assert [s.skill for s in parsed.steps] == ["S1", "T1"]
    assert parsed.steps[0].module == "storage_1" and parsed.steps[1].module is None
    assert parsed.steps[1].params == {"from": "storage_1", "to": "cnc_1"}


def test_json_refusal_and_operator_json() -> None:
    parsed = parse_process_answer('{"outcome": "refused", "reason": "no titanium", "steps": []}')
    assert parsed.refused and parsed.reason == "no titanium"
    calls = parse_operator_answer('```json\n{"calls": [{"step": 1, "action": "clamp", '
                                  '"url": "http://h/cnc_1/functionalities/clamp"}]}\n```')
    assert calls == [{"step": 1, "description": "", "action": "clamp",
                      "url": "http://h/cnc_1/functionalities/clamp", "params": {}}]
    with pytest.raises(ParseError):
        extract_json("no json here")
    with pytest.raises(ParseError):
        parse_operator_answer('{"calls": [{"step": 1}]}')
