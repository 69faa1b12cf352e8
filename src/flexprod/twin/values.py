"""Typed values as submodel elements, and back.

The twin must carry every static fact of the plant description so that a client can rebuild it
exactly. Plain values become ``Property`` elements whose ``valueType`` keeps the Python type
(``xs:boolean``, ``xs:long``, ``xs:double``, ``xs:string``); lists become
``SubmodelElementList``; mappings become ``SubmodelElementCollection``. Names that are not
valid idShorts are sanitised and the real name is kept in a ``FlexprodName`` qualifier.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

from basyx.aas import model
from basyx.aas.adapter.json import StrictAASFromJsonDecoder

from flexprod.errors import TwinConnectionError, TwinError
from flexprod.twin.ids import id_short_for
from flexprod.twin.semantic_ids import own, semantic_ref

__all__ = [
    "NAME_QUALIFIER",
    "aas_object",
    "child",
    "children",
    "decode_value",
    "encode_value",
    "name_of",
    "named",
    "plain_value",
    "prop",
    "read_bool",
    "read_list",
    "read_str",
    "string_list",
]

NAME_QUALIFIER = "FlexprodName"

_XS = model.datatypes


def named(element: model.SubmodelElement, name: str, taken: set[str] | None = None
          ) -> model.SubmodelElement:
    """Give ``element`` an idShort for ``name``; keep ``name`` in a qualifier if it differs."""
    element.id_short = id_short_for(name, taken)
    if element.id_short != name:
        element.qualifier.add(model.Qualifier(NAME_QUALIFIER, _XS.String, name))
    return element


def name_of(element: model.SubmodelElement) -> str:
    """The real name of an element (its qualifier if sanitised, else its idShort)."""
    for q in element.qualifier:
        if q.type == NAME_QUALIFIER and isinstance(q.value, str):
            return q.value
    return element.id_short or ""


def prop(id_short: str | None, value: Any, *, semantic: str | None = None,
         value_type: type | None = None) -> model.Property:
    """A property holding a plain value with the value type that keeps its Python type."""
    vt = value_type or _value_type(value)
    if vt is _XS.String and value == "":
        value = None  # an empty string is kept as "no value" (read back as "")
    return model.Property(
        id_short, vt, value,
        semantic_id=semantic_ref(semantic) if semantic else None,
    )


def _value_type(value: Any) -> type:
    if isinstance(value, bool):
        return _XS.Boolean
    if isinstance(value, int):
        return _XS.Long
    if isinstance(value, float):
        return _XS.Double
    if isinstance(value, str):
        return _XS.String
    raise TwinError(f"cannot represent {value!r} ({type(value).__name__}) as a property")


def string_list(id_short: str, values: Iterable[str], *, semantic: str | None = None
                ) -> model.SubmodelElementList:
    """A list of strings (kept in order)."""
    return model.SubmodelElementList(
        id_short, model.Property, value=[model.Property(None, _XS.String, v or None)
                                         for v in values],
        value_type_list_element=_XS.String,
        semantic_id=semantic_ref(semantic) if semantic else None,
    )


def encode_value(name: str | None, value: Any, taken: set[str] | None = None
                 ) -> model.SubmodelElement:
    """Encode a JSON-like value (not None) as a submodel element named ``name``.

    ``name`` is None for list items (items of a SubmodelElementList have no idShort).
    """
    element: model.SubmodelElement
    if isinstance(value, dict):
        inner: set[str] = set()
        items = [encode_value(str(k), v, inner) for k, v in value.items() if v is not None]
        element = model.SubmodelElementCollection(None, value=items)
    elif isinstance(value, list):
        element = _encode_list(value)
    else:
        element = prop(None, value)
    element.semantic_id = semantic_ref(own("Value"))
    if name is not None:
        named(element, name, taken)
    return element


def _encode_list(values: list[Any]) -> model.SubmodelElementList:
    if not values:
        return model.SubmodelElementList(None, model.Property, value_type_list_element=_XS.String)
    kinds = {type(v) for v in values}
    if len(kinds) != 1:
        names = sorted(k.__name__ for k in kinds)
        raise TwinError(f"cannot represent a list of mixed types {names}")
    first = values[0]
    items = [encode_value(None, v) for v in values]
    if isinstance(first, dict):
        return model.SubmodelElementList(None, model.SubmodelElementCollection, value=items)
    if isinstance(first, list):
        return model.SubmodelElementList(None, model.SubmodelElementList, value=items)
    return model.SubmodelElementList(None, model.Property, value=items,
                                     value_type_list_element=_value_type(first))


def decode_value(element: model.SubmodelElement) -> Any:
    """The JSON-like value an element encodes (inverse of :func:`encode_value`)."""
    if isinstance(element, model.Property):
        if element.value is None:
            return "" if element.value_type is _XS.String else None
        return plain_value(element.value)
    if isinstance(element, model.SubmodelElementList):
        return [decode_value(e) for e in element.value]
    if isinstance(element, model.SubmodelElementCollection):
        return {name_of(e): decode_value(e) for e in element.value}
    raise TwinConnectionError(
        f"element {element.id_short!r}: a {type(element).__name__} is not a value")


def plain_value(value: Any) -> Any:
    """A basyx value (its types subclass Python's) as a JSON primitive: numbers and booleans
    as such, everything else in its XSD lexical form (a date as ``2024-01-02T03:04:05``)."""
    if isinstance(value, bool):
        return bool(value)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    return model.datatypes.xsd_repr(value)


def aas_object(data: Any, error: type[TwinError], where: str) -> object:
    """The basyx object that AAS JSON ``data`` describes, or ``error`` naming ``where``.

    basyx's strict decoder raises ValueError, TypeError or KeyError on malformed input; this
    is the one place they become ours (a client's bad request, or a server's bad answer).
    """
    try:
        return json.loads(json.dumps(data), cls=StrictAASFromJsonDecoder)
    except (ValueError, TypeError, KeyError) as exc:
        raise error(f"{where}: not a valid AAS object: {exc}") from exc


def children(container: model.Submodel | model.SubmodelElement) -> list[model.SubmodelElement]:
    """The child elements of a submodel, collection, list or entity (in order)."""
    if isinstance(container, model.Submodel):
        return list(container.submodel_element)
    if isinstance(container, model.SubmodelElementCollection | model.SubmodelElementList):
        return list(container.value)
    if isinstance(container, model.Entity):
        return list(container.statement)
    return []


def child(container: model.Submodel | model.SubmodelElement, id_short: str
          ) -> model.SubmodelElement | None:
    """The child with that idShort, or None."""
    return next((e for e in children(container) if e.id_short == id_short), None)


def read_str(container: model.Submodel | model.SubmodelElement, id_short: str,
             default: str | None = "") -> str | None:
    """A string property's value ("" when the property holds no value, default when absent)."""
    element = child(container, id_short)
    if element is None:
        return default
    if not isinstance(element, model.Property):
        raise TwinConnectionError(f"{id_short!r} is not a property")
    return "" if element.value is None else str(element.value)


def read_bool(container: model.Submodel | model.SubmodelElement, id_short: str,
              default: bool) -> bool:
    element = child(container, id_short)
    if element is None:
        return default
    value = decode_value(element)
    if not isinstance(value, bool):
        raise TwinConnectionError(f"{id_short!r} is not a boolean")
    return value


def read_list(container: model.Submodel | model.SubmodelElement, id_short: str
              ) -> list[Any] | None:
    """The items of a list element, or None when the element is absent."""
    element = child(container, id_short)
    if element is None:
        return None
    value = decode_value(element)
    if not isinstance(value, list):
        raise TwinConnectionError(f"{id_short!r} is not a list")
    return value
