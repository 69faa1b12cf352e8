"""The model reads the task: an LLM as an :class:`~flexprod.agents.understand.OrderReader`.

The ``understand`` mode (the LLM+P pattern): the model turns the task into the order of
:mod:`flexprod.model.order` — through structured output (the order's JSON Schema for this
plant as ``response_format``) where the endpoint supports it, else JSON in its answer — and
the built-in planner plans that order, optimal and verified. An answer that does not fit the
schema goes back to the model with the validation errors (each naming where, and what the
schema allows), for at most ``max_rounds`` rounds. An order that fits the schema but not the
plant (:func:`~flexprod.model.order.check_order`) is a refusal with its reason, as for every
other way in: the model read the task, the plant cannot make it.

The keyword reader takes no part unless asked (``hint=True``): its reading is then shown to
the model as a hint it may correct, and the result says so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from flexprod.agents.backends import Backend

if TYPE_CHECKING:  # imported where a model's answer is read: not on every command's start
    import jsonschema
from flexprod.agents.parsing import extract_json
from flexprod.agents.prompts import embedded_order_schema, input_text, repair_prompt
from flexprod.agents.understand import Understanding, understand
from flexprod.errors import OrderError, ParseError
from flexprod.model.order import REFUSAL_KINDS, Order, check_order, order_schema, order_text
from flexprod.model.state import PlantState
from flexprod.text_safety import one_line, strip_control
from flexprod.twin import render
from flexprod.twin.view import TwinPlant

__all__ = ["MAX_SHOWN_ERRORS", "ModelReader", "understand_prompt", "understand_schema"]

#: validation errors shown to the model per round (the first ones, by place in the answer)
MAX_SHOWN_ERRORS = 8


def understand_schema(twin: TwinPlant) -> dict[str, Any]:
    """The answer's JSON Schema: ``{"order": <order>}`` or ``{"refused": "<reason>",
    "kind": <why>}`` (the refusal kinds of the order model)."""
    defs, body = embedded_order_schema(twin)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "$defs": defs, "type": "object",
            "properties": {"order": body, "refused": {"type": "string", "minLength": 1},
                           "kind": {"enum": list(REFUSAL_KINDS)}},
            "oneOf": [{"required": ["order"], "not": {"required": ["refused"]}},
                      {"required": ["refused"], "not": {"required": ["order"]}}],
            "additionalProperties": False}


def understand_prompt(twin: TwinPlant, task: str, state: PlantState | None = None,
                      hint: str | None = None) -> str:
    """The prompt that asks a model for the order a task means (the paper's five sections:
    role, the twin's context, instructions with the schema, no examples, the task)."""
    schema = order_schema(twin.description)
    compact = json.dumps({k: v for k, v in schema.items() if k != "$schema"},
                         separators=(",", ":"))
    given = "{" + input_text(task) + "}"
    if hint:
        given += ("\nA keyword reader read it as: " + one_line(hint)
                  + " (it may be wrong; correct it where the task says otherwise)")
    return strip_control(render.fill(
        "prompt", role=render.template("understand_role"),
        context=render.manager_context(twin, state),
        instructions=render.fill("understand_instructions", schema=compact),
        examples="(none)", input=given))


def _schema_errors(validator: jsonschema.Draft202012Validator, data: Any) -> list[str]:
    errors = sorted(validator.iter_errors(data), key=lambda e: list(map(str, e.path)))
    out = []
    for err in errors[:MAX_SHOWN_ERRORS]:
        where = ".".join(str(p) for p in err.path) or "the answer"
        out.append(f"{where}: {one_line(err.message)[:300]}")
    if len(errors) > MAX_SHOWN_ERRORS:
        out.append(f"and {len(errors) - MAX_SHOWN_ERRORS} more problem(s)")
    return out


def _is_answer(value: Any) -> bool:
    return isinstance(value, dict) and bool({"order", "refused"} & set(value))


@dataclass
class _Reading:
    """What one answer said: an order, a refusal, or the problems to send back."""

    order: Order | None = None
    refused: str | None = None
    kind: str | None = None
    problems: tuple[str, ...] = ()


class ModelReader:
    """Task → order by a model (see the module doc); ``rounds`` and ``first`` record how
    the last reading went (for the benchmark's first-round rates)."""

    name = "model"

    def __init__(self, backend: Backend, *, max_rounds: int = 3, hint: bool = False) -> None:
        self.backend = backend
        self.max_rounds = max(1, max_rounds)
        self.hint = hint
        self.rounds = 0
        self.first: str | None = None  # "understood", "refused" or "unreadable"

    def read(self, text: str, twin: TwinPlant, state: PlantState) -> Understanding:
        import jsonschema

        schema = understand_schema(twin)
        validator = jsonschema.Draft202012Validator(schema)
        hint = None
        if self.hint:
            keyword = understand(text, twin, state)
            hint = (order_text(twin.description, keyword.order) if keyword.order is not None
                    else f"refused: {keyword.reason}")
        prompt = current = understand_prompt(twin, text, state, hint)
        reader = "model, hinted by the keyword reader" if self.hint else "model"
        self.first = None
        problems: tuple[str, ...] = ()
        for round_no in range(1, self.max_rounds + 1):
            self.rounds = round_no
            answer = self.backend.complete(current, schema=schema).text
            got = self._reading(answer, validator, twin)
            self.first = self.first or ("understood" if got.order else
                                        "refused" if got.refused else "unreadable")
            if got.order is not None:
                return Understanding(text, order=got.order, reader=reader)
            if got.refused is not None:
                return Understanding(text, reason=got.refused, kind=got.kind, reader=reader)
            problems = got.problems
            current = repair_prompt(prompt, answer, list(problems))
        return Understanding(text, reason=(f"the model's reading was not a valid order after "
                                           f"{self.max_rounds} round(s): "
                                           + "; ".join(problems)),
                             kind="rules", reader=reader)

    def _reading(self, answer: str, validator: jsonschema.Draft202012Validator,
                 twin: TwinPlant) -> _Reading:
        try:  # the last JSON object that is an answer: a note before it is no answer
            data = extract_json(answer, accept=_is_answer)
        except ParseError as exc:
            return _Reading(problems=(f"the answer is not one JSON object: {exc}",))
        if not isinstance(data, dict):
            return _Reading(problems=("the answer must be a JSON object: {\"order\": ...} or "
                                      "{\"refused\": \"...\"}",))
        errors = _schema_errors(validator, data)
        if errors:
            return _Reading(problems=tuple(errors))
        if "refused" in data:
            return _Reading(refused=f"the agent refused: {one_line(str(data['refused']))}",
                            kind=str(data.get("kind") or "nothing"))
        try:
            order = check_order(Order.model_validate(data["order"]), twin.description)
        except ValidationError as exc:
            return _Reading(problems=tuple(
                f"order.{'.'.join(map(str, e['loc']))}: {e['msg']}"
                for e in exc.errors()[:MAX_SHOWN_ERRORS]))
        except OrderError as exc:  # a fair reading of a task the plant cannot make
            return _Reading(refused=str(exc), kind=exc.kind)
        return _Reading(order=order)
