"""The plant model: the description file format, its expression language, state and semantics.

This package is pure (no I/O besides reading a description file, no clock, no network). The
simulator enforces these semantics; the agents use them to predict and verify, on objects
that the twin client rebuilds from the AAS.
"""

from flexprod.model.description import (
    ModuleSpec,
    PlantDescription,
    SkillSpec,
    load_description,
    parse_description,
    reference_plant_path,
)
from flexprod.model.semantics import apply_call, initial_state, validate_params
from flexprod.model.state import OUTSIDE, PlantState, WorkpieceState

__all__ = [
    "OUTSIDE",
    "ModuleSpec",
    "PlantDescription",
    "PlantState",
    "SkillSpec",
    "WorkpieceState",
    "apply_call",
    "initial_state",
    "load_description",
    "parse_description",
    "reference_plant_path",
    "validate_params",
]
