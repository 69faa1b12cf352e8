"""Helpers for the MES tests: scripted agents and an in-process plant + MES harness.

The scripted agents stand in for ``flexprod.agents`` in the unit tests: the manager is the
built-in planner's search (``plan_task``), the operator the built-in functionality search;
``ScriptedAgents.overrides`` lets a test dictate a bad plan to see what the MES does with it.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable, Coroutine, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import httpx

from flexprod.agents.operator_search import search_calls
from flexprod.agents.planner import plan_task
from flexprod.agents.types import OperatorPlan, ProcessPlan, SkillStep
from flexprod.mes.agents import AgentUsage, OrderAgents
from flexprod.mes.executor import Mes, MesConfig
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.model.description import PlantDescription
from flexprod.model.state import PlantState
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.twin.view import TwinPlant, twin_from_description

T = TypeVar("T")
CONTROL = "http://plant.test"


def run(coro: Coroutine[Any, Any, T]) -> T:
    return asyncio.run(coro)


@dataclass
class ScriptedAgents:
    """Planner-backed manager and operator; counts what it was asked."""

    backend: str = "scripted"
    manager_calls: int = 0
    operator_calls: list[tuple[str, str]] = field(default_factory=list)
    operator_override: Callable[[SkillStep, TwinPlant, PlantState], OperatorPlan | None] | None \
        = None
    usage: AgentUsage = field(default_factory=AgentUsage)  # no model behind these agents
    uses_model: bool = True  # like a model: shown the module's recent events, in a thread
    events_seen: list[list[str]] = field(default_factory=list)

    def plan_task(self, task: str, twin: TwinPlant, state: PlantState) -> ProcessPlan:
        self.manager_calls += 1
        res = plan_task(task, twin, state)
        if not res.planned:
            return ProcessPlan(outcome="refused", task=task, reason=res.reason,
                               backend=self.backend)
        return ProcessPlan(outcome="planned", task=task, steps=res.steps,
                           workpiece=res.workpiece, target_features=res.target_features,
                           backend=self.backend)

    def plan_skill(self, step: SkillStep, twin: TwinPlant, state: PlantState,
                   events: Sequence[str] = ()) -> OperatorPlan:
        self.operator_calls.append((step.module, step.skill))
        self.events_seen.append(list(events))
        if self.operator_override is not None:
            plan = self.operator_override(step, twin, state)
            if plan is not None:
                return plan
        calls = search_calls(twin, state, step)
        return OperatorPlan(module=step.module, skill=step.skill, calls=calls,
                            backend=self.backend)


@dataclass
class Harness:
    plant: SimulatedPlant
    twin: TwinPlant
    mes: Mes
    store: OrderStore
    agents: OrderAgents
    http: httpx.AsyncClient

    def plant_calls(self) -> list[dict[str, Any]]:
        return [e.to_dict() for e in self.plant.events.since(0) if e.kind == "call"]


@contextlib.asynccontextmanager
async def harness(db: Path, *, description: PlantDescription | None = None,
                  agents: OrderAgents | None = None, config: MesConfig | None = None,
                  plant: SimulatedPlant | None = None) -> AsyncIterator[Harness]:
    desc = description or load_description()
    sim = plant or SimulatedPlant(desc)
    app = create_control_app(sim)
    twin = twin_from_description(desc, CONTROL)
    http = httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url=CONTROL)
    store = OrderStore(db)
    ag: OrderAgents = agents or ScriptedAgents()
    mes = Mes(store, twin, ag, http=http, config=config)
    await mes.start()
    try:
        yield Harness(sim, twin, mes, store, ag, http)
    finally:
        await mes.close()
        await http.aclose()
        store.close()


RETURNED_WOOD = {"id": "wp-returned-1", "material": "wood", "shape": "nameplate",
                 "features": ["milled"], "returned": True,
                 "location": {"module": "storage_1", "place": "B5"}}


def stock_with(*extra: dict[str, Any]) -> list[dict[str, Any]]:
    """The reference stock plus extra workpieces (for ``POST /admin/reset``)."""
    desc = load_description()
    return [w.model_dump(mode="json") for w in desc.stock] + list(extra)


def planner_mes(db: Path) -> tuple[SimulatedPlant, Mes]:
    """A simulated reference plant and an MES with the built-in planner on it, in process
    (for ``create_mes_app`` under a TestClient, which starts and stops the MES)."""
    from flexprod.mes.agents import make_agents

    desc = load_description()
    sim = SimulatedPlant(desc)
    http = httpx.AsyncClient(transport=httpx.ASGITransport(app=create_control_app(sim)),
                             base_url=CONTROL)
    return sim, Mes(OrderStore(db), twin_from_description(desc, CONTROL),
                    make_agents("planner"), http=http)
