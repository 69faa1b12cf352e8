"""Benchmark results: one record per run, and the totals per backend, per tag and per case.

The totals are what ``flexprod bench --json`` prints, under stable keys: ``cases``, ``runs``,
``executable_rate``, ``solved_rate``, ``minimal_rate``, ``refused_correctly``, ``p50_ms``,
``p95_ms``, ``tokens_in``, ``tokens_out``, ``per_case`` (and more: ``llm_calls``,
``per_tag``, ``backends``, ``first_round``, ``paper``). Rates are fractions in [0, 1].

Refusals are reported apart from the runs that were to be carried out: ``executed`` holds the
rates of the cases expecting ``done``, ``refused`` those of the cases expecting a refusal, with
the refusal kinds expected against those the MES reported (``kinds``: one row per expected and
reported kind with its count; ``kind_correct``: the share reported with the expected kind).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["PAPER", "RoundRates", "RunResult", "percentile", "refusal_summary", "summarize",
           "summarize_all"]

#: the paper's evaluation (Xia et al. 2023, §V.C.3): text-davinci-003, 50 samples
PAPER: dict[str, Any] = {
    "model": "text-davinci-003", "samples": 50,
    "executable_rate": 0.96, "solved_rate": 0.88, "minimal_rate": 0.06,
}


@dataclass
class RoundRates:
    """The three verdicts for one plan (the first-round plan before the verifier's repair)."""

    executable: bool
    solved: bool
    minimal: bool


@dataclass
class RunResult:
    """One run of one case: what happened and the judge's verdict."""

    case_id: str
    sample: int
    backend: str
    tags: list[str]
    expected: str  # done | refused
    outcome: str  # done | refused | failed | held | error
    executable: bool = False
    solved: bool = False
    minimal: bool = False
    steps: int = 0
    min_steps: int | None = None
    rounds: int = 0  # verifier rounds of the manager's plan
    latency_ms: float = 0.0
    llm_calls: int = 0
    tokens_in: int = 0
    tokens_out: int = 0
    product: str | None = None
    products: list[str] = field(default_factory=list)  # every workpiece the order made
    refusal_expected: str | None = None  # the refusal kind the case asks for
    refusal_kind: str | None = None  # the refusal kind the MES reported
    reasons: list[str] = field(default_factory=list)
    plan: list[str] = field(default_factory=list)  # the executed skill ids
    first_round: RoundRates | None = None
    makespan_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0..100) by linear interpolation; 0.0 for no values."""
    if not values:
        return 0.0
    ordered = sorted(values)
    k = (len(ordered) - 1) * q / 100.0
    lo, hi = math.floor(k), math.ceil(k)
    value = ordered[lo] + (ordered[hi] - ordered[lo]) * (k - lo)
    return round(value, 3)


def _rate(flags: list[bool]) -> float:
    return round(sum(flags) / len(flags), 4) if flags else 0.0


def _rates(runs: list[RunResult]) -> dict[str, Any]:
    refusals = [r for r in runs if r.expected == "refused"]
    return {
        "runs": len(runs),
        "executable_rate": _rate([r.executable for r in runs]),
        "solved_rate": _rate([r.solved for r in runs]),
        "minimal_rate": _rate([r.minimal for r in runs]),
        "refused_correctly": _rate([r.solved for r in refusals]) if refusals else None,
    }


def refusal_summary(runs: list[RunResult]) -> dict[str, Any] | None:
    """The runs expecting a refusal: how many were refused, with which kinds."""
    refusals = [r for r in runs if r.expected == "refused"]
    if not refusals:
        return None
    counts: dict[tuple[str, str], int] = {}
    for r in refusals:
        got = r.refusal_kind or ("unknown" if r.outcome == "refused"
                                 else f"not refused ({r.outcome})")
        key = (r.refusal_expected or "any", got)
        counts[key] = counts.get(key, 0) + 1
    with_kind = [r for r in refusals if r.refusal_expected is not None]
    return {
        "runs": len(refusals),
        "refused": sum(1 for r in refusals if r.outcome == "refused"),
        "refused_correctly": _rate([r.solved for r in refusals]),
        "kind_correct": _rate([r.refusal_kind == r.refusal_expected for r in with_kind])
        if with_kind else None,
        "kinds": [{"expected": e, "got": g, "runs": n} for (e, g), n in sorted(counts.items())],
    }


def summarize(runs: list[RunResult]) -> dict[str, Any]:
    """The totals of a set of runs (one backend, or all), with per-tag and per-case detail."""
    latencies = [r.latency_ms for r in runs]
    case_ids = list(dict.fromkeys(r.case_id for r in runs))
    out: dict[str, Any] = {"cases": len(case_ids), **_rates(runs)}
    out["refusals_expected"] = sum(1 for r in runs if r.expected == "refused")
    executed = [r for r in runs if r.expected != "refused"]
    out["executed"] = _rates(executed) if executed else None
    out["refused"] = refusal_summary(runs)
    out["p50_ms"] = percentile(latencies, 50)
    out["p95_ms"] = percentile(latencies, 95)
    out["tokens_in"] = sum(r.tokens_in for r in runs)
    out["tokens_out"] = sum(r.tokens_out for r in runs)
    out["llm_calls"] = sum(r.llm_calls for r in runs)
    out["mean_rounds"] = round(sum(r.rounds for r in runs) / len(runs), 3) if runs else 0.0
    firsts = [r.first_round for r in runs if r.first_round is not None]
    out["first_round"] = {
        "runs": len(firsts),
        "executable_rate": _rate([f.executable for f in firsts]),
        "solved_rate": _rate([f.solved for f in firsts]),
        "minimal_rate": _rate([f.minimal for f in firsts]),
    } if firsts else None
    tags = sorted({t for r in runs for t in r.tags})
    out["per_tag"] = {t: _rates([r for r in runs if t in r.tags]) for t in tags}
    per_case = []
    for cid in case_ids:
        mine = [r for r in runs if r.case_id == cid]
        reasons = list(dict.fromkeys(x for r in mine for x in r.reasons))
        per_case.append({
            "id": cid, "tags": mine[0].tags, "expected": mine[0].expected,
            "refusal_expected": mine[0].refusal_expected,
            "refusal_kinds": [r.refusal_kind for r in mine],
            **_rates(mine),
            "outcomes": [r.outcome for r in mine],
            "steps": [r.steps for r in mine], "min_steps": mine[0].min_steps,
            "p50_ms": percentile([r.latency_ms for r in mine], 50),
            "reasons": reasons,
        })
    out["per_case"] = per_case
    return out


def summarize_all(runs: list[RunResult]) -> dict[str, Any]:
    """All runs together, each backend on its own, and the paper's numbers beside them."""
    out = summarize(runs)
    backends = list(dict.fromkeys(r.backend for r in runs))
    out["backends"] = {b: {k: v for k, v in summarize([r for r in runs if r.backend == b]).items()
                           if k != "per_case"}
                       for b in backends}
    out["paper"] = dict(PAPER)
    return out
