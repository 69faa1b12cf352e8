"""CLI commands of the bench layer: ``flexprod bench``."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from flexprod.cli.common import EXIT_ERROR, EXIT_FAILED, EXIT_OK, console, fail, print_json
from flexprod.errors import FlexprodError

__all__ = ["register"]


def _print_summary(summary: dict[str, Any]) -> None:
    from rich.table import Table

    from flexprod.bench.results import PAPER

    def pct(v: float | None) -> str:
        return "–" if v is None else f"{100 * v:.0f}%"

    table = Table(title=f"flexprod bench: {summary['cases']} cases, {summary['runs']} runs, "
                        f"{summary.get('wall_s', 0):.1f} s")
    for col in ("backend", "runs", "exec", "solved", "minimal", "refused", "p50 ms",
                "p95 ms", "LLM", "tokens"):
        table.add_column(col, justify="left" if col == "backend" else "right")
    for name, t in summary["backends"].items():
        table.add_row(name, str(t["runs"]), pct(t["executable_rate"]), pct(t["solved_rate"]),
                      pct(t["minimal_rate"]), pct(t["refused_correctly"]),
                      f"{t['p50_ms']:.0f}", f"{t['p95_ms']:.0f}", str(t["llm_calls"]),
                      f"{t['tokens_in']}/{t['tokens_out']}")
        first = t.get("first_round")
        if first and t["llm_calls"]:
            table.add_row(f"  {name} (first round)", str(first["runs"]),
                          pct(first["executable_rate"]), pct(first["solved_rate"]),
                          pct(first["minimal_rate"]), "", "", "", "", "", style="dim")
    table.add_row(f"paper ({PAPER['model']})", str(PAPER["samples"]),
                  pct(PAPER["executable_rate"]), pct(PAPER["solved_rate"]),
                  pct(PAPER["minimal_rate"]), "", "", "", "", "", style="italic")
    console.print(table)
    tags = Table(title="per tag (all backends)")
    for col in ("tag", "runs", "exec", "solved", "minimal"):
        tags.add_column(col, justify="left" if col == "tag" else "right")
    for tag, t in summary["per_tag"].items():
        tags.add_row(tag, str(t["runs"]), pct(t["executable_rate"]), pct(t["solved_rate"]),
                     pct(t["minimal_rate"]))
    console.print(tags)
    bad = [c for c in summary["per_case"]
           if c["executable_rate"] < 1 or c["solved_rate"] < 1 or c["minimal_rate"] < 1]
    if bad:
        console.print(f"[bold]{len(bad)} case(s) not fully executable, solved and minimal:[/]")
        for c in bad[:30]:
            console.print(f"  [yellow]{c['id']}[/]: {'; '.join(c['reasons'][:3]) or '–'}",
                          highlight=False)
        if len(bad) > 30:
            console.print(f"  … and {len(bad) - 30} more (see --json or --report)")


def _print_disturbances(summary: dict[str, Any]) -> None:
    from rich.table import Table

    def num(v: float | None, unit: str = "") -> str:
        return "–" if v is None else f"{v:g}{unit}"

    table = Table(title=f"flexprod bench --disturbances: {summary['total']['cases']} cases, "
                        f"{summary.get('wall_s', 0):.1f} s")
    for col in ("disturbance", "cases", "as expected", "done", "extra steps",
                "makespan +s", "makespan +%"):
        table.add_column(col, justify="left" if col == "disturbance" else "right")
    for name, k in [*summary["kinds"].items(), ("all", summary["total"])]:
        table.add_row(name, str(k["cases"]), f"{100 * (k['recovery_rate'] or 0):.0f}%",
                      str(k["done"]), num(k["extra_steps"]), num(k["makespan_overhead_s"]),
                      num(k["makespan_overhead_pct"], "%"),
                      style="bold" if name == "all" else None)
    console.print(table)
    for case in summary["cases"]:
        if not case["expected"]:
            console.print(f"  [yellow]{case['case_id']}[/]: {'; '.join(case['problems'])}",
                          highlight=False)


def _progress(quiet: bool) -> Any:
    """The progress bar of a benchmark run (none with ``--json``: stdout is the result)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    return Progress("[progress.description]{task.description}", BarColumn(),
                    MofNCompleteColumn(), TimeElapsedColumn(),
                    console=console if not quiet else None, transient=quiet, disable=quiet)


