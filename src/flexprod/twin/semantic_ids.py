"""Semantic ids of the twin: IDTA templates where one exists, stable ids of our own elsewhere.

Every id of our own has a concept description (served under ``/concept-descriptions``) whose
definition says what the element means, so a generic AAS browser can explain our submodels.
"""

from __future__ import annotations

from basyx.aas import model

__all__ = [
    "CONCEPTS",
    "IDTA_CAPABILITY_DESCRIPTION",
    "IDTA_HANDOVER_DOCUMENTATION",
    "IDTA_NAMEPLATE",
    "IDTA_SKILLS",
    "IDTA_TECHNICAL_DATA",
    "concept_descriptions",
    "own",
    "semantic_ref",
]

# IDTA submodel templates (DESIGN.md §3)
IDTA_NAMEPLATE = "https://admin-shell.io/idta/nameplate/3/0/Nameplate"
IDTA_TECHNICAL_DATA = "0173-1#01-AHX837#002"
IDTA_HANDOVER_DOCUMENTATION = "0173-1#01-AHF578#003"
IDTA_CAPABILITY_DESCRIPTION = "https://admin-shell.io/idta/SubmodelTemplate/CapabilityDescription/1/0"
IDTA_SKILLS = "https://admin-shell.io/idta/ControlComponent/Skills/2/0"

# ECLASS properties of the Digital Nameplate 3.0
NP_MANUFACTURER_NAME = "0173-1#02-AAO677#002"
NP_PRODUCT_DESIGNATION = "0173-1#02-AAW338#001"
NP_SERIAL_NUMBER = "0173-1#02-AAM556#002"
NP_YEAR_OF_CONSTRUCTION = "0173-1#02-AAP906#001"

_OWN_PREFIX = "urn:flexprod:semantic:1:0:"

# name -> definition; one concept description each
CONCEPTS: dict[str, str] = {
    "Plant": "A modular production plant (the asset type of the plant's AAS).",
    "PlantInformation": "Identity of a modular production plant.",
    "Modules": "The modules a plant consists of, each with a reference to its AAS.",
    "Module": "A production module of the plant (an Entity referring to the module's AAS).",
    "ProcessRules": "The rules every production process on this plant must follow.",
    "ProcessRule": "A process rule: its id, kind (a fixed set of kinds), text and parameters.",
    "Layout": "Positions of the modules on the plant floor.",
    "Materials": "The workpiece materials (with synonyms) and shapes the plant knows.",
    "Features": "The processing features and checks a workpiece can acquire.",
    "Term": "A processing feature or a check: its name and what it means.",
    "Functionalities": "The functionalities of a module, each with its control service URL.",
    "Functionality": "A functionality: description, typed parameters, preconditions, effects, URL.",
    "Parameter": "A typed parameter of a functionality or a skill.",
    "Clause": "A machine-readable expression (flexprod expression language) with its text.",
    "ControlUrl": "The URL of the control service that executes the functionality (POST).",
    "Skill": "A skill of a module: realised by a sequence of functionalities.",
    "Components": "The components of a module, each with a reference to its AAS.",
    "Component": "A component of a module (an Entity referring to the component's AAS).",
    "OperationalData": "Where the live data of an asset is served; dynamic values are not copied.",
    "StatusService": "The URL of the live status service of a module (GET).",
    "EventsService": "The URL of the plant-wide event log of the control services (GET).",
    "FaultsService": "The URL of the plant's disturbance service: the armed faults (GET), "
                     "inject one (POST) or clear all (DELETE), for demonstrations and tests.",
    "StateVariable": "A state variable of a module: its type, allowed values and initial value.",
    "Place": "A place of a module that can hold one workpiece; the first is the working place.",
    "Software": "The software running on a module.",
    "Document": "A document handed over with the module.",
    "Value": "A typed value (an element of a list or mapping).",
}


def own(name: str) -> str:
    """The semantic id of one of our own concepts (must be listed in :data:`CONCEPTS`)."""
    if name not in CONCEPTS:
        raise KeyError(name)  # a programming error in the builder, not a client's fault
    return _OWN_PREFIX + name


def semantic_ref(semantic_id: str) -> model.ExternalReference:
    """An external reference to a semantic id (a global concept, not a model element)."""
    return model.ExternalReference((model.Key(model.KeyTypes.GLOBAL_REFERENCE, semantic_id),))


def concept_descriptions() -> list[model.ConceptDescription]:
    """One concept description per concept of our own."""
    result = []
    for name, definition in CONCEPTS.items():
        result.append(
            model.ConceptDescription(
                id_=own(name),
                id_short=name,
                description=model.MultiLanguageTextType({"en": definition}),
            )
        )
    return result
