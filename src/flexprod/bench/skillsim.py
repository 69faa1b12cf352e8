"""Run a skill plan on paper: what the plant would see if the plan ran as written.

The verifier's repair rounds hide how good an agent's *first* answer was. To measure it (the
"before repair" rates of the report), the first-round plan is simulated at skill level from the
description alone: each skill's kind says how it moves the workpiece (retrieve, store,
transport, ship) or what it adds (check, process), its material limit and skill preconditions
must hold, and the workpiece must be where the skill works. The result is an event log in the
plant's record format, so the same :func:`~flexprod.bench.judge.judge` decides on it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from flexprod.model.description import ModuleSpec, PlantDescription, SkillSpec
from flexprod.model.expressions import PlaceRef
from flexprod.model.semantics import skill_applicable
from flexprod.model.skills import MOVER_KINDS, destinations, material_limit_reason
from flexprod.model.state import OUTSIDE, PlantState

__all__ = ["SkillRun", "simulate_plan"]


@dataclass
class SkillRun:
    """The simulated outcome: the final state, pseudo events, and the first step that failed."""

    state: PlantState
    events: list[dict[str, Any]]
    product: str | None
    steps: int
    error: str | None = None
    executed: list[str] = field(default_factory=list)


def _func_for(mod: ModuleSpec, skill: SkillSpec, moving: bool) -> str:
    """A functionality of the skill to name in the pseudo event (the one doing the work)."""
    if moving or not (skill.adds_features or skill.adds_checks):
        last = skill.kind in ("store", "retrieve")
        return skill.realised_by[-1] if last else skill.realised_by[0]
    wanted = [f"add_feature('{x}')" for x in skill.adds_features] + \
             [f"add_check('{x}')" for x in skill.adds_checks]
    for name in skill.realised_by:
        func = mod.functionality(name)
        if func and any(c.expr.replace('"', "'") in wanted for c in func.effects):
            return name
    return skill.realised_by[0]


def _where(state: PlantState, wp: str) -> tuple[str | None, str]:
    ref = state.location(wp)
    if ref is None:
        return None, ""
    return ref.module, ref.place


def simulate_plan(plant: PlantDescription, state: PlantState, steps: list[dict[str, Any]],
                  workpiece: str | None = None) -> SkillRun:
    """Apply ``steps`` (``{"skill", "module", "params"}``) to a copy of ``state``."""
    st = state.copy()
    events: list[dict[str, Any]] = []
    product = workpiece
    done: list[str] = []

    def event(mod: ModuleSpec, func: str, *, src: str | None = None, dst: str | None = None,
              feats: list[str] | None = None, checks: list[str] | None = None,
              params: dict[str, Any] | None = None) -> None:
        events.append({
            "seq": len(events) + 1, "time_s": float(len(events)), "module": mod.id,
            "component": None, "kind": "call", "functionality": func,
            "params": dict(params or {}),
            "workpiece": product, "message": "",
            "data": {"added_features": feats or [], "added_checks": checks or [],
                     "moved_from": src, "moved_to": dst, "duration_s": 0.0}})

    def move(dst_mod: str | None, dst_place: str) -> tuple[str, str]:
        assert product is not None
        m, p = _where(st, product)
        if m is not None:
            st.places[m][p] = None
        if dst_mod is None:
            st.outside.append(product)
            return f"{m}/{p}", OUTSIDE
        st.places[dst_mod][dst_place] = product
        return f"{m}/{p}", f"{dst_mod}/{dst_place}"

    def fail(i: int, msg: str) -> SkillRun:
        return SkillRun(st, events, product, len(done), f"step {i + 1}: {msg}", done)

    for i, raw in enumerate(steps):
        skill_id, mod_id = str(raw.get("skill")), str(raw.get("module"))
        params = dict(raw.get("params") or {})
        mod = plant.module(mod_id)
        skill = mod.skill(skill_id) if mod else None
        if mod is None or skill is None:
            return fail(i, f"no skill {skill_id} on module {mod_id}")
        if skill.kind == "retrieve":
            wanted = params.get("workpiece") or product
            if wanted is None:
                held = [w for p, w in st.places[mod.id].items()
                        if w and p != mod.working_place]
                wanted = held[0] if held else None
            if wanted is None or _where(st, str(wanted))[0] != mod.id:
                return fail(i, f"{skill_id}: workpiece {wanted} is not in {mod.id}")
            if product is not None and wanted != product:
                return fail(i, f"{skill_id}: the plan switches to another workpiece {wanted}")
            if st.places[mod.id][mod.working_place] is not None:
                return fail(i, f"{skill_id}: the working place of {mod.id} is occupied")
            product = str(wanted)
            src, dst = move(mod.id, mod.working_place)
            event(mod, _func_for(mod, skill, True), src=src, dst=dst)
        else:
            if product is None:
                return fail(i, f"{skill_id}: no workpiece has been retrieved")
            here, place = _where(st, product)
            if skill.kind in MOVER_KINDS:
                frm = str(params.get("from") or here)
                if here != frm or place != (plant.module(frm).working_place  # type: ignore[union-attr]
                                            if plant.module(frm) else None):
                    return fail(i, f"{skill_id}: the workpiece is at {here}/{place}, "
                                   f"not at {frm}")
                robot_place = mod.working_place
                src, dst = move(mod.id, robot_place)
                event(mod, "load" if mod.functionality("load") else skill.realised_by[0],
                      src=src, dst=dst)
                if skill.kind == "ship":
                    src, dst = move(None, OUTSIDE)
                    event(mod, skill.realised_by[-1], src=src, dst=dst)
                else:
                    to = plant.module(str(params.get("to")))
                    if to is None:
                        return fail(i, f"{skill_id}: unknown target {params.get('to')}")
                    if st.places[to.id][to.working_place] is not None:
                        return fail(i, f"{skill_id}: the working place of {to.id} is occupied")
                    src, dst = move(to.id, to.working_place)
                    event(mod, skill.realised_by[-1], src=src, dst=dst)
            else:
                if here != mod.id or place != mod.working_place:
                    return fail(i, f"{skill_id}: the workpiece is at {here}/{place}, "
                                   f"not at {mod.id}")
                wp = st.workpieces[product]
                limit = material_limit_reason(mod, skill, wp.material)
                if limit is not None:
                    return fail(i, f"{skill_id}: {limit}")
                failed = skill_applicable(skill, wp, params)
                if failed:
                    return fail(i, f"{skill_id}: {'; '.join(failed)}")
                if skill.kind == "store":
                    where = destinations(plant, mod, skill, params) or frozenset()
                    free = [p.name for p in mod.places[1:] if PlaceRef(mod.id, p.name) in where
                            and st.places[mod.id][p.name] is None]
                    if not free:
                        return fail(i, f"{skill_id}: {mod.id} has no free place")
                    src, dst = move(mod.id, free[0])
                    event(mod, _func_for(mod, skill, True), src=src, dst=dst)
                else:
                    feats = [f for f in skill.adds_features if f not in wp.features]
                    checks = [c for c in skill.adds_checks if c not in wp.checks]
                    wp.features.extend(feats)
                    wp.checks.extend(checks)
                    event(mod, _func_for(mod, skill, False), feats=feats, checks=checks,
                          params=params)
        done.append(skill_id)
    return SkillRun(st, events, product, len(done), None, done)
