"""Rebuild the plant description and its service URLs from AAS objects.

The inverse of :mod:`flexprod.twin.builder`, working on basyx objects however they were
obtained (from our server, from an Eclipse BaSyx server, from a file). Objects are fetched
through two callables so that a client can fetch lazily and cache. Submodels are recognised by
their semantic ids, never by position, so any server's ordering works.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from basyx.aas import model

from flexprod.errors import DescriptionError, TwinConnectionError, TwinNotFoundError
from flexprod.model.description import (
    Clause,
    ComponentSpec,
    DocumentSpec,
    FunctionalitySpec,
    MaterialSpec,
    ModuleSpec,
    NameplateSpec,
    ParameterSpec,
    PlaceSpec,
    PlantDescription,
    Position,
    RuleSpec,
    SkillSpec,
    StateVarSpec,
    TermSpec,
    check_references,
)
from flexprod.model.recovery import RecoveryPolicy
from flexprod.twin import semantic_ids as sem
from flexprod.twin.interfaces import AID_SUBMODEL, ModuleInterface, read_interfaces
from flexprod.twin.values import (
    child,
    children,
    decode_value,
    name_of,
    read_bool,
    read_list,
    read_str,
)
from flexprod.twin.view import TwinPlant

__all__ = ["GetShell", "GetSubmodel", "find_plant_shell", "read_plant"]

GetShell = Callable[[str], model.AssetAdministrationShell]
GetSubmodel = Callable[[str], model.Submodel]


def find_plant_shell(shells: list[model.AssetAdministrationShell],
                     plant_id: str | None = None) -> model.AssetAdministrationShell:
    """The plant's shell among ``shells`` (asset type Plant; by plant idShort if several)."""
    plants = [s for s in shells if s.asset_information.asset_type == sem.own("Plant")]
    if plant_id is not None:
        plants = [s for s in plants if s.id_short == plant_id or s.id == plant_id]
    if not plants:
        raise TwinNotFoundError("no plant shell found on the AAS server"
                                + (f" for plant {plant_id!r}" if plant_id else ""))
    if len(plants) > 1:
        raise TwinNotFoundError(
            "several plant shells found; choose one: " + ", ".join(str(s.id) for s in plants))
    return plants[0]


def _semantic(obj: model.HasSemantics) -> str | None:
    ref = obj.semantic_id
    if ref is None or not ref.key:
        return None
    return str(ref.key[0].value)


def _submodels_of(shell: model.AssetAdministrationShell, get_submodel: GetSubmodel
                  ) -> dict[str, model.Submodel]:
    """The shell's submodels keyed by semantic id."""
    result: dict[str, model.Submodel] = {}
    for ref in shell.submodel:
        sm = get_submodel(str(ref.key[0].value))
        sid = _semantic(sm)
        if sid is not None:
            result[sid] = sm
    return result


def _need(submodels: dict[str, model.Submodel], semantic: str, where: str) -> model.Submodel:
    sm = submodels.get(semantic)
    if sm is None:
        raise TwinConnectionError(f"{where}: no submodel with semantic id {semantic!r}")
    return sm


def _str(container: model.Submodel | model.SubmodelElement, id_short: str) -> str:
    value = read_str(container, id_short, default=None)
    if value is None:
        raise TwinConnectionError(f"{container.id_short}: missing {id_short!r}")
    return value


def _opt_str(container: model.Submodel | model.SubmodelElement, id_short: str) -> str | None:
    element = child(container, id_short)
    return None if element is None else _str(container, id_short)


def _opt_value(container: model.Submodel | model.SubmodelElement, id_short: str) -> Any:
    element = child(container, id_short)
    return None if element is None else decode_value(element)


def _shell_of(entity: model.SubmodelElement) -> str:
    ref = child(entity, "Shell")
    if not isinstance(ref, model.ReferenceElement) or ref.value is None:
        raise TwinConnectionError(f"{entity.id_short}: no reference to a shell")
    return str(ref.value.key[-1].value)


