"""Reading agents' answers: the paper's text formats and JSON.

- Manager: the skill chain ``{(S1) – (T1) – (I1) …}`` (any dash variant: ``–``, ``—``, ``-``,
  ``->``, ``→``, commas) and the ``Explanation:`` list; or JSON
  ``{"steps": [{"skill", "module", "params", "explanation"}], "outcome", "reason"}``; or a
  refusal ``Refused: <reason>``.
- Operator: the paper's regex ``\\((\\d+)\\) (.+)\\. Call the functionality "(\\w+)" using the
  URL "(.+)"`` (tolerant of a trailing " to …" explanation and of ``with the parameters {…}``);
  or JSON (a list of ``{step, description, action, params, url}`` or ``{"calls": [...]}``).

JSON may be plain, in code fences, or surrounded by prose. Parsing never decides what is
valid: that is the verifier's job.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any

from flexprod.errors import ParseError

__all__ = [
    "ParsedProcess",
    "ParsedStep",
    "extract_json",
    "format_chain",
    "format_operator_text",
    "parse_operator_answer",
    "parse_operator_text",
    "parse_process_answer",
    "parse_skill_chain",
]

_ID = r"[A-Z][A-Z0-9]*"
_DASHES = r"(?:\s*(?:–|—|‒|―|−|->|=>|→|⟶|-|,|;|\|)\s*|\s+)"
_CHAIN = re.compile(rf"\(\s*{_ID}\s*\)(?:{_DASHES}\(\s*{_ID}\s*\))*")
_CHAIN_ID = re.compile(rf"\(\s*({_ID})\s*\)")
_EXPLANATION_LINE = re.compile(
    rf"^\s*(?:[-*•]|\d+[.)])?\s*\(\s*({_ID})\s*\)\s*[:.\-–]?\s*(.*?)\s*$")
_REFUSAL = re.compile(r"(?:^|\n)\s*\**\s*refused\s*\**\s*[:\-–]\s*(.+)", re.IGNORECASE)
#: the paper's regex, made tolerant: non-greedy URL in quotes, anything after it
OPERATOR_LINE = re.compile(
    r"\((\d+)\)\s+(.+?)\.\s+Call the functionality \"(\w+)\" using the URL \"([^\"]+)\"([^\n]*)"
)
_PARAMS = re.compile(r"with the parameters?\s*(\{.*\})")
_FENCE = re.compile(r"```(?:json|JSON)?\s*\n?(.*?)```", re.DOTALL)


@dataclass
class ParsedStep:
    skill: str
    module: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    explanation: str = ""


@dataclass
class ParsedProcess:
    steps: list[ParsedStep] = field(default_factory=list)
    refused: bool = False
    reason: str | None = None
    source: str = "text"  # "text" or "json"


def extract_json(text: str) -> Any:
    """The first JSON value in a text: whole, in a code fence, or inside prose."""
    candidates = [m.group(1) for m in _FENCE.finditer(text)] + [text]
    decoder = json.JSONDecoder()
    for cand in candidates:
        cand = cand.strip()
        try:
            return json.loads(cand)
        except ValueError:
            pass
        for i, ch in enumerate(cand):
            if ch in "[{":
                try:
                    value, _ = decoder.raw_decode(cand, i)
                except ValueError:
                    continue
                if isinstance(value, (dict, list)) and value:
                    return value
    raise ParseError("no JSON value found in the answer")


def _normalise_chain(text: str) -> str:
    return text.replace("\u2013", "–").replace("\\u2013", "–")


def parse_skill_chain(text: str) -> ParsedProcess:
    """The paper's chain and explanation list, or a refusal."""
    text = _normalise_chain(text)
    refusal = _REFUSAL.search(text)
    braces = re.findall(r"\{([^{}]*)\}", text)
    chain_text = None
    for inner in braces:
        if _CHAIN_ID.search(inner):
            chain_text = inner
            break
    if chain_text is None:
        best = max(_CHAIN.finditer(text), key=lambda m: len(_CHAIN_ID.findall(m.group(0))),
                   default=None)
        if best is not None and len(_CHAIN_ID.findall(best.group(0))) >= 2:
            chain_text = best.group(0)
    if chain_text is None:
        if refusal is not None:
            return ParsedProcess(refused=True, reason=refusal.group(1).strip())
        raise ParseError("no skill chain like {(S1) – (T1) – …} found in the answer")
    steps = [ParsedStep(skill=sid) for sid in _CHAIN_ID.findall(chain_text)]
    # each explanation line goes to the next step with its skill id (lines may be missing)
    j = 0
    for sid, line in _explanations(text):
        k = next((k for k in range(j, len(steps)) if steps[k].skill == sid), None)
        if k is not None:
            steps[k].explanation = line
            j = k + 1
    return ParsedProcess(steps=steps)


def _explanations(text: str) -> list[tuple[str, str]]:
    idx = text.lower().find("explanation")
    if idx < 0:
        return []
    out = []
    for line in text[idx:].splitlines()[1:]:
        m = _EXPLANATION_LINE.match(line)
        if m:
            out.append((m.group(1), m.group(2).strip().rstrip(".")))
    return out


