"""AAS content as prompt text: template filling and concatenation (paper §III.B.2, Tables 2, 3).

Everything a prompt says about the plant is rendered here from a
:class:`~flexprod.twin.view.TwinPlant` (the plant as rebuilt from the AAS) and, for the live
parts, a :class:`~flexprod.model.state.PlantState`. The wording lives in ``templates/*.txt``
(``string.Template`` placeholders); nothing is written per plant. A new module in the twin
appears in the prompts with no code change.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from string import Template
from typing import Any

from flexprod.model.description import (
    ComponentSpec,
    FunctionalitySpec,
    ModuleSpec,
    ParameterSpec,
    PlantDescription,
    SkillSpec,
)
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant

__all__ = [
    "TEMPLATE_DIR",
    "article",
    "fill",
    "manager_context",
    "module_line",
    "operator_context",
    "skill_request_text",
    "status_text",
    "template",
]

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"


@lru_cache(maxsize=64)
def template(name: str) -> str:
    """The text of ``templates/<name>.txt`` (without its trailing newline)."""
    return (TEMPLATE_DIR / f"{name}.txt").read_text(encoding="utf-8").rstrip("\n")


def fill(template_name: str, /, **values: Any) -> str:
    """Fill a template; a missing placeholder is a bug, so it raises ``KeyError``."""
    return Template(template(template_name)).substitute({k: str(v) for k, v in values.items()})


def article(noun: str) -> str:
    """'A' or 'An' for a noun phrase (by its first letter)."""
    return "An" if noun[:1].lower() in "aeiou" else "A"


def _sentence(text: str) -> str:
    text = text.strip()
    return text if not text or text.endswith((".", "!", "?")) else text + "."


def _skill_list(mod: ModuleSpec) -> str:
    return ", ".join(f"({s.id}) {s.name}" for s in mod.skills)


def module_line(mod: ModuleSpec, n: int) -> str:
    """One numbered module of the manager's context, as in the paper's Table 2."""
    return fill("manager_module", n=n, article=article(mod.name), name=mod.name, id=mod.id,
                description=_sentence(mod.description), skills=_skill_list(mod))


def _limits(plant: PlantDescription) -> str:
    lines = []
    for mod in plant.modules:
        for skill in mod.skills:
            if skill.material_limit is None:
                continue
            allowed = mod.material_limits.get(skill.material_limit, [])
            lines.append(f"- ({skill.id}) {skill.name} on the {mod.name}: only for "
                         f"{', '.join(allowed) or 'no material'}")
    return "\n".join(lines) or "- none"


def _stock_text(plant: PlantDescription, state: PlantState | None) -> str:
    if state is None:
        return ""
    lines = []
    for mod in plant.modules:
        for place in mod.places:
            holder = state.places.get(mod.id, {}).get(place.name)
            if holder is None or holder not in state.workpieces:
                continue
            wp = state.workpieces[holder]
            extra = []
            if wp.returned:
                extra.append("a returned product")
            if wp.features:
                extra.append("features: " + ", ".join(sorted(wp.features)))
            if wp.checks:
                extra.append("checks: " + ", ".join(sorted(wp.checks)))
            more = f" ({'; '.join(extra)})" if extra else ""
            lines.append(f"- {wp.id}: {wp.material} {wp.shape} at the {mod.name}, "
                         f"{place.name}{more}")
    if not lines:
        return "There are no workpieces in the production system now."
    return "The workpieces in the production system now:\n" + "\n".join(lines)


def manager_context(twin: TwinPlant, state: PlantState | None = None) -> str:
    """The manager's context: process rules (their texts), modules with skills and ids,
    materials and material limits, and (with a state) the workpieces in stock."""
    plant = twin.description
    n = 5  # the template's general statements are (1)..(4)
    rules = []
    for rule in plant.rules:
        rules.append(f"({n}) {_sentence(' '.join(rule.text.split()))}")
        n += 1
    modules = []
    for mod in plant.modules:
        modules.append(module_line(mod, n))
        n += 1
    materials = ", ".join(
        m.name + (f" (also called {', '.join(s for s in m.synonyms if s != m.name)})"
                  if [s for s in m.synonyms if s != m.name] else "")
        for m in plant.materials)
    return fill("manager_context", rules="\n".join(rules) or "(none)",
                modules="\n".join(modules), materials=materials, limits=_limits(plant),
                stock=_stock_text(plant, state)).rstrip()


def _param_text(par: ParameterSpec, plant: PlantDescription) -> str:
    bits: list[str] = [par.type if par.type != "module" else "a module id"]
    if par.enum:
        bits.append("one of " + ", ".join(par.enum))
    if par.minimum is not None or par.maximum is not None:
        bits.append(f"from {par.minimum} to {par.maximum}" + (f" {par.unit}" if par.unit else ""))
    if par.default is not None:
        bits.append(f"default {par.default}")
    if not par.required or par.default is not None:
        bits.append("optional")
    desc = f": {par.description}" if par.description else ""
    return f"{par.name} ({'; '.join(bits)}){desc}"


def _functionality_line(twin: TwinPlant, mod: ModuleSpec, func: FunctionalitySpec,
                        n: int) -> str:
    plant = twin.description
    params = ""
    if func.parameters:
        params = " Parameters: " + "; ".join(_param_text(p, plant) for p in func.parameters) + "."
    pre = ""
    if func.preconditions:
        pre = " Preconditions: " + "; ".join(c.text or c.expr for c in func.preconditions) + "."
    eff_texts = [c.text for c in func.effects if c.text]
    eff = (" Effects: " + "; ".join(eff_texts) + ".") if eff_texts else ""
    url = twin.url(mod.id, func.name) or "(no URL in the digital twin)"
    return fill("operator_functionality", n=n, name=func.name,
                description=func.description.rstrip("."), url=url, parameters=params,
                preconditions=pre, effects=eff)


def _component_text(twin: TwinPlant, mod: ModuleSpec, comp: ComponentSpec, start: int) -> str:
    lines = [_functionality_line(twin, mod, f, start + i)
             for i, f in enumerate(comp.functionalities)]
    return fill("operator_component", name=comp.name, kind=comp.kind, id=comp.id,
                description=_sentence(comp.description), module_name=mod.name,
                functionalities="\n".join(lines))


def status_text(twin: TwinPlant, module_id: str, state: PlantState | None) -> str:
    """A module's live status in words: its variables and what its places hold."""
    mod = twin.description.module(module_id)
    if mod is None or state is None:
        return "unknown"
    values = state.vars.get(module_id, {})
    parts = [f"{k} = {json.dumps(v)}" for k, v in values.items()]
    held = []
    for place in mod.places:
        holder = state.places.get(module_id, {}).get(place.name)
        if holder is not None:
            held.append(f"{place.name} holds {holder}")
    if mod.places and not held:
        held.append(f"{mod.working_place} is empty")
    return "; ".join(parts + held) if parts or held else "idle"


