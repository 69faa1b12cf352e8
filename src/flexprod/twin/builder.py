"""Build the plant's digital twin (Asset Administration Shells) from a plant description.

One AAS for the plant, one per module, one per component, cascaded: the plant's ``Modules``
submodel refers to the module shells, a module's ``Components`` submodel to its component
shells. A module carries the submodels of the paper's Figure 5 (Skills, Functionalities,
Components, TechnicalData, OperationalData, Documentation, Software, Nameplate). Every static
fact of the description is in the twin (``flexprod.twin.reader`` rebuilds it exactly); dynamic
data is not: OperationalData refers to the live status service instead.

The base URL of the control services is a parameter, so one description can be described as
running on localhost or elsewhere.
"""

from __future__ import annotations

import mimetypes
from dataclasses import dataclass, field

from basyx.aas import model

from flexprod.model.description import (
    Clause,
    ComponentSpec,
    DocumentSpec,
    FunctionalitySpec,
    ModuleSpec,
    NameplateSpec,
    ParameterSpec,
    PlantDescription,
    SkillSpec,
    StateVarSpec,
    TermSpec,
)
from flexprod.twin import ids
from flexprod.twin import semantic_ids as sem
from flexprod.twin.addresses import ServiceAddresses
from flexprod.twin.interfaces import (
    OpcUaAddress,
    aid_submodel,
    http_interface,
    opcua_interface,
    plant_interface,
)
from flexprod.twin.values import encode_value, named, prop, string_list

__all__ = [
    "DEFAULT_CONTROL_URL",
    "DELEGATION_QUALIFIER",
    "PARAMETER_TYPES",
    "TwinEnvironment",
    "build_twin",
]

DEFAULT_CONTROL_URL = "http://127.0.0.1:5010"
DELEGATION_QUALIFIER = "invocationDelegation"  # the qualifier Eclipse BaSyx uses for the same

_XS = model.datatypes
PARAMETER_TYPES: dict[str, type] = {
    "int": _XS.Long, "float": _XS.Double, "bool": _XS.Boolean, "str": _XS.String,
    "enum": _XS.String, "module": _XS.String, "workpiece": _XS.String,
}


@dataclass
class TwinEnvironment:
    """Shells, submodels and concept descriptions of one plant, in a stable order."""

    shells: list[model.AssetAdministrationShell] = field(default_factory=list)
    submodels: list[model.Submodel] = field(default_factory=list)
    concept_descriptions: list[model.ConceptDescription] = field(default_factory=list)
    # shell id -> the ids of its submodels in the order they were added
    submodel_order: dict[str, list[str]] = field(default_factory=dict)
    plant_shell_id: str = ""

    def add_shell(self, shell: model.AssetAdministrationShell,
                  submodels: list[model.Submodel]) -> None:
        for sm in submodels:
            shell.submodel.add(model.ModelReference.from_referable(sm))
            self.submodels.append(sm)
        self.shells.append(shell)
        self.submodel_order[shell.id] = [sm.id for sm in submodels]

    def object_store(self) -> model.DictIdentifiableStore[model.Identifiable]:
        """All objects in one basyx object store (for the file adapters)."""
        store: model.DictIdentifiableStore[model.Identifiable] = model.DictIdentifiableStore()
        for obj in [*self.shells, *self.submodels, *self.concept_descriptions]:
            store.add(obj)
        return store


def build_twin(description: PlantDescription, control_url: str = DEFAULT_CONTROL_URL, *,
               opcua: OpcUaAddress | None = None) -> TwinEnvironment:
    """The twin of ``description`` whose services live under ``control_url`` (and, with
    ``opcua``, whose modules are reached on that OPC UA server instead)."""
    where = ServiceAddresses(control_url, opcua)
    env = TwinEnvironment(concept_descriptions=sem.concept_descriptions())
    plant = description.id
    env.plant_shell_id = ids.plant_shell_id(plant)
    plant_shell = model.AssetAdministrationShell(
        model.AssetInformation(
            model.AssetKind.INSTANCE,
            global_asset_id=ids.plant_asset_id(plant),
            asset_type=sem.own("Plant"),
        ),
        id_=env.plant_shell_id,
        id_short=ids.id_short_for(plant),
        description=_text(description.name),
    )
    env.add_shell(plant_shell, _plant_submodels(description, where))
    for module in description.modules:
        _add_module(env, plant, module, where)
    return env


