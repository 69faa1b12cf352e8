"""A functionality's parameters as OPC UA method arguments, and the arguments back as params.

The description's types map onto built-in OPC UA types (``int`` -> Int64, ``float`` ->
Double, ``bool`` -> Boolean, everything else -> String). The values a client sends are passed
to the plant as they are: the plant validates them (and words its refusal) exactly as it does
for a REST body, so the two interfaces cannot drift apart.
"""

from __future__ import annotations

from typing import Any

from asyncua import ua

from flexprod.errors import ParameterError
from flexprod.model.description import FunctionalitySpec, ParameterSpec

__all__ = ["MAX_REQUEST_ID", "REQUEST_ID", "TYPES", "argument", "check_size", "input_arguments",
           "output_argument", "params_of", "plain", "request_id_of", "variant"]

#: the first input argument of every functionality method: the idempotency key
REQUEST_ID = "request_id"
#: as long as a REST ``Idempotency-Key`` may be
MAX_REQUEST_ID = 200

#: description type -> OPC UA built-in type (state variables use the same table)
TYPES: dict[str, ua.VariantType] = {
    "int": ua.VariantType.Int64, "float": ua.VariantType.Double,
    "bool": ua.VariantType.Boolean, "str": ua.VariantType.String,
    "enum": ua.VariantType.String, "module": ua.VariantType.String,
    "workpiece": ua.VariantType.String,
}


def _type_of(kind: str) -> ua.VariantType:
    return TYPES.get(kind, ua.VariantType.String)


def argument(name: str, kind: ua.VariantType, description: str) -> ua.Argument:
    """One scalar argument description (what a client browses as InputArguments)."""
    return ua.Argument(Name=name, DataType=ua.NodeId(ua.Int32(kind.value)), ValueRank=-1,
                       ArrayDimensions=[], Description=ua.LocalizedText(description))


def _describe(p: ParameterSpec) -> str:
    parts = [p.description.strip() or p.name]
    if p.unit:
        parts.append(f"unit {p.unit}")
    if p.enum:
        parts.append("one of " + ", ".join(p.enum))
    if p.minimum is not None or p.maximum is not None:
        parts.append(f"range {p.minimum if p.minimum is not None else '-inf'}.."
                     f"{p.maximum if p.maximum is not None else 'inf'}")
    if not p.required:
        parts.append(f"optional (Null: default {p.default!r})")
    return "; ".join(parts)


def input_arguments(func: FunctionalitySpec) -> list[ua.Argument]:
    """``request_id`` then the parameters in the description's order, typed from it."""
    return [argument(REQUEST_ID, ua.VariantType.String,
                     "idempotency key: the same id with the same arguments replays the first "
                     "answer and runs nothing (empty: no key)")] + [
        argument(p.name, _type_of(p.type), _describe(p)) for p in func.parameters]


def output_argument(description: str) -> ua.Argument:
    """The one output of every method: ``result``, a JSON (or text) String."""
    return argument("result", ua.VariantType.String, description)


def plain(value: Any) -> Any:
    """The Python value of a Variant (or of a value already unwrapped)."""
    return value.Value if isinstance(value, ua.Variant) else value


def request_id_of(args: tuple[Any, ...]) -> str | None:
    """The idempotency key of a call: its first argument; Null or empty is none."""
    raw = plain(args[0]) if args else None
    if raw is None or raw == "":
        return None
    if not isinstance(raw, str):
        raise ParameterError(f"{REQUEST_ID}: expected a String, got {type(raw).__name__}",
                             parameter=REQUEST_ID, problem="type")
    if len(raw) > MAX_REQUEST_ID:
        raise ParameterError(f"{REQUEST_ID}: at most {MAX_REQUEST_ID} characters",
                             parameter=REQUEST_ID, problem="range")
    return raw


def params_of(func: FunctionalitySpec, args: tuple[Any, ...]) -> dict[str, Any] | None:
    """The parameters a call gives (after ``request_id``); a Null one is left out, so that
    the plant applies its default or says it is missing, as for a REST body without it."""
    values = [plain(a) for a in args[1:]]
    if len(values) > len(func.parameters):
        raise ParameterError(f"{func.name} takes {len(func.parameters)} argument(s) after "
                             f"{REQUEST_ID}, got {len(values)}", problem="count")
    params = {p.name: v for p, v in zip(func.parameters, values, strict=False) if v is not None}
    return params or None


def check_size(args: tuple[Any, ...], cap: int) -> None:
    """Refuse (ParameterError) arguments whose text is larger than a REST body may be."""
    size = sum(len(v.encode("utf-8", "surrogatepass")) for v in map(plain, args)
               if isinstance(v, str))
    if size > cap:
        raise ParameterError(f"the arguments are larger than {cap // 1024} KiB")


def variant(value: Any, kind: ua.VariantType) -> ua.Variant:
    """A value as a Variant of the variable's type; None is a Null variant."""
    if value is None:
        return ua.Variant()
    if kind is ua.VariantType.Double and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    elif kind is ua.VariantType.String and not isinstance(value, str):
        value = str(value)
    return ua.Variant(value, kind)
