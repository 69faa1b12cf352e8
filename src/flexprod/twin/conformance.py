"""Judge an aas-test-engines report (``check_server … --output json``) of our AAS server.

Every failing check must be one the spec contradicts, listed in :data:`KNOWN_WRONG` with the
reason; anything else fails the run. Used by ``.ci/conformance`` and the slow conformance test:

    python -m flexprod.twin.conformance REPORT.json
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["KNOWN_WRONG", "KnownWrong", "Verdict", "judge", "main"]


@dataclass(frozen=True)
class KnownWrong:
    """A check of aas-test-engines 1.0.3 that contradicts the AAS API specification."""

    operation: str  # the "Checking <operation>" node
    element: str  # the "Checking <element type>" node, "" for any
    message: str  # the failing message, in full (a new message is a new failure)
    reason: str

    def matches(self, path: list[str]) -> bool:
        return (f"Checking {self.operation}" in path
                and (not self.element or f"Checking {self.element}" in path)
                and path[-1] == self.message)


KNOWN_WRONG = [
    KnownWrong(
        "GetSubmodelElementByPath-ValueOnly", "Property", "Expected JSON, got <class 'str'>",
        "the value-only form of a Property is a JSON primitive (IDTA 01002 v3.0 API schemas: "
        "SubmodelElementValue/PropertyValue; IDTA 01001 v3.0.2 value-only: 'if the property "
        "itself is the subject ... minimized to 5000'), but aas-test-engines 1.0.3 "
        "(interfaces/shared.py extract_json) accepts only a JSON object or array",
    ),
]


@dataclass
class Verdict:
    negative: tuple[int, int] = (0, 0)
    positive: tuple[int, int] = (0, 0)
    failures: list[list[str]] = field(default_factory=list)  # unexplained
    known: list[tuple[list[str], KnownWrong]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures and self.negative[1] > 0 and self.positive[1] > 0

    def summary(self) -> str:
        text = (f"negative {self.negative[0]}/{self.negative[1]}, "
                f"positive {self.positive[0]}/{self.positive[1]}")
        if self.known:
            which = ", ".join(sorted({f"{k.operation}/{k.element}" for _, k in self.known}))
            text += (f"; {len(self.known)} failing checks are known to be wrong about "
                     f"the spec ({which})")
        if self.failures:
            text += f"; {len(self.failures)} unexplained failures"
        return text


_COUNT = re.compile(r"(Negative|Positive) tests passed: (\d+) / (\d+)")
_ERROR = 2  # aas-test-engines levels: 0 info, 1 warning, 2 error, 3 critical


def _failing_leaves(node: dict[str, Any], path: list[str]) -> list[list[str]]:
    here = [*path, str(node["m"]).strip()]
    bad = [k for k in node.get("s", []) if k.get("l", 0) >= _ERROR]
    if not bad:
        return [here]
    return [leaf for k in bad for leaf in _failing_leaves(k, here)]


def _messages(node: dict[str, Any]) -> list[str]:
    return [str(node["m"]), *(m for k in node.get("s", []) for m in _messages(k))]


def judge(report: dict[str, Any]) -> Verdict:
    """Counts and failures of one suite's report tree."""
    verdict = Verdict()
    for message in _messages(report):
        m = _COUNT.search(message)
        if m:
            counts = (int(m.group(2)), int(m.group(3)))
            if m.group(1) == "Negative":
                verdict.negative = counts
            else:
                verdict.positive = counts
    if report.get("l", 0) >= _ERROR:
        for leaf in _failing_leaves(report, []):
            known = next((k for k in KNOWN_WRONG if k.matches(leaf)), None)
            if known is None:
                verdict.failures.append(leaf)
            else:
                verdict.known.append((leaf, known))
    return verdict


def main(argv: list[str] | None = None) -> int:
    """Judge each report file given; print one line each; 0 if all are ok."""
    status = 0
    for name in (argv if argv is not None else sys.argv[1:]):
        try:
            report = json.loads(Path(name).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            print(f"FAIL {name}: cannot read the report ({exc})")
            status = 1
            continue
        verdict = judge(report)
        print(f"{'PASS' if verdict.ok else 'FAIL'} {Path(name).stem}: {verdict.summary()}")
        for leaf in verdict.failures[:20]:
            print("  failed: " + " > ".join(leaf[1:]))
        if not verdict.ok:
            status = 1
    for k in KNOWN_WRONG:
        print(f"  note: {k.operation}/{k.element or '*'}: {k.reason}")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
