"""How fast the built-in planner plans: ``python -m flexprod.agents.bench_speed``.

Reports the median and worst planning time (manager: task → process plan; operator: every step
of the plan → calls) for a set of tasks on the reference plant and on a generated plant of 50
modules (``flexprod.model.generate.generate_plant``). A benchmark, not a test: numbers depend
on the machine.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass

from flexprod.agents.operator_search import search_calls
from flexprod.agents.planner import plan_task
from flexprod.model import PlantDescription, apply_call, initial_state, load_description
from flexprod.twin.view import twin_from_description

__all__ = ["SpeedReport", "TASKS", "measure", "main"]

TASKS = [
    "produce a steel sheet with a hole",
    "produce a steel nameplate and there should be a painted logo",
    "polish an aluminium sheet, engrave a logo and coat it, then send it to the customer",
    "polish a wooden board",
]


@dataclass
class SpeedReport:
    plant: str
    modules: int
    manager_ms: list[float]
    operator_ms: list[float]
    steps: list[int]

    def lines(self) -> list[str]:
        def stat(xs: list[float]) -> str:
            return f"median {statistics.median(xs):7.2f} ms, max {max(xs):7.2f} ms" if xs else "-"

        return [f"{self.plant} ({self.modules} modules)",
                f"  manager  (task -> skill steps): {stat(self.manager_ms)}",
                f"  operator (all steps -> calls):  {stat(self.operator_ms)}",
                f"  plan lengths: {self.steps}"]


def measure(desc: PlantDescription, *, repeat: int = 5, tasks: list[str] | None = None
            ) -> SpeedReport:
    """Time the planner and the operator search on one plant."""
    twin = twin_from_description(desc, "http://127.0.0.1:5010")
    state = initial_state(desc)
    manager: list[float] = []
    operator: list[float] = []
    lengths: list[int] = []
    for task in tasks or TASKS:
        for i in range(repeat):
            start = time.perf_counter()
            result = plan_task(task, twin, state)
            manager.append((time.perf_counter() - start) * 1000)
            if i == 0:
                lengths.append(len(result.steps))
        if not result.planned:
            continue
        start = time.perf_counter()
        cur = state
        for step in result.steps:
            for call in search_calls(twin, cur, step):
                cur = apply_call(desc, cur, step.module, call.action, call.params).state
        operator.append((time.perf_counter() - start) * 1000)
    return SpeedReport(desc.id, len(desc.modules), manager, operator, lengths)


def main(argv: list[str] | None = None) -> None:
    """Print the report for the reference plant and a generated 50-module plant."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    plants = [load_description()]
    try:
        from flexprod.model.generate import generate_plant

        plants.append(generate_plant())
    except ImportError:
        print("(flexprod.model.generate is not available: no generated plant)")
    for desc in plants:
        print("\n".join(measure(desc, repeat=args.repeat).lines()))


if __name__ == "__main__":
    main()