def _text(text: str) -> model.MultiLanguageTextType | None:
    """A short English description for generic AAS browsers (LangStringTextType: ≤1023)."""
    text = text.strip()
    return model.MultiLanguageTextType({"en": text[:1023]}) if text else None


def _submodel(id_: str, id_short: str, semantic: str,
              elements: list[model.SubmodelElement]) -> model.Submodel:
    return model.Submodel(id_, id_short=id_short, semantic_id=sem.semantic_ref(semantic),
                          submodel_element=elements)


def _smc(id_short: str | None, elements: list[model.SubmodelElement],
         semantic: str | None = None) -> model.SubmodelElementCollection:
    return model.SubmodelElementCollection(
        id_short, value=elements, semantic_id=sem.semantic_ref(semantic) if semantic else None)


def _smc_list(id_short: str, items: list[model.SubmodelElementCollection],
              semantic: str) -> model.SubmodelElementList:
    return model.SubmodelElementList(
        id_short, model.SubmodelElementCollection, value=items,
        semantic_id_list_element=sem.semantic_ref(semantic))


def _shell_ref(shell_id: str) -> model.ModelReference[model.AssetAdministrationShell]:
    return model.ModelReference(
        (model.Key(model.KeyTypes.ASSET_ADMINISTRATION_SHELL, shell_id),),
        model.AssetAdministrationShell)


def _uri(id_short: str, url: str, semantic: str) -> model.Property:
    return prop(id_short, url, semantic=sem.own(semantic), value_type=_XS.AnyURI)


# --- plant ---------------------------------------------------------------------------------


def _plant_submodels(d: PlantDescription, where: ServiceAddresses) -> list[model.Submodel]:
    p = d.id
    taken: set[str] = set()
    modules = []
    for m in d.modules:
        entity = model.Entity(
            None, model.EntityType.SELF_MANAGED_ENTITY,
            statement=[prop("ModuleId", m.id),
                       model.ReferenceElement("Shell", _shell_ref(ids.shell_id(p, m.id)))],
            # AASd-014: a self-managed entity names its asset by exactly one of the two ids
            global_asset_id=ids.asset_id(p, m.id),
            semantic_id=sem.semantic_ref(sem.own("Module")),
        )
        modules.append(named(entity, m.id, taken))
    taken = set()
    rules = [named(_smc(None, [
        prop("Id", r.id), prop("Kind", r.kind), prop("Text", r.text),
        *([encode_value("Params", dict(r.params))] if r.params else []),  # absent: no params
    ], sem.own("ProcessRule")), r.id, taken) for r in d.rules]
    taken = set()
    layout = [named(_smc(None, [
        prop("ModuleId", m.id), prop("X", float(m.position.x)), prop("Y", float(m.position.y)),
    ]), m.id, taken) for m in d.modules]
    materials = _smc_list("Materials", [
        _smc(None, [prop("Name", mat.name), string_list("Synonyms", mat.synonyms)])
        for mat in d.materials], sem.own("Materials"))

    def terms(id_short: str, items: list[TermSpec]) -> model.SubmodelElementList:
        return _smc_list(id_short, [
            _smc(None, [prop("Name", t.name), prop("Description", t.description)])
            for t in items], sem.own("Term"))

    return [
        # the rules first: generic AAS tools (aas-test-engines) inspect a shell's first
        # submodel, and this one has nested collections, lists and properties
        _submodel(ids.plant_submodel_id(p, "ProcessRules"), "ProcessRules",
                  sem.own("ProcessRules"), rules),
        _submodel(ids.plant_submodel_id(p, "Modules"), "Modules", sem.own("Modules"), modules),
        _submodel(ids.plant_submodel_id(p, "PlantInformation"), "PlantInformation",
                  sem.own("PlantInformation"),
                  [prop("Id", d.id), prop("Name", d.name), prop("Description", d.description),
                   encode_value("RecoveryPolicy", d.recovery.model_dump(mode="json"))]),
        _submodel(ids.plant_submodel_id(p, "Layout"), "Layout", sem.own("Layout"), layout),
        _submodel(ids.plant_submodel_id(p, "Materials"), "Materials", sem.own("Materials"),
                  [materials, string_list("Shapes", d.shapes)]),
        _submodel(ids.plant_submodel_id(p, "Features"), "Features", sem.own("Features"),
                  [terms("Features", list(d.features)), terms("Checks", list(d.checks))]),
        _submodel(ids.plant_submodel_id(p, "OperationalData"), "OperationalData",
                  sem.own("OperationalData"),
                  [_uri("EventsService", where.events(), "EventsService"),
                   _uri("FaultsService", where.faults(), "FaultsService")]),
        aid_submodel(ids.plant_submodel_id(p, "AssetInterfacesDescription"), [
            plant_interface(where.control_url, where.opcua, f"{d.name}: event log")]),
    ]


