"""The plant's address space: node ids, and the nodes of one module or of the plant.

Node ids are string ids in the plant's namespace, named as
:mod:`flexprod.model.addresses` says (the twin describes them with the same names).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from asyncua import Node, ua

from flexprod.model.addresses import PLANT_OBJECT, method_node, variable_node
from flexprod.model.description import FunctionalitySpec, ModuleSpec
from flexprod.plant.opcua.arguments import TYPES, argument, input_arguments, output_argument

__all__ = ["ModuleNodes", "PlantNodes", "add_module", "add_plant", "node_id"]

_STRING = ua.VariantType.String


def node_id(ns: int, text: str) -> ua.NodeId:
    return ua.NodeId(ua.String(text), ua.Int16(ns))


@dataclass
class ModuleNodes:
    """The nodes of one module whose values the server keeps up to date."""

    module: str
    obj: Node
    busy: ua.NodeId
    status: ua.NodeId
    last_error: ua.NodeId
    vars: dict[str, tuple[ua.NodeId, ua.VariantType]] = field(default_factory=dict)
    places: dict[str, ua.NodeId] = field(default_factory=dict)


@dataclass
class PlantNodes:
    """The plant-level object and its ``last_seq`` variable."""

    obj: Node
    last_seq: ua.NodeId


async def _describe(node: Node, text: str) -> None:
    """Set a node's Description attribute (what a generic client shows beside its name)."""
    await node.write_attribute(ua.AttributeIds.Description,
                               ua.DataValue(ua.Variant(ua.LocalizedText(text))))


async def _variable(parent: Node, ns: int, nid: str, name: str, value: ua.Variant,
                    description: str) -> ua.NodeId:
    kind = value.VariantType if value.VariantType is not ua.VariantType.Null else _STRING
    node = await parent.add_variable(node_id(ns, nid), ua.QualifiedName(name, ns), value,
                                     varianttype=kind)
    await _describe(node, description)
    return node.nodeid


MethodHandler = Callable[..., Any]


async def add_module(objects: Node, ns: int, mod: ModuleSpec,
                     handler: Callable[[FunctionalitySpec], MethodHandler]) -> ModuleNodes:
    """The module's object with its methods (``handler(func)`` runs one) and variables."""
    obj = await objects.add_object(node_id(ns, mod.id), ua.QualifiedName(mod.id, ns))
    await _describe(obj, f"{mod.name}: {mod.description.strip()}")
    for comp in mod.components:
        for func in comp.functionalities:
            method = await obj.add_method(
                node_id(ns, method_node(mod.id, func.name)), ua.QualifiedName(func.name, ns),
                handler(func), input_arguments(func),
                [output_argument("the JSON body the REST call answers")])
            await _describe(method, f"{func.description.strip()} (component {comp.id})")
    nodes = ModuleNodes(
        mod.id, obj,
        busy=await _variable(obj, ns, variable_node(mod.id, "busy"), "busy",
                             ua.Variant(False, ua.VariantType.Boolean),
                             "whether the module is carrying out a call now"),
        status=await _variable(obj, ns, variable_node(mod.id, "status"), "status",
                               ua.Variant("{}", _STRING),
                               "the JSON body of REST GET /{module}/status"),
        last_error=await _variable(obj, ns, variable_node(mod.id, "last_error"), "last_error",
                                   ua.Variant("", _STRING),
                                   "the JSON reason of the module's last refused call"))
    folder = await obj.add_folder(node_id(ns, variable_node(mod.id, "vars")),
                                  ua.QualifiedName("vars", ns))
    for var in mod.state:
        kind = TYPES.get(var.type, _STRING)
        nid = await _variable(folder, ns, variable_node(mod.id, "vars", var.name), var.name,
                              _initial(kind), var.description or var.name)
        nodes.vars[var.name] = (nid, kind)
    folder = await obj.add_folder(node_id(ns, variable_node(mod.id, "places")),
                                  ua.QualifiedName("places", ns))
    for place in mod.places:
        nodes.places[place.name] = await _variable(
            folder, ns, variable_node(mod.id, "places", place.name), place.name,
            ua.Variant("", _STRING), place.description or "the workpiece here (empty: free)")
    return nodes


def _initial(kind: ua.VariantType) -> ua.Variant:
    """A placeholder of the variable's type until the first refresh writes its value."""
    return ua.Variant({ua.VariantType.Boolean: False, ua.VariantType.Int64: 0,
                       ua.VariantType.Double: 0.0}.get(kind, ""), kind)


async def add_plant(objects: Node, ns: int, events_since: MethodHandler) -> PlantNodes:
    """``Objects/plant`` with ``events_since`` and ``last_seq``."""
    obj = await objects.add_object(node_id(ns, PLANT_OBJECT), ua.QualifiedName(PLANT_OBJECT, ns))
    await _describe(obj, "the plant as a whole: its event log")
    method = await obj.add_method(
        node_id(ns, method_node(PLANT_OBJECT, "events_since")),
        ua.QualifiedName("events_since", ns), events_since,
        [argument("since", ua.VariantType.Int64, "events after this seq (0: all kept)"),
         argument("last", ua.VariantType.Int64, "only the last N of them (0: all; at most "
                  "1000)"),
         argument("module", _STRING, "only this module's events (empty: all)"),
         argument("format", _STRING, '"json" (default when empty) or "text"')],
        [output_argument("the body of REST GET /events: a JSON list, or text lines")])
    await _describe(method, "the plant's events, as REST GET /events answers them")
    last_seq = await _variable(obj, ns, variable_node(PLANT_OBJECT, "last_seq"), "last_seq",
                               ua.Variant(0, ua.VariantType.Int64),
                               "the seq of the last event")
    return PlantNodes(obj, last_seq)