def read_plant(plant_shell: model.AssetAdministrationShell, get_shell: GetShell,
               get_submodel: GetSubmodel, *, aas_url: str | None = None) -> TwinPlant:
    """The :class:`TwinPlant` that the plant shell and the shells it refers to describe."""
    sms = _submodels_of(plant_shell, get_submodel)
    where = f"plant shell {plant_shell.id}"
    info = _need(sms, sem.own("PlantInformation"), where)
    layout = {_str(e, "ModuleId"): e for e in children(_need(sms, sem.own("Layout"), where))}
    materials_sm = _need(sms, sem.own("Materials"), where)
    features_sm = _need(sms, sem.own("Features"), where)
    modules: list[ModuleSpec] = []
    urls: dict[tuple[str, str], str] = {}
    status: dict[str, str] = {}
    shell_ids: dict[str, str] = {}
    interfaces: dict[str, dict[str, ModuleInterface]] = {}
    for entity in children(_need(sms, sem.own("Modules"), where)):
        module_id = _str(entity, "ModuleId")
        shell = get_shell(_shell_of(entity))
        shell_ids[module_id] = str(shell.id)
        pos = layout.get(module_id)
        if pos is None:
            raise TwinConnectionError(f"{where}: module {module_id!r} has no position")
        module, module_urls, status_url, found = _read_module(
            shell, get_shell, get_submodel,
            Position(x=float(_opt_value(pos, "X")), y=float(_opt_value(pos, "Y"))))
        modules.append(module)
        interfaces[module.id] = dict(found)
        urls.update({(module.id, name): url for name, url in module_urls.items()})
        status[module.id] = status_url
    operational = sms.get(sem.own("OperationalData"))
    events = None if operational is None else _opt_str(operational, "EventsService")
    faults = None if operational is None else _opt_str(operational, "FaultsService")
    try:
        description = PlantDescription(
            id=_str(info, "Id"), name=_str(info, "Name"), description=_str(info, "Description"),
            materials=[MaterialSpec(name=_str(e, "Name"), synonyms=read_list(e, "Synonyms") or [])
                       for e in children(_need_child(materials_sm, "Materials"))],
            shapes=read_list(materials_sm, "Shapes") or [],
            features=_terms(_need_child(features_sm, "Features")),
            checks=_terms(_need_child(features_sm, "Checks")),
            rules=[RuleSpec(id=_str(e, "Id"), kind=_str(e, "Kind"),  # type: ignore[arg-type]
                            text=_str(e, "Text"), params=_opt_value(e, "Params") or {})
                   for e in children(_need(sms, sem.own("ProcessRules"), where))],
            modules=modules,
            stock=[],
            recovery=RecoveryPolicy.model_validate(_opt_value(info, "RecoveryPolicy") or {}),
        )
        check_references(description, file=f"AAS {plant_shell.id}")
    except (ValueError, DescriptionError) as exc:  # pydantic's ValidationError is a ValueError
        raise TwinConnectionError(f"the AAS does not describe a valid plant: {exc}") from exc
    return TwinPlant(description=description, functionality_urls=urls, status_urls=status,
                     events_url=events, faults_url=faults, aas_url=aas_url,
                     shell_ids=shell_ids, interfaces=interfaces)


def _need_child(container: model.Submodel | model.SubmodelElement, id_short: str
                ) -> model.SubmodelElement:
    element = child(container, id_short)
    if element is None:
        raise TwinConnectionError(f"{container.id_short}: missing {id_short!r}")
    return element


def _terms(container: model.SubmodelElement) -> list[TermSpec]:
    return [TermSpec(name=_str(e, "Name"), description=_str(e, "Description"))
            for e in children(container)]


def _clause(e: model.SubmodelElement) -> Clause:
    return Clause(expr=_str(e, "Expression"), text=_str(e, "Text"))


def _clauses(container: model.SubmodelElement, id_short: str) -> list[Clause]:
    return [_clause(e) for e in children(_need_child(container, id_short))]


def _parameters(container: model.SubmodelElement) -> list[ParameterSpec]:
    result = []
    for e in children(_need_child(container, "Parameters")):
        result.append(ParameterSpec(
            name=_str(e, "Name"), type=_str(e, "Type"),  # type: ignore[arg-type]
            description=_str(e, "Description"), minimum=_opt_value(e, "Minimum"),
            maximum=_opt_value(e, "Maximum"), enum=read_list(e, "Enum"),
            unit=_opt_str(e, "Unit"), default=_opt_value(e, "Default"),
            required=read_bool(e, "Required", True),
        ))
    return result


def _nameplate(sm: model.Submodel) -> NameplateSpec:
    def mlp(id_short: str) -> str:
        element = child(sm, id_short)
        if isinstance(element, model.MultiLanguageProperty) and element.value:
            return element.value.get("en", next(iter(element.value.values())))
        return ""

    return NameplateSpec(manufacturer=mlp("ManufacturerName"),
                         product_designation=mlp("ManufacturerProductDesignation"),
                         serial_number=read_str(sm, "SerialNumber") or "",
                         year_of_construction=read_str(sm, "YearOfConstruction") or "")


def _control_address(e: model.SubmodelElement, name: str,
                     interfaces: dict[str, ModuleInterface]) -> str:
    """The functionality's ``ControlUrl``, else the first AID interface's action for it (a
    twin written by other tools may describe its addresses in the AID only)."""
    url = _opt_str(e, "ControlUrl")
    if url:
        return url
    for interface in interfaces.values():
        if name in interface.actions:
            return interface.actions[name]
    raise TwinConnectionError(f"{e.id_short}: no control address (ControlUrl or AID action)")