# --- modules -------------------------------------------------------------------------------


def _interfaces(sm_id: str, m: ModuleSpec, where: ServiceAddresses) -> model.Submodel:
    """The module's Asset Interfaces Description: its REST or its OPC UA interface."""
    funcs = [(f.name, f.description) for c in m.components for f in c.functionalities]
    title = f"{m.name} ({m.id})"
    interface = (opcua_interface(where.opcua, m.id, funcs, title) if where.opcua is not None
                 else http_interface(where.control_url, m.id, funcs, title))
    return aid_submodel(sm_id, [interface])


def _add_module(env: TwinEnvironment, p: str, m: ModuleSpec, where: ServiceAddresses) -> None:
    shell = model.AssetAdministrationShell(
        model.AssetInformation(model.AssetKind.INSTANCE, global_asset_id=ids.asset_id(p, m.id),
                               asset_type=sem.own("Module")),
        id_=ids.shell_id(p, m.id),
        id_short=ids.id_short_for(m.id),
        description=_text(m.description),
    )

    def sm_id(name: str) -> str:
        return ids.submodel_id(p, m.id, name)

    taken: set[str] = set()
    skills = [named(_skill(s), s.id, taken) for s in m.skills]
    taken = set()
    funcs = [named(_functionality(c, f, where.functionality(m.id, f.name)), f.name, taken)
             for c in m.components for f in c.functionalities]
    taken = set()
    comps = [named(_component_entity(p, m, c), c.id, taken) for c in m.components]
    operational: list[model.SubmodelElement] = [
        _uri("StatusService", where.status(m.id), "StatusService"),
        _smc_list("Places", [_smc(None, [prop("Name", pl.name),
                                         prop("Description", pl.description)])
                             for pl in m.places], sem.own("Place")),
        _smc_list("StateVariables", [_state_var(v) for v in m.state], sem.own("StateVariable")),
    ]
    if m.handover is not None:
        operational.append(_clause("Handover", m.handover))
    taken = set()
    documents = [named(_document(doc), f"Document{i + 1:02d}", taken)
                 for i, doc in enumerate(m.documentation)]
    taken = set()
    software = [encode_value(k, v, taken) for k, v in m.software.items()]
    technical = [
        _smc("GeneralInformation", [prop("ModuleId", m.id), prop("ModuleName", m.name),
                                    prop("ModuleKind", m.kind),
                                    prop("ModuleDescription", m.description)]),
        encode_value("TechnicalProperties", dict(m.technical_data)),
        encode_value("MaterialLimits", {k: list(v) for k, v in m.material_limits.items()}),
    ]
    submodels = [
        _nameplate(sm_id("Nameplate"), m.nameplate),
        _submodel(sm_id("TechnicalData"), "TechnicalData", sem.IDTA_TECHNICAL_DATA, technical),
        _submodel(sm_id("Skills"), "Skills", sem.IDTA_SKILLS, skills),
        _submodel(sm_id("Functionalities"), "Functionalities", sem.own("Functionalities"), funcs),
        _submodel(sm_id("Components"), "Components", sem.own("Components"), comps),
        _submodel(sm_id("OperationalData"), "OperationalData", sem.own("OperationalData"),
                  operational),
        _submodel(sm_id("Documentation"), "Documentation", sem.IDTA_HANDOVER_DOCUMENTATION,
                  documents),
        _submodel(sm_id("Software"), "Software", sem.own("Software"), software),
        _interfaces(sm_id("AssetInterfacesDescription"), m, where),
    ]
    env.add_shell(shell, submodels)
    for c in m.components:
        _add_component(env, p, m, c)


