"""The intelligence layer: LLM backends, prompts, manager and operator agents,
the verifier and the built-in planner.

The agents know the plant only through a :class:`~flexprod.twin.view.TwinPlant` and a
:class:`~flexprod.model.state.PlantState`; they never import the simulator.
"""

from flexprod.agents.backends import (
    Backend,
    Completion,
    OpenAIBackend,
    PlannerBackend,
    ScriptedBackend,
    TranscriptEntry,
    make_backend,
)
from flexprod.agents.manager import ManagerAgent, plan
from flexprod.agents.operator import OperatorAgent
from flexprod.agents.planner import minimal_steps, plan_task
from flexprod.agents.types import FunctionalityCall, OperatorPlan, ProcessPlan, SkillStep
from flexprod.agents.verifier import verify_operator, verify_process

__all__ = [
    "Backend",
    "Completion",
    "FunctionalityCall",
    "ManagerAgent",
    "OpenAIBackend",
    "OperatorAgent",
    "OperatorPlan",
    "PlannerBackend",
    "ProcessPlan",
    "ScriptedBackend",
    "SkillStep",
    "TranscriptEntry",
    "make_backend",
    "minimal_steps",
    "plan",
    "plan_task",
    "verify_operator",
    "verify_process",
]
