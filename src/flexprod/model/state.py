"""The state of a plant as plain data: module variables, places, workpieces.

The simulator keeps one of these as its truth; the agents rebuild one from the live status
services to check a plan step by step. Where a workpiece is follows from the places (a place
holds at most one workpiece id), so a location can never disagree with the places; the
invariant check proves that every workpiece is in exactly one place.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

from flexprod.errors import InvariantError, PreconditionError
from flexprod.model.expressions import PlaceRef

__all__ = ["OUTSIDE", "PlantState", "WorkpieceState"]

#: the pseudo module id for "outside the production area" (shipped products)
OUTSIDE = "outside"


@dataclass
class WorkpieceState:
    id: str
    material: str
    shape: str = "sheet"
    features: list[str] = field(default_factory=list)
    checks: list[str] = field(default_factory=list)
    returned: bool = False
    rejected: bool = False  # a check found the material faulty: never stock again

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id, "material": self.material, "shape": self.shape,
            "features": sorted(self.features), "checks": sorted(self.checks),
            "returned": self.returned, "rejected": self.rejected,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> WorkpieceState:
        return cls(
            id=str(data["id"]), material=str(data["material"]),
            shape=str(data.get("shape", "sheet")), features=list(data.get("features", [])),
            checks=list(data.get("checks", [])), returned=bool(data.get("returned", False)),
            rejected=bool(data.get("rejected", False)),
        )


@dataclass
class PlantState:
    """Variables and places of every module, the workpieces, and what has left the area."""

    vars: dict[str, dict[str, Any]] = field(default_factory=dict)
    places: dict[str, dict[str, str | None]] = field(default_factory=dict)
    outside: list[str] = field(default_factory=list)
    workpieces: dict[str, WorkpieceState] = field(default_factory=dict)

    def copy(self) -> PlantState:
        """A structural copy: cheap enough for the planners' searches (values are scalars)."""
        return PlantState(
            vars={m: dict(v) for m, v in self.vars.items()},
            places={m: dict(p) for m, p in self.places.items()},
            outside=list(self.outside),
            workpieces={
                k: WorkpieceState(w.id, w.material, w.shape, list(w.features), list(w.checks),
                                  w.returned, w.rejected)
                for k, w in self.workpieces.items()
            },
        )

    def holder(self, ref: PlaceRef) -> str | None:
        """What the place holds; a module this state did not observe (the MES reads only
        the modules a step touches) is an error, never a free place."""
        if ref.module is None or ref.module == OUTSIDE:
            return None
        places = self.places.get(ref.module)
        if places is None:
            raise PreconditionError(f"the state holds no observation of {ref.module}")
        return places[ref.place]

    def location(self, wp_id: str) -> PlaceRef | None:
        """Where the workpiece is, or ``None`` if it is nowhere (which would be a bug)."""
        for module, places in self.places.items():
            for place, holder in places.items():
                if holder == wp_id:
                    return PlaceRef(module, place)
        if wp_id in self.outside:
            return PlaceRef(None, OUTSIDE)
        return None

    def check_invariant(self) -> None:
        """Every workpiece is in exactly one place; every occupant is a known workpiece."""
        seen: dict[str, str] = {}
        for module, places in self.places.items():
            for place, holder in places.items():
                if holder is None:
                    continue
                where = f"{module}/{place}"
                if holder not in self.workpieces:
                    raise InvariantError(f"{where} holds unknown workpiece {holder!r}")
                if holder in seen:
                    raise InvariantError(f"workpiece {holder!r} is in {seen[holder]} and {where}")
                seen[holder] = where
        for wp_id in self.outside:
            if wp_id in seen:
                raise InvariantError(f"workpiece {wp_id!r} is in {seen[wp_id]} and outside")
            seen[wp_id] = OUTSIDE
        lost = sorted(set(self.workpieces) - set(seen))
        if lost:
            raise InvariantError(f"workpiece(s) {', '.join(lost)} are in no place")

    def to_dict(self) -> dict[str, Any]:
        return {
            "vars": copy.deepcopy(self.vars),
            "places": copy.deepcopy(self.places),
            "outside": list(self.outside),
            "workpieces": {k: w.to_dict() for k, w in self.workpieces.items()},
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlantState:
        return cls(
            vars={m: dict(v) for m, v in data.get("vars", {}).items()},
            places={m: dict(p) for m, p in data.get("places", {}).items()},
            outside=list(data.get("outside", [])),
            workpieces={k: WorkpieceState.from_dict(w)
                        for k, w in data.get("workpieces", {}).items()},
        )