def _add_component(env: TwinEnvironment, p: str, m: ModuleSpec, c: ComponentSpec) -> None:
    shell = model.AssetAdministrationShell(
        model.AssetInformation(model.AssetKind.INSTANCE,
                               global_asset_id=ids.component_asset_id(p, m.id, c.id),
                               asset_type=sem.own("Component")),
        id_=ids.component_shell_id(p, m.id, c.id),
        id_short=ids.id_short_for(c.id),
        description=_text(c.description),
    )
    env.add_shell(shell, [_nameplate(ids.component_submodel_id(p, m.id, c.id, "Nameplate"),
                                     c.nameplate)])


def _component_entity(p: str, m: ModuleSpec, c: ComponentSpec) -> model.Entity:
    return model.Entity(
        None, model.EntityType.SELF_MANAGED_ENTITY,
        statement=[prop("ComponentId", c.id), prop("Name", c.name), prop("Kind", c.kind),
                   prop("Description", c.description),
                   model.ReferenceElement("Shell",
                                          _shell_ref(ids.component_shell_id(p, m.id, c.id)))],
        global_asset_id=ids.component_asset_id(p, m.id, c.id),  # AASd-014: one id, not two
        semantic_id=sem.semantic_ref(sem.own("Component")),
    )


def _nameplate(id_: str, n: NameplateSpec) -> model.Submodel:
    elements: list[model.SubmodelElement] = []
    for id_short, value, semantic in (
        ("ManufacturerName", n.manufacturer, sem.NP_MANUFACTURER_NAME),
        ("ManufacturerProductDesignation", n.product_designation, sem.NP_PRODUCT_DESIGNATION),
    ):
        if value:
            elements.append(model.MultiLanguageProperty(
                id_short, model.MultiLanguageTextType({"en": value[:1023]}),
                semantic_id=sem.semantic_ref(semantic)))
    for id_short, value, semantic in (
        ("SerialNumber", n.serial_number, sem.NP_SERIAL_NUMBER),
        ("YearOfConstruction", n.year_of_construction, sem.NP_YEAR_OF_CONSTRUCTION),
    ):
        if value:
            elements.append(prop(id_short, value, semantic=semantic))
    return _submodel(id_, "Nameplate", sem.IDTA_NAMEPLATE, elements)


def _clause(id_short: str | None, c: Clause) -> model.SubmodelElementCollection:
    return _smc(id_short, [prop("Expression", c.expr), prop("Text", c.text)], sem.own("Clause"))


def _clauses(id_short: str, clauses: list[Clause]) -> model.SubmodelElementList:
    return _smc_list(id_short, [_clause(None, c) for c in clauses], sem.own("Clause"))