def _read_module(shell: model.AssetAdministrationShell, get_shell: GetShell,
                 get_submodel: GetSubmodel, position: Position
                 ) -> tuple[ModuleSpec, dict[str, str], str, dict[str, ModuleInterface]]:
    where = f"module shell {shell.id}"
    sms = _submodels_of(shell, get_submodel)
    aid = sms.get(AID_SUBMODEL)
    interfaces: dict[str, ModuleInterface] = {
        str(k): v for k, v in (read_interfaces(aid) if aid else {}).items()}
    technical = _need(sms, sem.IDTA_TECHNICAL_DATA, where)
    general = _need_child(technical, "GeneralInformation")
    operational = _need(sms, sem.own("OperationalData"), where)
    funcs_by_component: dict[str, list[FunctionalitySpec]] = {}
    urls: dict[str, str] = {}
    for e in children(_need(sms, sem.own("Functionalities"), where)):
        func = FunctionalitySpec(
            name=_str(e, "Name"), description=_str(e, "Description"),
            message=_opt_str(e, "EventMessage"), parameters=_parameters(e),
            preconditions=_clauses(e, "Preconditions"),
            effects=_clauses(e, "Effects"), duration_s=float(_opt_value(e, "DurationS")),
            travel_to=_opt_str(e, "TravelTo"), duration_param=_opt_str(e, "DurationParam"),
            retryable=read_bool(e, "Retryable", True),
        )
        funcs_by_component.setdefault(_str(e, "Component"), []).append(func)
        urls[func.name] = _control_address(e, func.name, interfaces)
    components = []
    for entity in children(_need(sms, sem.own("Components"), where)):
        comp_id = _str(entity, "ComponentId")
        comp_shell = get_shell(_shell_of(entity))
        comp_sms = _submodels_of(comp_shell, get_submodel)
        components.append(ComponentSpec(
            id=comp_id, name=_str(entity, "Name"), kind=_str(entity, "Kind"),
            description=_str(entity, "Description"),
            functionalities=funcs_by_component.get(comp_id, []),
            nameplate=_nameplate(_need(comp_sms, sem.IDTA_NAMEPLATE, f"shell {comp_shell.id}")),
        ))
    skills = []
    for e in children(_need(sms, sem.IDTA_SKILLS, where)):
        skills.append(SkillSpec(
            id=_str(e, "Id"), name=_str(e, "Name"), description=_str(e, "Description"),
            kind=_str(e, "Kind"),  # type: ignore[arg-type]
            keywords=read_list(e, "Keywords") or [], realised_by=read_list(e, "RealisedBy") or [],
            parameters=_parameters(e), preconditions=_clauses(e, "Preconditions"),
            adds_features=read_list(e, "AddsFeatures") or [],
            adds_checks=read_list(e, "AddsChecks") or [],
            material_limit=_opt_str(e, "MaterialLimit"),
        ))
    handover = child(operational, "Handover")
    documentation = []
    docs_sm = sms.get(sem.IDTA_HANDOVER_DOCUMENTATION)
    for e in children(docs_sm) if docs_sm is not None else []:
        file = child(e, "DigitalFile")
        url = file.value if isinstance(file, model.File) and file.value else ""
        documentation.append(DocumentSpec(title=_str(e, "Title"),
                                          description=_str(e, "Description"), url=url))
    software_sm = sms.get(sem.own("Software"))
    module = ModuleSpec(
        id=_str(general, "ModuleId"), name=_str(general, "ModuleName"),
        kind=_str(general, "ModuleKind"), description=_str(general, "ModuleDescription"),
        position=position,
        places=[PlaceSpec(name=_str(e, "Name"), description=_str(e, "Description"))
                for e in children(_need_child(operational, "Places"))],
        state=[StateVarSpec(name=_str(e, "Name"), type=_str(e, "Type"),  # type: ignore[arg-type]
                            values=read_list(e, "Values"), initial=_opt_value(e, "Initial"),
                            description=_str(e, "Description"))
               for e in children(_need_child(operational, "StateVariables"))],
        handover=None if handover is None else _clause(handover),
        material_limits=_opt_value(technical, "MaterialLimits") or {},
        technical_data=_opt_value(technical, "TechnicalProperties") or {},
        components=components,
        skills=skills,
        nameplate=_nameplate(_need(sms, sem.IDTA_NAMEPLATE, where)),
        documentation=documentation,
        software={name_of(e): str(decode_value(e)) for e in children(software_sm)}
        if software_sm is not None else {},
    )
    status = _opt_str(operational, "StatusService") or next(
        (i.properties["status"] for i in interfaces.values() if "status" in i.properties), None)
    if not status:
        raise TwinConnectionError(f"{where}: no StatusService")
    return module, urls, status, interfaces
