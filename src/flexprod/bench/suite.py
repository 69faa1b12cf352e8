"""The benchmark suite format: a YAML file is a list of cases (a task and what must come of it).

A case::

    - id: paper-hole
      task: "produce a steel sheet with a hole"
      setup:                    # optional; default: the plant's own initial stock
        stock: default          # default | empty: start from the plant's stock or from nothing
        workpieces:             # added to the stock (an id of the stock is replaced)
          - {id: wp-ret-1, material: wood, shape: nameplate, location: storage_1,
             features: [milled], returned: true}
      expect:
        outcome: done           # done | refused
        material: steel         # optional: the material of the product
        features: [drilled]     # exactly these processing features at the end
        one_of: [[painted_pattern], [engraved_pattern]]   # instead of features: any of these
        location: storage_1     # optional; default storage_1 for done; ``outside`` = shipped
        min_steps: 9            # optional: the fewest skill steps (transports included)
      tags: [paper, single-feature]

Validation happens in two passes, like the plant description: pydantic checks shapes and
unknown keys (:func:`parse_suite`), then :func:`check_suite` checks the names against the
plant the suite runs on (features, checks, materials, shapes, modules, places). Both raise
:class:`~flexprod.errors.SuiteError` naming the file, the case id and the key at fault.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from flexprod.errors import SuiteError
from flexprod.model.description import (
    Location,
    PlantDescription,
    WorkpieceBase,
    WorkpieceSpec,
    yaml_problem,
)
from flexprod.model.state import OUTSIDE

__all__ = [
    "Case",
    "Expect",
    "Setup",
    "SetupWorkpiece",
    "case_stock",
    "check_suite",
    "load_suite",
    "parse_suite",
    "public_suite_path",
    "storage_module",
]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SetupWorkpiece(WorkpieceBase):
    """A workpiece put into the plant before the run (a returned product, a special stock)."""

    #: a module id (the first free place of it that is not its working place) or ``module/place``
    location: str


class Setup(_Strict):
    stock: Literal["default", "empty"] = "default"
    workpieces: list[SetupWorkpiece] = []


class Expect(_Strict):
    outcome: Literal["done", "refused"]
    material: str | None = None
    features: list[str] | None = None
    one_of: list[list[str]] | None = None
    location: str | None = None
    min_steps: int | None = Field(default=None, ge=1)

    @model_validator(mode="after")
    def _consistent(self) -> Expect:
        if self.features is not None and self.one_of is not None:
            raise ValueError("give either 'features' or 'one_of', not both")
        if self.outcome == "done" and self.features is None and self.one_of is None:
            raise ValueError("a 'done' case needs 'features' (possibly []) or 'one_of'")
        if self.outcome == "refused":
            for key in ("material", "features", "one_of", "location", "min_steps"):
                if getattr(self, key) is not None:
                    raise ValueError(f"{key!r} makes no sense for a refused case")
        if self.one_of is not None and not self.one_of:
            raise ValueError("'one_of' needs at least one feature set")
        return self

    @property
    def feature_sets(self) -> list[frozenset[str]]:
        """The acceptable final feature sets (one for ``features``, several for ``one_of``)."""
        if self.features is not None:
            return [frozenset(self.features)]
        return [frozenset(s) for s in self.one_of or []]


class Case(_Strict):
    id: str = Field(min_length=1)
    task: str = Field(min_length=1)
    setup: Setup | None = None
    expect: Expect
    tags: list[str] = []

    def target_location(self, plant: PlantDescription) -> str | None:
        """Where the product must be at the end: a module id, ``outside``, or None (refused)."""
        if self.expect.outcome != "done":
            return None
        return self.expect.location or storage_module(plant)


def storage_module(plant: PlantDescription) -> str:
    """The default home of a finished product: the first module with a ``store`` skill."""
    for mod in plant.modules:
        if any(s.kind == "store" for s in mod.skills):
            return mod.id
    return "storage_1"


def public_suite_path() -> Path:
    """The suite shipped with flexprod (used by ``flexprod bench`` by default)."""
    return Path(__file__).resolve().parent / "suites" / "public.yaml"


# --- loading -------------------------------------------------------------------------------


def _case_label(item: Any, index: int) -> str:
    if isinstance(item, dict) and isinstance(item.get("id"), str):
        return f"case {item['id']!r}"
    return f"case #{index + 1} (no id)"


def parse_suite(data: Any, *, file: str = "<memory>") -> list[Case]:
    """Validate parsed YAML data into cases; raise :class:`SuiteError` on the first problem."""
    if not isinstance(data, list):
        raise SuiteError(f"{file}: a suite file must be a list of cases")
    if not data:
        raise SuiteError(f"{file}: the suite holds no case")
    cases: list[Case] = []
    seen: set[str] = set()
    for index, item in enumerate(data):
        label = _case_label(item, index)
        if not isinstance(item, dict):
            raise SuiteError(f"{file}: {label}: a case must be a mapping")
        try:
            case = Case.model_validate(item)
        except ValidationError as exc:
            # a misspelt key also makes the right one "missing": name the unknown key first
            err = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")[0]
            loc = [str(x) for x in err["loc"]]
            msg = str(err["msg"]).removeprefix("Value error, ")
            if err["type"] == "extra_forbidden":
                msg = f"unknown key {loc[-1]!r}"
            elif err["type"] == "missing":
                msg = f"missing key {loc[-1]!r}"
            path = ".".join(loc) or "(case)"
            raise SuiteError(f"{file}: {label}: {path}: {msg}") from None
        if case.id in seen:
            raise SuiteError(f"{file}: {label}: id: duplicate case id {case.id!r}")
        seen.add(case.id)
        cases.append(case)
    return cases


def load_suite(path: str | Path | None = None,
               plant: PlantDescription | None = None) -> list[Case]:
    """Read a suite file (default: the public suite); check it against ``plant`` if given."""
    p = Path(path) if path is not None else public_suite_path()
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SuiteError(f"{p}: cannot read the file ({exc.strerror})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SuiteError(f"{p}: not valid YAML: {yaml_problem(exc)}") from exc
    cases = parse_suite(data, file=str(p))
    if plant is not None:
        check_suite(cases, plant, file=str(p))
    return cases


# --- names against the plant ---------------------------------------------------------------


def check_suite(cases: list[Case], plant: PlantDescription, *, file: str = "<memory>") -> None:
    """Check every name a case uses against the plant; raise on the first unknown one."""
    features = {f.name for f in plant.features}
    checks = {c.name for c in plant.checks}
    materials = set(plant.material_names)
    modules = {m.id for m in plant.modules}

    for case in cases:
        def fail(key: str, msg: str, case: Case = case) -> None:
            raise SuiteError(f"{file}: case {case.id!r}: {key}: {msg}")

        def known(kind: str, name: str, names: set[str], key: str) -> None:
            if name not in names:
                fail(key, f"unknown {kind} {name!r} (the plant knows: "
                          f"{', '.join(sorted(names)) or 'none'})")

        exp = case.expect
        if exp.material is not None:
            known("material", exp.material, materials, "expect.material")
        for f in exp.features or []:
            known("feature", f, features, "expect.features")
        for i, group in enumerate(exp.one_of or []):
            for f in group:
                known("feature", f, features, f"expect.one_of.{i}")
        if exp.location is not None and exp.location != OUTSIDE:
            known("module", exp.location, modules, "expect.location")
        if case.setup is not None:
            ids: set[str] = set()
            for i, wp in enumerate(case.setup.workpieces):
                key = f"setup.workpieces.{i}"
                if wp.id in ids:
                    fail(f"{key}.id", f"duplicate workpiece id {wp.id!r}")
                ids.add(wp.id)
                known("material", wp.material, materials, f"{key}.material")
                if wp.shape not in plant.shapes:
                    fail(f"{key}.shape", f"unknown shape {wp.shape!r} (the plant knows: "
                                         f"{', '.join(plant.shapes)})")
                for f in wp.features:
                    known("feature", f, features, f"{key}.features")
                for c in wp.checks:
                    known("check", c, checks, f"{key}.checks")
                mod_id, _, place = wp.location.partition("/")
                known("module", mod_id, modules, f"{key}.location")
                mod = plant.module(mod_id)
                if place and mod is not None and place not in [p.name for p in mod.places]:
                    fail(f"{key}.location", f"module {mod_id} has no place {place!r}")
            try:
                case_stock(case, plant)
            except SuiteError as exc:
                fail("setup", str(exc))


def case_stock(case: Case, plant: PlantDescription) -> list[WorkpieceSpec]:
    """The stock a run of ``case`` starts with: the plant's (or none) plus the setup pieces.

    A setup workpiece with the id of a stock workpiece replaces it; a location given as a
    module id takes the first free place of that module that is not its working place (or the
    working place when it has no other).
    """
    setup = case.setup or Setup()
    base = list(plant.stock) if setup.stock == "default" else []
    replaced = {wp.id for wp in setup.workpieces}
    stock = [wp for wp in base if wp.id not in replaced]
    occupied = {(wp.location.module, wp.location.place): wp.id for wp in stock}
    for wp in setup.workpieces:
        mod_id, _, place = wp.location.partition("/")
        mod = plant.module(mod_id)
        if mod is None:
            raise SuiteError(f"unknown module {mod_id!r} for workpiece {wp.id!r}")
        if place:
            if (mod_id, place) in occupied:
                raise SuiteError(f"{mod_id}/{place} already holds {occupied[(mod_id, place)]!r}")
        else:
            names = [p.name for p in mod.places]
            candidates = names[1:] or names
            free = [n for n in candidates if (mod_id, n) not in occupied]
            if not free:
                raise SuiteError(f"module {mod_id} has no free place for workpiece {wp.id!r}")
            place = free[0]
        occupied[(mod_id, place)] = wp.id
        stock.append(WorkpieceSpec(
            id=wp.id, material=wp.material, shape=wp.shape, features=list(wp.features),
            checks=list(wp.checks), returned=wp.returned,
            location=Location(module=mod_id, place=place),
        ))
    return stock
