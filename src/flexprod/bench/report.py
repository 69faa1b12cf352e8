"""The benchmark report: Markdown with a PNG chart of the rates per backend and per tag.

Written by ``flexprod bench --report DIR``: ``DIR/report.md``, ``DIR/rates.png`` and
``DIR/results.json`` (the same totals ``--json`` prints, plus every run).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from flexprod.bench.results import PAPER, RunResult

__all__ = ["render_markdown", "write_chart", "write_report"]

_RATES = (("executable_rate", "executable"), ("solved_rate", "solved"),
          ("minimal_rate", "minimal"))


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.0f}%"


def write_chart(summary: dict[str, Any], path: Path) -> None:
    """Grouped bars: for each backend, the three rates overall, per tag, and the paper's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    backends = summary.get("backends") or {"all": summary}
    tags = sorted(summary.get("per_tag", {}))
    groups = ["all", *tags]
    size = (max(8.0, 0.8 * (len(groups) + 1)), 3.6 * len(backends))
    fig, axes = plt.subplots(len(backends), 1, squeeze=False, figsize=size)
    width = 0.27
    colors = ("#4c72b0", "#55a868", "#c44e52")
    for ax, (name, totals) in zip(axes[:, 0], backends.items(), strict=True):
        labels = [f"{PAPER['model']} (paper)", *groups]
        for i, (key, label) in enumerate(_RATES):
            values = [float(PAPER[key])]
            for g in groups:
                src = totals if g == "all" else totals.get("per_tag", {}).get(g, {})
                values.append(float(src.get(key) or 0.0))
            xs = [x + (i - 1) * width for x in range(len(labels))]
            ax.bar(xs[:1], values[:1], width, color=colors[i], alpha=0.6, hatch="//")
            ax.bar(xs[1:], values[1:], width, label=label, color=colors[i])
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels, rotation=40, ha="right", fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("rate")
        ax.set_title(f"{name}: {totals.get('runs', 0)} runs (paper: "
                     f"{PAPER['model']}, {PAPER['samples']} samples)", fontsize=10)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render_markdown(summary: dict[str, Any], runs: list[RunResult],
                    chart: str | None = "rates.png") -> str:
    """The report text: totals beside the paper's, the verifier's effect, tags, failures."""
    lines = ["# flexprod benchmark report", ""]
    lines.append(f"{summary['cases']} cases, {summary['runs']} runs"
                 + (f", {summary['wall_s']:.1f} s wall time" if "wall_s" in summary else "")
                 + (f", suite `{summary['suite']}`" if "suite" in summary else "") + ".")
    lines += ["", "## Rates beside the paper's", "",
              "| backend | runs | executable | solved | minimal | refused correctly "
              "| p50 ms | p95 ms | LLM calls | tokens in | tokens out |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, t in (summary.get("backends") or {"all": summary}).items():
        lines.append(
            f"| {name} | {t['runs']} | {_pct(t['executable_rate'])} | {_pct(t['solved_rate'])} "
            f"| {_pct(t['minimal_rate'])} | {_pct(t['refused_correctly'])} | {t['p50_ms']:.0f} "
            f"| {t['p95_ms']:.0f} | {t['llm_calls']} | {t['tokens_in']} | {t['tokens_out']} |")
    lines.append(f"| paper ({PAPER['model']}) | {PAPER['samples']} "
                 f"| {_pct(PAPER['executable_rate'])} | {_pct(PAPER['solved_rate'])} "
                 f"| {_pct(PAPER['minimal_rate'])} | – | – | – | – | – | – |")
    if chart:
        lines += ["", f"![rates per backend and tag]({chart})"]

    firsts = {n: t["first_round"] for n, t in (summary.get("backends") or {}).items()
              if t.get("first_round") and t.get("llm_calls")}
    if firsts:
        lines += ["", "## The verifier's effect", "",
                  "First-round plans (the agent's first answer, before any repair) against the "
                  "plans that ran (after the verifier's repair rounds).", "",
                  "| backend | plan | executable | solved | minimal | mean rounds |",
                  "|---|---|---|---|---|---|"]
        for name, f in firsts.items():
            t = summary["backends"][name]
            lines.append(f"| {name} | first round | {_pct(f['executable_rate'])} "
                         f"| {_pct(f['solved_rate'])} | {_pct(f['minimal_rate'])} | 1 |")
            lines.append(f"| {name} | after repair | {_pct(t['executable_rate'])} "
                         f"| {_pct(t['solved_rate'])} | {_pct(t['minimal_rate'])} "
                         f"| {t['mean_rounds']} |")

    executed = summary.get("executed")
    if executed:
        lines += ["", "## Executed cases", "",
                  f"{executed['runs']} runs of cases to be carried out: executable "
                  f"{_pct(executed['executable_rate'])}, solved {_pct(executed['solved_rate'])}, "
                  f"minimal {_pct(executed['minimal_rate'])}."]
    refused = summary.get("refused")
    if refused:
        lines += ["", "## Refusals", "",
                  f"{refused['runs']} runs of cases to be refused: {refused['refused']} refused, "
                  f"{_pct(refused['refused_correctly'])} correctly (nothing executed, the "
                  f"expected kind); kind as expected: {_pct(refused['kind_correct'])}.", "",
                  "| expected kind | reported kind | runs |", "|---|---|---|"]
        for row in refused["kinds"]:
            lines.append(f"| {row['expected']} | {row['got']} | {row['runs']} |")

    lines += ["", "## Per tag", "", "| tag | runs | executable | solved | minimal |",
              "|---|---|---|---|---|"]
    for tag, t in summary.get("per_tag", {}).items():
        lines.append(f"| {tag} | {t['runs']} | {_pct(t['executable_rate'])} "
                     f"| {_pct(t['solved_rate'])} | {_pct(t['minimal_rate'])} |")

    failed = [r for r in runs if not (r.executable and r.solved and r.minimal)]
    lines += ["", f"## Failures ({len(failed)} of {len(runs)} runs)", ""]
    if not failed:
        lines.append("None: every run was executable, solved and minimal.")
    else:
        lines += ["| case | backend | sample | outcome | exec | solved | minimal | steps | "
                  "reasons |", "|---|---|---|---|---|---|---|---|---|"]
        for r in failed:
            why = "; ".join(r.reasons).replace("|", "\\|") or "–"
            lines.append(
                f"| {r.case_id} | {r.backend} | {r.sample} | {r.outcome} "
                f"| {'yes' if r.executable else 'no'} | {'yes' if r.solved else 'no'} "
                f"| {'yes' if r.minimal else 'no'} | {r.steps}/{r.min_steps or '?'} | {why} |")
    return "\n".join(lines) + "\n"


def write_report(directory: str | Path, summary: dict[str, Any], runs: list[RunResult]) -> Path:
    """Write report.md, rates.png and results.json into ``directory``; return the report."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    write_chart(summary, out / "rates.png")
    (out / "results.json").write_text(
        json.dumps({"summary": summary, "runs": [r.to_dict() for r in runs]}, indent=2,
                   default=str) + "\n", encoding="utf-8")
    report = out / "report.md"
    report.write_text(render_markdown(summary, runs), encoding="utf-8")
    return report