def _parameter(par: ParameterSpec) -> model.SubmodelElementCollection:
    elements: list[model.SubmodelElement] = [
        prop("Name", par.name), prop("Type", par.type), prop("Description", par.description),
        prop("Required", par.required),
    ]
    if par.minimum is not None:
        elements.append(prop("Minimum", float(par.minimum)))
    if par.maximum is not None:
        elements.append(prop("Maximum", float(par.maximum)))
    if par.enum is not None:
        elements.append(string_list("Enum", par.enum))
    if par.unit is not None:
        elements.append(prop("Unit", par.unit))
    if par.default is not None:  # a float parameter's default is an xs:double, even if 6
        default = float(par.default) if par.type == "float" and isinstance(
            par.default, int) and not isinstance(par.default, bool) else par.default
        elements.append(encode_value("Default", default))
    return _smc(None, elements, sem.own("Parameter"))


def _parameters(params: list[ParameterSpec]) -> model.SubmodelElementList:
    return _smc_list("Parameters", [_parameter(par) for par in params], sem.own("Parameter"))


def _skill(s: SkillSpec) -> model.SubmodelElementCollection:
    elements: list[model.SubmodelElement] = [
        prop("Id", s.id), prop("Name", s.name), prop("Description", s.description),
        prop("Kind", s.kind), string_list("Keywords", s.keywords),
        string_list("RealisedBy", s.realised_by), _parameters(list(s.parameters)),
        _clauses("Preconditions", list(s.preconditions)),
        string_list("AddsFeatures", s.adds_features), string_list("AddsChecks", s.adds_checks),
    ]
    if s.material_limit is not None:
        elements.append(prop("MaterialLimit", s.material_limit))
    elements.append(model.Capability(
        "Capability", semantic_id=sem.semantic_ref(sem.IDTA_CAPABILITY_DESCRIPTION),
        description=_text(s.description)))
    return _smc(None, elements, sem.own("Skill"))


def _functionality(c: ComponentSpec, f: FunctionalitySpec, url: str
                   ) -> model.SubmodelElementCollection:
    elements: list[model.SubmodelElement] = [
        prop("Name", f.name), prop("Description", f.description), prop("Component", c.id),
        _parameters(list(f.parameters)), _clauses("Preconditions", list(f.preconditions)),
        _clauses("Effects", list(f.effects)), prop("DurationS", float(f.duration_s)),
        prop("Retryable", f.retryable),
    ]
    if f.message is not None:
        elements.append(prop("EventMessage", f.message))
    if f.travel_to is not None:
        elements.append(prop("TravelTo", f.travel_to))
    if f.duration_param is not None:
        elements.append(prop("DurationParam", f.duration_param))
    elements.append(_uri("ControlUrl", url, "ControlUrl"))
    elements.append(_operation(f, url))
    return _smc(None, elements, sem.own("Functionality"))


def _operation(f: FunctionalitySpec, url: str) -> model.Operation:
    """The functionality as an AAS Operation whose invocation is delegated to ``url``."""
    taken: set[str] = set()
    inputs = [named(model.Property(None, PARAMETER_TYPES[par.type]), par.name, taken)
              for par in f.parameters]
    outputs = [model.Property("Success", _XS.Boolean), model.Property("Response", _XS.String)]
    return model.Operation(
        "Invoke",
        input_variable=inputs,
        output_variable=outputs,
        qualifier=[model.Qualifier(DELEGATION_QUALIFIER, _XS.String, url)],
        description=_text(f.description),
    )


def _state_var(v: StateVarSpec) -> model.SubmodelElementCollection:
    elements: list[model.SubmodelElement] = [
        prop("Name", v.name), prop("Type", v.type), prop("Description", v.description)]
    if v.values is not None:
        elements.append(string_list("Values", v.values))
    if v.initial is not None:
        elements.append(encode_value("Initial", v.initial))
    return _smc(None, elements, sem.own("StateVariable"))


def _document(doc: DocumentSpec) -> model.SubmodelElementCollection:
    elements: list[model.SubmodelElement] = [prop("Title", doc.title),
                                             prop("Description", doc.description)]
    if doc.url:
        content_type = mimetypes.guess_type(doc.url)[0] or "application/octet-stream"
        elements.append(model.File("DigitalFile", content_type, doc.url))
    return _smc(None, elements, sem.own("Document"))