def _others_text(twin: TwinPlant, module_id: str, state: PlantState | None) -> str:
    """What the other modules' working places hold (a robot needs to know)."""
    if state is None:
        return ""
    plant = twin.description
    bits = []
    for mod in plant.modules:
        if mod.id == module_id:
            continue
        holder = state.places.get(mod.id, {}).get(mod.working_place)
        bits.append(f"{mod.name} ({mod.id}): {holder or 'empty'}")
    return "The working places of the other modules hold: " + "; ".join(bits) + "."


def operator_context(twin: TwinPlant, module_id: str, state: PlantState | None = None) -> str:
    """An operator's context: the module, its skills, its components and their functionalities
    with the URLs the twin holds, parameters and preconditions, and the live status."""
    plant = twin.description
    mod = plant.module(module_id)
    if mod is None:
        raise KeyError(module_id)
    modules = ", ".join(f"{m.name} ({m.id})" for m in plant.modules if m.id != module_id)
    skills = "; ".join(f"({s.id}) {s.name}: {s.description}" for s in mod.skills) or "none"
    comps = []
    n = 1
    for comp in mod.components:
        if not comp.functionalities:
            continue
        comps.append(_component_text(twin, mod, comp, n))
        n += len(comp.functionalities)
    return fill("operator_context", modules=modules, module_name=mod.name, module_id=mod.id,
                module_description=_sentence(mod.description), skills=skills,
                components="\n".join(comps), status=status_text(twin, module_id, state),
                others=_others_text(twin, module_id, state)).rstrip()


def skill_request_text(plant: PlantDescription, skill: SkillSpec,
                       params: dict[str, Any]) -> str:
    """A skill request in words: "(T1) Transport a workpiece from the storage module to ..."."""
    text = f"({skill.id}) {skill.name[:1].upper()}{skill.name[1:]}"
    extras = []
    for par in skill.parameters:
        value = params.get(par.name)
        if value is None:
            continue
        target = plant.module(str(value)) if par.type == "module" else None
        if target is not None:
            text += f" {par.name} the {target.name}"
        else:
            extras.append(f"{par.name}: {value}")
    if not any(p.type == "module" and params.get(p.name) is not None for p in skill.parameters):
        text += f": {skill.description}"
    own = {p.name for p in skill.parameters}
    # what the order asks of the calls ("color: red", "slot: B8")
    extras.extend(f"{k}: {v}" for k, v in params.items() if k not in own and v is not None)
    if extras:
        text += f" ({', '.join(extras)})"
    return text + "."
