"""What the MES needs from the intelligence layer, and the adapter to ``flexprod.agents``.

The MES asks two things: a verified process plan for a task (the manager agent) and verified
functionality calls for one skill step (the operator agent of the step's module). Both work on
the :class:`~flexprod.twin.view.TwinPlant` and a :class:`~flexprod.model.state.PlantState`
rebuilt from the live status services; neither ever sees the simulator.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from flexprod.agents.types import OperatorPlan, ProcessPlan, SkillStep
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant

__all__ = ["LayerAgents", "OrderAgents", "make_agents"]


@runtime_checkable
class OrderAgents(Protocol):
    """The manager and the operator agents, as the MES calls them (synchronously, in a thread).

    ``plan_task`` returns a plan with ``outcome`` ``planned`` or ``refused``; ``plan_skill``
    returns the calls or raises :class:`~flexprod.errors.PlanRefused` (or another
    :class:`~flexprod.errors.AgentError`). Both plans are verified against the twin.
    """

    backend: str

    def plan_task(self, task: str, twin: TwinPlant, state: PlantState) -> ProcessPlan: ...

    def plan_skill(self, step: SkillStep, twin: TwinPlant, state: PlantState) -> OperatorPlan: ...


class LayerAgents:
    """The agents of ``flexprod.agents``: one manager, one operator agent per module.

    They share one backend (one model endpoint, one transcript).
    """

    def __init__(self, spec: str | None = None) -> None:
        from flexprod.agents.backends import make_backend
        from flexprod.agents.manager import ManagerAgent

        self._backend = make_backend(spec)
        self.backend = self._backend.name
        self._manager = ManagerAgent(self._backend)
        self._operators: dict[str, Any] = {}

    @property
    def backend_object(self) -> Any:
        """The shared backend (its ``transcript`` records every prompt and answer)."""
        return self._backend

    def plan_task(self, task: str, twin: TwinPlant, state: PlantState) -> ProcessPlan:
        return self._manager.plan(task, twin, state)

    def plan_skill(self, step: SkillStep, twin: TwinPlant, state: PlantState) -> OperatorPlan:
        from flexprod.agents.operator import OperatorAgent

        op = self._operators.get(step.module)
        if op is None:
            op = self._operators[step.module] = OperatorAgent(self._backend)
        plan: OperatorPlan = op.plan(step, twin, state)
        return plan


def make_agents(spec: str | None = None) -> OrderAgents:
    """The agents for a backend spec (``planner``, ``openai:MODEL``, ``llamacpp:PATH``)."""
    return LayerAgents(spec)
