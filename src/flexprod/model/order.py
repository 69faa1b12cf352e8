"""The order: the contract between a customer and the plant, as data.

Text, JSON, a web form and an LLM all produce an :class:`Order`; the MES stores it; the plan
carries its parameters to every functionality call; the benchmark's judge reads them back
from the plant's event log. An order lists products; each is ``quantity`` workpieces of a
``material`` and ``shape`` (or one named stock ``workpiece``), with ``features`` to make and
their parameters, ``rework`` (features a returned product has that are to be made again),
``checks`` asked for beyond the process rules, and a ``destination``: a storage module
(``"storage_1"``), a slot (``"storage_1/B8"``) or ``"outside"`` (shipped); none means the
plant's first storage.

The generic model says only shapes and limits; what a name means comes from the twin:
:func:`check_order` checks every detail against the plant description (materials, shapes,
features, their parameters' types, ranges, units and enum values, checks, slots) and raises
:class:`~flexprod.errors.OrderError` naming the detail and what the plant offers. A detail is
honoured or the order is refused: never silently dropped. :func:`order_schema` publishes the
JSON Schema of orders for one plant, with the twin's parameters in it.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from flexprod.errors import OrderError, ParameterError
from flexprod.model.description import ParameterSpec, PlantDescription
from flexprod.model.semantics import coerce_value
from flexprod.model.skills import (
    destination_parameter,
    feature_parameters,
    skills_adding,
    slot_names,
    storage_modules,
)
from flexprod.model.state import OUTSIDE, WorkpieceState

__all__ = [
    "named_piece_problem",
    "MAX_PRODUCTS",
    "MAX_QUANTITY",
    "REFUSAL_KINDS",
    "Order",
    "ProductOrder",
    "RefusalKind",
    "check_order",
    "order_schema",
    "order_text",
    "product_text",
    "products_problem",
    "quantity_problem",
    "resolve_destination",
]

#: the most workpieces one product line makes (the model's validation and every reader use it)
MAX_QUANTITY = 50
#: the most product lines one order has: one order, not a catalogue
MAX_PRODUCTS = 20
RefusalKind = Literal["material", "operation", "stock", "parameter", "language", "nothing",
                      "rules"]
REFUSAL_KINDS: tuple[str, ...] = ("material", "operation", "stock", "parameter", "language",
                                  "nothing", "rules")

Params = dict[str, str | int | float | bool]


def quantity_problem(quantity: float) -> str | None:
    """Why ``quantity`` cannot be a product's quantity, in words (``None``: it can).

    The same limits as :class:`ProductOrder`'s validation, so that a reader refuses a count a
    customer wrote ("-3 sheets", "1000 sheets") with a reason instead of failing validation.
    """
    if not math.isfinite(quantity) or quantity != int(quantity) or quantity < 1:
        return (f"{quantity:g}: a quantity is a positive whole number (1 to {MAX_QUANTITY} "
                "workpieces)")
    if quantity > MAX_QUANTITY:
        return (f"{int(quantity)} workpieces: one order makes at most {MAX_QUANTITY} of a "
                "product; split it into several orders")
    return None


def products_problem(count: int) -> str | None:
    """Why an order cannot have ``count`` product lines, in words (``None``: it can)."""
    if count > MAX_PRODUCTS:
        return (f"the task asks for {count} products; one order has at most {MAX_PRODUCTS}: "
                "split it")
    return None


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ProductOrder(_Strict):
    """One product line of an order (see the module doc)."""

    quantity: int = Field(1, ge=1, le=MAX_QUANTITY, description="how many workpieces to make")
    material: str | None = Field(None, description="the material; none: any the plant has")
    shape: str | None = Field(None, description="the shape of the raw stock to use")
    workpiece: str | None = Field(None, max_length=100,
                                  description="a stock id: make the product from this piece")
    returned: bool = Field(False, description="rework a returned product")
    features: dict[str, Params] = Field(
        default_factory=dict, description="feature name -> its parameters, e.g. "
        '{"drilled": {"diameter_mm": 8}}')
    rework: list[str] = Field(default_factory=list,
                              description="features the piece has that are made again")
    checks: list[str] = Field(default_factory=list,
                              description="checks asked for beyond the process rules")
    destination: str | None = Field(None, max_length=200, description=(
        'a storage module ("storage_1"), a slot ("storage_1/B8") or "outside"'))

    @property
    def ships(self) -> bool:
        return self.destination == OUTSIDE


class Order(_Strict):
    """What a customer asks for (see the module doc)."""

    products: list[ProductOrder] = Field(min_length=1, max_length=MAX_PRODUCTS)
    task: str | None = Field(None, description="the words the order was read from")

    @property
    def workpieces(self) -> int:
        """How many workpieces the order makes."""
        return sum(p.quantity for p in self.products)


# --- checking against the twin ----------------------------------------------------------------


def _range_text(par: ParameterSpec) -> str:
    unit = f" {par.unit}" if par.unit else ""
    if par.enum:
        return "one of " + ", ".join(par.enum)
    lo = "" if par.minimum is None else f"{par.minimum:g}"
    hi = "" if par.maximum is None else f"{par.maximum:g}"
    if lo and hi:
        return f"{lo}–{hi}{unit}"
    if lo:
        return f"at least {lo}{unit}"
    if hi:
        return f"at most {hi}{unit}"
    return f"a {par.type}"


def _check_parameter(plant: PlantDescription, feature: str, name: str, value: Any) -> Any:
    params = feature_parameters(plant, feature)
    if name not in params:
        offered = ", ".join(f"{n} ({_range_text(p)})" for n, (_, p) in params.items())
        raise OrderError(f"{feature}: the plant takes no parameter {name!r} for it "
                         f"(it takes: {offered or 'none'})", kind="parameter")
    mod, par = params[name]
    if isinstance(value, float) and not math.isfinite(value):
        raise OrderError(f"{feature} {name}: {value!r} is not a number", kind="parameter")
    try:
        return coerce_value(par, value, plant)
    except ParameterError as exc:
        if "out of range" not in str(exc) and "is not one of" not in str(exc):
            raise OrderError(f"{feature} {name}: {str(exc).split(': ', 1)[-1]} ({mod.id} "
                             f"takes {_range_text(par)})", kind="parameter") from None
        shown = _value_text(plant, feature, name, value)
        raise OrderError(f"{feature} {shown}: {mod.id} takes {_range_text(par)}",
                         kind="parameter") from None


def named_piece_problem(wp: WorkpieceState, product: ProductOrder) -> str | None:
    """What a named stock piece is not, of what the product line says it is (``None``: it
    fits): the planner's reason for refusing it, and the MES's when an order names it."""
    if product.material is not None and wp.material != product.material:
        return f"{wp.id} is {wp.material}, the order asks for {product.material}"
    if product.shape is not None and wp.shape != product.shape:
        return f"{wp.id} is a {wp.shape}, the order asks for a {product.shape}"
    if product.returned and not wp.returned:
        return f"{wp.id} is not a returned product"
    return None


def resolve_destination(plant: PlantDescription, destination: str | None
                        ) -> tuple[str, str | None]:
    """``(module id or "outside", slot or None)``; :class:`OrderError` for an unknown one."""
    stores = storage_modules(plant)
    if destination is None:
        if not stores:
            raise OrderError("the plant has no storage module to put the product in",
                             kind="rules")
        return stores[0].id, None
    if destination == OUTSIDE:
        return OUTSIDE, None
    module_id, _, slot = destination.partition("/")
    mod = next((m for m in stores if m.id == module_id), None)
    if mod is None:
        names = ", ".join([m.id for m in stores] + [OUTSIDE])
        raise OrderError(f"destination {destination!r}: not a storage module of this plant "
                         f"(destinations: {names})", kind="rules")
    if slot:
        slots = slot_names(mod)
        store = next((s for s in mod.skills if s.kind == "store"), None)
        if slot not in slots or store is None or destination_parameter(mod, store) is None:
            raise OrderError(f"slot {slot}: {mod.id} has no such slot (its slots: "
                             f"{', '.join(slots)})", kind="stock")
        return mod.id, slot
    return mod.id, None


def _check_product(plant: PlantDescription, product: ProductOrder, where: str) -> ProductOrder:
    materials = plant.material_names
    if product.material is not None and product.material not in materials:
        raise OrderError(f"{where}{product.material}: this plant has {', '.join(materials)}",
                         kind="material")
    if product.shape is not None and product.shape not in plant.shapes:
        raise OrderError(f"{where}shape {product.shape!r}: this plant has "
                         f"{', '.join(plant.shapes)}", kind="material")
    known = {f.name for f in plant.features}
    features: dict[str, Params] = {}
    for feature, params in product.features.items():
        if feature not in known or not skills_adding(plant, feature):
            raise OrderError(f"{where}feature {feature!r}: no skill of this plant makes it "
                             f"(features: {', '.join(sorted(known))})", kind="operation")
        features[feature] = {k: _check_parameter(plant, feature, k, v)
                             for k, v in params.items()}
    for feature in product.rework:
        if feature not in known:
            raise OrderError(f"{where}rework {feature!r}: not a feature of this plant",
                             kind="operation")
    checks = {c.name for c in plant.checks}
    for check in product.checks:
        if check not in checks:
            raise OrderError(f"{where}check {check!r}: this plant has "
                             f"{', '.join(sorted(checks))}", kind="operation")
    resolve_destination(plant, product.destination)
    if product.destination and "/" in product.destination and product.quantity != 1:
        slot = product.destination.partition("/")[2]
        raise OrderError(f"{where}{product.quantity} workpieces cannot all go into slot {slot} "
                         "(a slot holds one)", kind="stock")
    if product.workpiece is not None and product.quantity != 1:
        raise OrderError(f"{where}a named workpiece ({product.workpiece}) makes one product, "
                         f"not {product.quantity}", kind="stock")
    if not features and not product.rework and not product.checks and not product.ships:
        raise OrderError(f"{where}the product asks for nothing this plant does", kind="nothing")
    return product.model_copy(update={"features": features})


def check_order(order: Order, plant: PlantDescription) -> Order:
    """The order with its parameters in the twin's types; :class:`OrderError` on the first
    detail the plant cannot honour."""
    many = len(order.products) > 1
    products = [_check_product(plant, p, f"product {i}: " if many else "")
                for i, p in enumerate(order.products, start=1)]
    named = [p.workpiece for p in products if p.workpiece is not None]
    if len(named) != len(set(named)):
        raise OrderError("the same workpiece is named for two products", kind="stock")
    slots = [p.destination for p in products if p.destination and "/" in p.destination]
    if len(slots) != len(set(slots)):
        raise OrderError("two products are to go into the same slot", kind="stock")
    return order.model_copy(update={"products": products})


# --- in words ---------------------------------------------------------------------------------


def _value_text(plant: PlantDescription, feature: str, name: str, value: Any) -> str:
    par = feature_parameters(plant, feature).get(name)
    label = name
    unit = par[1].unit if par else None
    if unit and label.endswith("_" + unit):
        label = label[: -len(unit) - 1]
    label = label.replace("_", " ")
    shown = f"{value:g}" if isinstance(value, float) else str(value)
    if par and par[1].enum and isinstance(value, str) and value in par[1].enum:
        return shown
    return f"{label} {shown}" + (f" {unit}" if unit else "")


def product_text(plant: PlantDescription, product: ProductOrder) -> str:
    """``2 × steel sheet · drilled (diameter 8 mm) · coated red · to storage_1``."""
    what = " ".join(x for x in (product.material or "any material", product.shape or "")
                    if x)
    if product.workpiece:
        what = f"{product.workpiece} ({what})"
    if product.returned:
        what = "returned " + what
    parts = [f"{product.quantity} × {what}"]
    for feature, params in product.features.items():
        values = [_value_text(plant, feature, k, v) for k, v in params.items()]
        enum_only = values and all(v == str(params[k]) for k, v in zip(params, values,
                                                                        strict=True))
        if enum_only:
            parts.append(f"{feature} {' '.join(values)}")
        else:
            parts.append(feature + (f" ({', '.join(values)})" if values else ""))
    for feature in product.rework:
        if feature not in product.features:
            parts.append(f"{feature} again")
    parts.extend(f"check {c}" for c in product.checks)
    dest = product.destination
    if dest == OUTSIDE:
        parts.append("shipped out")
    else:
        try:
            module, slot = resolve_destination(plant, dest)
        except OrderError:
            module, slot = str(dest), None
        parts.append(f"to {module}/{slot}" if slot else f"to {module}")
    return " · ".join(parts)


def order_text(plant: PlantDescription, order: Order) -> str:
    """One line per product joined by ``;`` (what ``Understood:`` prints)."""
    return "; ".join(product_text(plant, p) for p in order.products)


# --- the published schema ---------------------------------------------------------------------


def _parameter_schema(par: ParameterSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"description": par.description or par.name}
    if par.enum:
        out["enum"] = list(par.enum)
    elif par.type == "int":
        out["type"] = "integer"
    elif par.type == "float":
        out["type"] = "number"
    elif par.type == "bool":
        out["type"] = "boolean"
    else:
        out["type"] = "string"
    if par.minimum is not None and not par.enum:
        out["minimum"] = par.minimum
    if par.maximum is not None and not par.enum:
        out["maximum"] = par.maximum
    if par.unit:
        out["x-unit"] = par.unit
    if par.default is not None:
        out["default"] = par.default
    return out


def order_schema(plant: PlantDescription) -> dict[str, Any]:
    """The JSON Schema of orders for this plant: the generic shape with the twin's names."""
    schema = Order.model_json_schema()
    product = schema["$defs"]["ProductOrder"]
    props = product["properties"]
    props["material"] = {"anyOf": [{"enum": plant.material_names}, {"type": "null"}],
                         "default": None, "description": props["material"]["description"]}
    props["shape"] = {"anyOf": [{"enum": list(plant.shapes)}, {"type": "null"}],
                      "default": None, "description": props["shape"]["description"]}
    features: dict[str, Any] = {}
    for term in plant.features:
        if not skills_adding(plant, term.name):
            continue
        params = {n: _parameter_schema(p) for n, (_, p) in
                  feature_parameters(plant, term.name).items()}
        features[term.name] = {"type": "object", "description": term.description,
                               "properties": params, "additionalProperties": False}
    props["features"] = {"type": "object", "properties": features,
                         "additionalProperties": False,
                         "description": props["features"]["description"]}
    names = sorted(features)
    props["rework"] = {"type": "array", "items": {"enum": names},
                       "description": props["rework"]["description"]}
    props["checks"] = {"type": "array", "items": {"enum": [c.name for c in plant.checks]},
                       "description": props["checks"]["description"]}
    dests = [OUTSIDE]
    for mod in storage_modules(plant):
        dests.append(mod.id)
        dests.extend(f"{mod.id}/{s}" for s in slot_names(mod))
    props["destination"] = {"anyOf": [{"enum": dests}, {"type": "null"}], "default": None,
                            "description": props["destination"]["description"]}
    schema["title"] = f"flexprod order for {plant.name}"
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return schema
