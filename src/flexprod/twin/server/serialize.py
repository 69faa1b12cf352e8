"""JSON forms of AAS objects for the API: full (basyx's adapter), level/extent, $metadata,
$value (value-only, IDTA 01002 §11.4), $reference and $path.
"""

from __future__ import annotations

import base64
from typing import Any

from basyx.aas import model

from flexprod.errors import TwinRequestError
from flexprod.twin import encoding
from flexprod.twin.values import children, plain_value

__all__ = [
    "apply_extent",
    "apply_level",
    "element_paths",
    "metadata",
    "reference",
    "to_json",
    "value_only",
]

_CHILD_KEYS = ("submodelElements", "value", "statements", "annotations")
# the keys that hold an element's value, removed for $metadata
_VALUE_KEYS = {
    "Property": ("value", "valueId"), "MultiLanguageProperty": ("value", "valueId"),
    "Range": ("min", "max"), "ReferenceElement": ("value",), "File": ("value",),
    "Blob": ("value",), "SubmodelElementCollection": ("value",),
    "SubmodelElementList": ("value",), "Entity": ("statements",),
    "RelationshipElement": ("first", "second"),
    "AnnotatedRelationshipElement": ("first", "second", "annotations"),
    "BasicEventElement": ("observed",),
}


def to_json(obj: object) -> Any:
    """The standard (AAS 3.0) JSON serialisation of a basyx object, as Python data."""
    return encoding.jsonable(obj)


def _children_of(data: dict[str, Any]) -> list[dict[str, Any]]:
    if data.get("modelType") in ("Submodel",):
        return list(data.get("submodelElements", []))
    if data.get("modelType") in ("SubmodelElementCollection", "SubmodelElementList"):
        return list(data.get("value", []))
    if data.get("modelType") == "Entity":
        return list(data.get("statements", []))
    if data.get("modelType") == "AnnotatedRelationshipElement":
        return list(data.get("annotations", []))
    return []


def _strip_children(data: dict[str, Any]) -> None:
    mt = data.get("modelType")
    if mt in ("SubmodelElementCollection", "SubmodelElementList"):
        data.pop("value", None)
    elif mt == "Entity":
        data.pop("statements", None)
    elif mt == "AnnotatedRelationshipElement":
        data.pop("annotations", None)


def apply_level(data: dict[str, Any], level: str | None, *, is_list_item: bool = False) -> None:
    """``level=core``: keep only the direct children of the resource (without their children).

    ``is_list_item`` marks an element returned as an item of a list of elements (the children
    of a submodel), which is itself a direct child and so loses its own children.
    """
    if level != "core":
        return
    if is_list_item:
        _strip_children(data)
        return
    for c in _children_of(data):
        _strip_children(c)


def apply_extent(data: dict[str, Any], extent: str | None) -> None:
    """Without ``extent=withBlobValue`` the (possibly large) value of a Blob is left out."""
    if extent == "withBlobValue":
        return
    if data.get("modelType") == "Blob":
        data.pop("value", None)
    for key in _CHILD_KEYS:
        items = data.get(key)
        if isinstance(items, list):
            for item in items:
                if isinstance(item, dict):
                    apply_extent(item, extent)


def metadata(obj: model.Submodel | model.SubmodelElement) -> dict[str, Any]:
    """The $metadata form: everything but the value (not defined for Capability/Operation)."""
    data = to_json(obj)
    if isinstance(obj, model.Submodel):
        data.pop("submodelElements", None)
        return data
    if isinstance(obj, model.Capability | model.Operation):
        raise TwinRequestError(f"$metadata is not defined for a {type(obj).__name__}")
    for key in _VALUE_KEYS.get(data.get("modelType", ""), ()):
        data.pop(key, None)
    return data


def reference(obj: model.Referable) -> Any:
    """The $reference form: a model reference to the object."""
    return to_json(model.ModelReference.from_referable(obj))


def value_only(obj: model.Submodel | model.SubmodelElement, level: str | None = None,
               extent: str | None = None, depth: int = 0) -> Any:
    """The value-only ($value) serialisation of a submodel or submodel element."""
    deep = level != "core" or depth == 0
    if isinstance(obj, model.Submodel | model.SubmodelElementCollection | model.Entity):
        items = {e.id_short: value_only(e, level, extent, depth + 1)
                 for e in children(obj) if deep and _has_value(e)}
        if isinstance(obj, model.Entity):
            entity: dict[str, Any] = {"statements": items}
            if obj.entity_type is not None:  # SELF_MANAGED_ENTITY -> SelfManagedEntity
                entity["entityType"] = obj.entity_type.name.title().replace("_", "")
            if obj.global_asset_id:
                entity["globalAssetId"] = obj.global_asset_id
            if obj.specific_asset_id:
                entity["specificAssetIds"] = [to_json(a) for a in obj.specific_asset_id]
            return entity
        return items
    if isinstance(obj, model.SubmodelElementList):
        return [value_only(e, level, extent, depth + 1) for e in obj.value if deep]
    if isinstance(obj, model.Property):
        return _typed(obj.value, obj.value_type)
    if isinstance(obj, model.MultiLanguageProperty):
        return [{lang: text} for lang, text in (obj.value or {}).items()]
    if isinstance(obj, model.Range):
        return {"min": _typed(obj.min, obj.value_type), "max": _typed(obj.max, obj.value_type)}
    if isinstance(obj, model.File):
        return {"contentType": obj.content_type, "value": obj.value}
    if isinstance(obj, model.Blob):
        blob: dict[str, Any] = {"contentType": obj.content_type}
        if extent == "withBlobValue" and obj.value is not None:
            blob["value"] = base64.b64encode(obj.value).decode("ascii")
        return blob
    if isinstance(obj, model.ReferenceElement):
        return to_json(obj.value) if obj.value is not None else None
    if isinstance(obj, model.AnnotatedRelationshipElement):
        return {"first": to_json(obj.first), "second": to_json(obj.second),
                "annotations": [{a.id_short: value_only(a, level, extent, depth + 1)}
                                for a in obj.annotation]}
    if isinstance(obj, model.RelationshipElement):
        return {"first": to_json(obj.first), "second": to_json(obj.second)}
    if isinstance(obj, model.BasicEventElement):
        return {"observed": to_json(obj.observed)}
    raise TwinRequestError(f"$value is not defined for a {type(obj).__name__}")


def _has_value(e: model.SubmodelElement) -> bool:
    return not isinstance(e, model.Capability | model.Operation)


def _typed(value: Any, value_type: type) -> Any:
    """Numbers and booleans as JSON numbers/booleans, everything else as its XSD string."""
    return None if value is None else plain_value(value)


def element_paths(obj: model.Submodel | model.SubmodelElement, prefix: str,
                  level: str | None = None) -> list[str]:
    """The idShort paths of ``obj``'s descendants (only its children for ``level=core``)."""
    paths: list[str] = []
    if isinstance(obj, model.SubmodelElementList):
        for i, e in enumerate(obj.value):
            path = f"{prefix}[{i}]"
            paths.append(path)
            if level != "core":
                paths.extend(element_paths(e, path, level))
        return paths
    for e in children(obj):
        path = f"{prefix}.{e.id_short}" if prefix else str(e.id_short)
        paths.append(path)
        if level != "core":
            paths.extend(element_paths(e, path, level))
    return paths