def _first(d: dict[str, Any], *keys: str) -> Any:
    for k in keys:
        if k in d and d[k] is not None:
            return d[k]
    return None


def _steps_from_json(value: Any) -> ParsedProcess:
    if isinstance(value, dict):
        outcome = str(value.get("outcome", "")).lower()
        if outcome == "refused" or value.get("refused") is True:
            return ParsedProcess(refused=True, reason=str(_first(value, "reason", "explanation")
                                                          or "refused"), source="json")
        items = _first(value, "steps", "plan", "process", "skills")
    else:
        items = value
    if not isinstance(items, list):
        raise ParseError("the JSON answer has no list of steps")
    steps = []
    for item in items:
        if isinstance(item, str):
            m = _CHAIN_ID.search(item)
            steps.append(ParsedStep(skill=m.group(1) if m else item.strip()))
            continue
        if not isinstance(item, dict):
            raise ParseError(f"a step must be an object, got {item!r}")
        skill = _first(item, "skill", "skill_id", "id")
        if skill is None:
            raise ParseError(f"a step has no skill: {item!r}")
        m = _CHAIN_ID.search(str(skill))
        params = _first(item, "params", "parameters") or {}
        if not isinstance(params, dict):
            raise ParseError(f"the params of step {skill} must be an object")
        module = _first(item, "module", "module_id")
        steps.append(ParsedStep(skill=m.group(1) if m else str(skill).strip(),
                                module=str(module) if module is not None else None,
                                params=dict(params),
                                explanation=str(_first(item, "explanation", "reason",
                                                       "description") or "")))
    return ParsedProcess(steps=steps, source="json")


def parse_process_answer(text: str) -> ParsedProcess:
    """A manager's answer in any accepted form (JSON first if the answer is JSON)."""
    stripped = text.strip()
    looks_json = stripped.startswith(("{", "[", "```")) and not _CHAIN.match(stripped.lstrip("{"))
    if looks_json or '"steps"' in text or '"skill"' in text:
        try:
            return _steps_from_json(extract_json(text))
        except ParseError:
            if looks_json and not _CHAIN_ID.search(text):
                raise
    return parse_skill_chain(text)


def parse_operator_text(text: str) -> list[dict[str, Any]]:
    """The paper's operator text as the paper's JSON list (``params`` only when given)."""
    text = re.sub(r"<br\s*/?>", "\n", text)
    out: list[dict[str, Any]] = []
    for m in OPERATOR_LINE.finditer(text):
        item: dict[str, Any] = {"step": int(m.group(1)), "description": m.group(2).strip(),
                                "action": m.group(3), "url": m.group(4).strip()}
        pm = _PARAMS.search(m.group(5))
        if pm:
            try:
                value, _ = json.JSONDecoder().raw_decode(pm.group(1))
            except ValueError as exc:
                raise ParseError(f"step {item['step']}: the parameters are not JSON") from exc
            if not isinstance(value, dict):
                raise ParseError(f"step {item['step']}: the parameters must be an object")
            item["params"] = value
        out.append(item)
    if not out:
        raise ParseError('no line like (1) … Call the functionality "NAME" using the URL "URL" '
                         "found in the answer")
    return out


def parse_operator_answer(text: str) -> list[dict[str, Any]]:
    """An operator's answer in any accepted form: the paper's text, or JSON."""
    if OPERATOR_LINE.search(re.sub(r"<br\s*/?>", "\n", text)):
        return parse_operator_text(text)
    value = extract_json(text)
    if isinstance(value, dict):
        value = _first(value, "calls", "steps", "functionalities", "plan")
    if not isinstance(value, list):
        raise ParseError("the JSON answer has no list of calls")
    out = []
    for i, item in enumerate(value, start=1):
        if not isinstance(item, dict):
            raise ParseError(f"a call must be an object, got {item!r}")
        action = _first(item, "action", "functionality", "name")
        url = _first(item, "url", "URL")
        if action is None or url is None:
            raise ParseError(f"call {i} needs an action and a url: {item!r}")
        params = _first(item, "params", "parameters") or {}
        if not isinstance(params, dict):
            raise ParseError(f"call {i}: the params must be an object")
        out.append({"step": int(_first(item, "step") or i),
                    "description": str(_first(item, "description") or ""),
                    "action": str(action), "url": str(url), "params": dict(params)})
    return out


def format_chain(skill_ids: list[str], explanations: list[str]) -> tuple[str, str]:
    """The paper's chain ``(S1) – (T1) – …`` and its explanation lines."""
    chain = " – ".join(f"({s})" for s in skill_ids)
    lines = "\n".join(f"({s}) {e}." if e and not e.endswith(".") else f"({s}) {e}"
                      for s, e in zip(skill_ids, explanations, strict=True))
    return chain, lines


def format_operator_text(intro: str, calls: list[dict[str, Any]]) -> str:
    """Calls in the paper's operator text format (with parameters when a call has any)."""
    lines = [intro]
    for c in calls:
        params = c.get("params") or {}
        tail = f" with the parameters {json.dumps(params)}" if params else ""
        lines.append(f"({c['step']}) {c['description']}. Call the functionality "
                     f"\"{c['action']}\" using the URL \"{c['url']}\"{tail}.")
    return "\n".join(lines)