def _run_disturbances(suite: Path | None, backend: str, timeout: float, as_json: bool) -> None:
    """``flexprod bench --disturbances``: exit 0 if every case ended as expected, else 3."""
    from flexprod.bench.disturbances import (
        DisturbanceResult,
        disturbance_suite_path,
        load_disturbance_suite,
        run_disturbances,
        summarize_disturbances,
    )

    try:
        cases = load_disturbance_suite(suite)
    except FlexprodError as exc:
        fail(exc, EXIT_ERROR)
    started = time.perf_counter()
    progress = _progress(as_json)
    try:
        with progress:
            task = progress.add_task("disturbances", total=len(cases))

            def on_case(res: DisturbanceResult) -> None:
                progress.update(task, advance=1, description=f"{res.case_id} "
                                f"{'ok' if res.expected else 'FAIL'}")

            results = run_disturbances(cases, backend, timeout_s=timeout, on_case=on_case)
    except FlexprodError as exc:
        fail(f"the benchmark could not run: {exc}", EXIT_ERROR)
    summary = summarize_disturbances(results)
    summary["wall_s"] = round(time.perf_counter() - started, 3)
    summary["suite"] = str(suite or disturbance_suite_path())
    summary["backend"] = backend
    if as_json:
        print_json(summary)
    else:
        _print_disturbances(summary)
    raise typer.Exit(EXIT_OK if all(r.expected for r in results) else EXIT_FAILED)


def register(app: typer.Typer) -> None:
    """Add this layer's commands to the main app."""

    @app.command("bench")
    def bench(
        suite: Annotated[Path | None, typer.Option(
            "--suite", help="A suite file (default: the public suite shipped with flexprod).")]
        = None,
        agent: Annotated[list[str] | None, typer.Option(
            "--agent", help="Backend(s): planner, openai:MODEL, llamacpp:PATH (repeatable; "
                            "default: $FLEXPROD_AGENT or planner).")]
        = None,
        samples: Annotated[int, typer.Option("--samples", min=1,
                                             help="Runs per case and backend.")] = 1,
        jobs: Annotated[int, typer.Option(
            "--jobs", min=1, help="Runs in parallel, one stack each (in threads: it pays off "
                                  "when the backend waits on a model server).")] = 1,
        as_json: Annotated[bool, typer.Option("--json", help="Print the totals as JSON.")]
        = False,
        report: Annotated[Path | None, typer.Option(
            "--report", help="Write report.md, rates.png and results.json into DIR.")] = None,
        plant: Annotated[Path | None, typer.Option(
            "--plant", help="The plant description (default: the reference plant).")] = None,
        timeout: Annotated[float, typer.Option(
            "--timeout", help="Seconds one run may take before it counts as failed.")] = 120.0,
        disturbances: Annotated[bool, typer.Option(
            "--disturbances", help="Run the disturbance suite instead (--suite: another "
            "disturbance suite): recovery rate, extra steps, makespan overhead per kind; "
            "exit 3 if a case did not end as expected.")] = False,
    ) -> None:
        """Measure plan quality like the paper: executable, solved, minimal, per case and tag.

        Each case runs in a fresh simulated plant in instant time through the whole stack
        (manager, operators, verifier, MES, HTTP). Exit code 0 unless the harness failed.
        """
        from flexprod.bench import stack_executor
        from flexprod.bench.harness import run_bench
        from flexprod.bench.report import write_report
        from flexprod.bench.results import RunResult, summarize_all
        from flexprod.bench.suite import load_suite, public_suite_path
        from flexprod.model import load_description

        backends = list(dict.fromkeys(agent or [os.environ.get("FLEXPROD_AGENT") or "planner"]))
        if disturbances:
            _run_disturbances(suite, backends[0], timeout, as_json)
        try:
            description = load_description(plant)
            cases = load_suite(suite, description)
        except FlexprodError as exc:
            fail(exc, EXIT_ERROR)
        total = len(cases) * samples * len(backends)
        factory = stack_executor.make_factory(description, plant_path=plant, timeout_s=timeout)
        started = time.perf_counter()
        progress = _progress(as_json)
        try:
            with progress:
                task = progress.add_task("bench", total=total)

                def on_run(res: RunResult) -> None:
                    ok = res.executable and res.solved and res.minimal
                    progress.update(task, advance=1,
                                    description=f"{res.backend} {res.case_id} "
                                                f"{'ok' if ok else 'FAIL'}")

                runs = run_bench(cases, description, backends, factory, samples=samples,
                                 jobs=jobs, on_run=on_run)
        except FlexprodError as exc:
            fail(f"the benchmark could not run: {exc}", EXIT_ERROR)
        summary = summarize_all(runs)
        summary["wall_s"] = round(time.perf_counter() - started, 3)
        summary["suite"] = str(suite or public_suite_path())
        summary["samples"] = samples
        if report is not None:
            path = write_report(report, summary, runs)
            if not as_json:
                console.print(f"report written to {path}")
        if as_json:
            print_json(summary)
        else:
            _print_summary(summary)
        raise typer.Exit(EXIT_OK)
