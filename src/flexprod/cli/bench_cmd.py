"""CLI commands of the bench layer: ``flexprod bench``."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape

from flexprod.cli.common import (
    EXIT_ERROR,
    EXIT_FAILED,
    EXIT_OK,
    check_hint,
    check_mode,
    console,
    fail,
    print_json,
    usage_error,
)
from flexprod.errors import FlexprodError

__all__ = ["register"]



def _table(title: str, columns: tuple[str, ...]) -> Any:
    """A report table: the first column names the row (left), the numbers go right."""
    from rich.table import Table  # lazy, as in the rest of this module: --help stays fast

    table = Table(title=title)
    for i, col in enumerate(columns):
        table.add_column(col, justify="left" if i == 0 else "right")
    return table

def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.0f}%"


def _print_summary(summary: dict[str, Any]) -> None:
    """The tables of a run: first-round rates beside the paper's, final rates apart, what
    the verifier caught and repair recovered (with mutations), cost per order, tags."""
    from rich.table import Table

    from flexprod.bench.results import PAPER

    pct = _pct
    groups = summary["backends"]
    first = Table(title=f"flexprod bench: {summary['cases']} cases, {summary['runs']} runs, "
                        f"{summary.get('wall_s', 0):.1f} s — first round (the model's first "
                        "answer alone, judged on paper) beside the paper's")
    for col in ("backend (mode)", "runs", "exec", "solved", "minimal"):
        first.add_column(col, justify="left" if col.startswith("backend") else "right")
    for name, t in groups.items():
        f = t.get("first_round")
        first.add_row(escape(name), str(f["runs"]) if f else "0",
                      *(pct(f[k]) if f else "–"
                        for k in ("executable_rate", "solved_rate", "minimal_rate")))
    first.add_row(f"paper ({PAPER['model']}, no verifier)", str(PAPER["samples"]),
                  pct(PAPER["executable_rate"]), pct(PAPER["solved_rate"]),
                  pct(PAPER["minimal_rate"]), style="italic")
    console.print(first)

    final = Table(title="final (with the verifier and repair, as run on the plant; not "
                        "comparable with the paper's raw rates)")
    for col in ("backend (mode)", "runs", "exec", "solved", "minimal", "refused", "rounds",
                "read by"):
        final.add_column(col, justify="left" if col.startswith("backend") else "right")
    for name, t in groups.items():
        readers = ", ".join(f"{k} {v}" for k, v in (t.get("understood_by") or {}).items())
        final.add_row(escape(name), str(t["runs"]), pct(t["executable_rate"]),
                      pct(t["solved_rate"]), pct(t["minimal_rate"]), pct(t["refused_correctly"]),
                      f"{t['mean_rounds']:g}", escape(readers) or "–")
    console.print(final)

    mutated = {n: t["mutation"] for n, t in groups.items() if t.get("mutation")}
    if mutated:
        caught = Table(title="what the verifier caught before the plant (mutated answers; "
                             "goal: 100% caught, none escaped)")
        for col in ("backend (mode)", "mutated", "parser", "verifier", "stopped", "read",
                    "escaped", "caught"):
            caught.add_column(col, justify="left" if col.startswith("backend") else "right")
        for name, m in mutated.items():
            caught.add_row(escape(name), str(m["answers"]), str(m["parser"]), str(m["verifier"]),
                           str(m["stopped"]), str(m["read"]), str(m["escaped"]),
                           pct(m["catch_rate"]), style="bold red" if m["escaped"] else None)
        console.print(caught)
        kinds = _table("per mutation kind (all backends)", (
            "kind", "mutated", "parser", "verifier", "stopped", "read", "escaped", "caught"))
        for kind, k in (summary.get("mutation") or {}).get("per_kind", {}).items():
            kinds.add_row(escape(kind), str(k["answers"]), str(k["parser"]), str(k["verifier"]),
                          str(k["stopped"]), str(k["read"]), str(k["escaped"]),
                          pct(k["catch_rate"]))
        console.print(kinds)
        repair = _table("what repair recovered, and what it cost", (
            "backend (mode)", "mutated exch.", "sent back", "recovered", "repair",
            "repair calls", "repair tokens"))
        for name, m in mutated.items():
            rep = groups[name]["repair"]
            repair.add_row(escape(name), str(m["mutated_exchanges"]), str(m["sent_back"]),
                           str(m["recovered"]), pct(m["repair_rate"]), str(rep["calls"]),
                           f"{rep['tokens_in']}/{rep['tokens_out']}")
        console.print(repair)

    cost = _table("cost per order (means)", (
        "backend (mode)", "orders", "LLM calls", "tokens in", "tokens out", "latency ms",
        "p95 ms"))
    for name, t in groups.items():
        c = t["cost"]
        cost.add_row(escape(name), str(c["orders"]), f"{c['llm_calls_per_order']:g}",
                     f"{c['tokens_in_per_order']:.0f}", f"{c['tokens_out_per_order']:.0f}",
                     f"{c['latency_ms_per_order']:.0f}", f"{c['p95_ms']:.0f}")
    console.print(cost)

    tags = Table(title="per tag (all backends, final)")
    for col in ("tag", "runs", "exec", "solved", "minimal"):
        tags.add_column(col, justify="left" if col == "tag" else "right")
    for tag, t in summary["per_tag"].items():
        tags.add_row(escape(tag), str(t["runs"]), pct(t["executable_rate"]), pct(t["solved_rate"]),
                     pct(t["minimal_rate"]))
    console.print(tags)
    left = summary.get("left_out")
    if left:
        console.print(f"[dim]left out of every rate ({escape(left['why'])}): "
                      f"{escape(', '.join(left['cases']))} ({left['runs']} runs)[/]",
                      highlight=False)
    bad = [c for c in summary["per_case"] if not c.get("example")
           and (c["executable_rate"] < 1 or c["solved_rate"] < 1 or c["minimal_rate"] < 1)]
    if bad:
        console.print(f"[bold]{len(bad)} case(s) not fully executable, solved and minimal:[/]")
        for c in bad[:30]:
            console.print(f"  [yellow]{escape(c['id'])}[/]: "
                          f"{escape('; '.join(c['reasons'][:3]) or '–')}", highlight=False)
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
        table.add_row(escape(name), str(k["cases"]), f"{100 * (k['recovery_rate'] or 0):.0f}%",
                      str(k["done"]), num(k["extra_steps"]), num(k["makespan_overhead_s"]),
                      num(k["makespan_overhead_pct"], "%"),
                      style="bold" if name == "all" else None)
    console.print(table)
    for case in summary["cases"]:
        if not case["expected"]:
            console.print(f"  [yellow]{escape(case['case_id'])}[/]: "
                          f"{escape('; '.join(case['problems']))}", highlight=False)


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
                progress.update(task, advance=1, description=f"{escape(res.case_id)} "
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
            "--agent", help="Backend(s): planner, openai:MODEL, llamacpp:PATH, "
                            "mutate:RATE:INNER[:seed=N] (repeatable; default: "
                            "$FLEXPROD_AGENT or planner).")]
        = None,
        mode: Annotated[list[str] | None, typer.Option(
            "--mode", callback=check_mode,
            help="How a model works: understand (it reads the task into an order, "
                 "the built-in planner plans it) or plan (the paper's: it plans); "
                 "repeatable, each mode is run and reported apart (default: "
                 "understand). The planner backend has no mode.")]
        = None,
        hint: Annotated[str | None, typer.Option(
            "--hint", callback=check_hint,
            help="planner: let the built-in keyword reader help the model (its "
                 "reading as a hint; in plan mode the reference the plan is "
                 "checked against); the results say so.")]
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
        (manager, operators, verifier, MES, HTTP). First-round rates (the model's first
        answer alone) are shown beside the paper's, final rates (after the verifier's repair
        rounds) apart; cases whose task is a worked example of the prompt are left out.
        With --agent mutate:RATE:INNER, what the verifier caught and repair recovered.
        Exit code 0 unless the harness failed.
        """
        from flexprod.bench import stack_executor
        from flexprod.bench.harness import prompt_examples, run_bench
        from flexprod.bench.report import write_report
        from flexprod.bench.results import RunResult, summarize_all
        from flexprod.bench.suite import load_suite, public_suite_path
        from flexprod.model import load_description

        backends = list(dict.fromkeys(agent or [os.environ.get("FLEXPROD_AGENT") or "planner"]))
        modes: list[str | None] = [None]
        if mode:
            modes = list(dict.fromkeys(mode))
        if disturbances:
            if plant is not None:  # it ran the shipped suite on its own plants, silently
                usage_error("--plant does not apply to --disturbances: each case names the "
                            "plant it runs on (plant: in the suite, a shipped name or a "
                            "path); give a suite of your own with --suite FILE")
            _run_disturbances(suite, backends[0], timeout, as_json)
        try:
            description = load_description(plant)
            cases = load_suite(suite, description)
        except FlexprodError as exc:
            fail(exc, EXIT_ERROR)
        total = len(cases) * samples * len(backends) * len(modes)
        factory = stack_executor.make_factory(description, plant_path=plant, timeout_s=timeout)
        started = time.perf_counter()
        progress = _progress(as_json)
        try:
            with progress:
                task = progress.add_task("bench", total=total)

                def on_run(res: RunResult) -> None:
                    ok = res.executable and res.solved and res.minimal
                    progress.update(task, advance=1,
                                    description=f"{escape(res.group)} {escape(res.case_id)} "
                                                f"{'ok' if ok else 'FAIL'}")

                runs = run_bench(cases, description, backends, factory, samples=samples,
                                 jobs=jobs, on_run=on_run, modes=modes, hint=hint,
                                 examples=prompt_examples(description))
        except FlexprodError as exc:
            fail(f"the benchmark could not run: {exc}", EXIT_ERROR)
        summary = summarize_all(runs)
        summary["wall_s"] = round(time.perf_counter() - started, 3)
        summary["suite"] = str(suite or public_suite_path())
        summary["samples"] = samples
        if report is not None:
            path = write_report(report, summary, runs)
            if not as_json:
                console.print(f"report written to {path}", highlight=False, markup=False)
        if as_json:
            print_json(summary)
        else:
            _print_summary(summary)
        raise typer.Exit(EXIT_OK)
