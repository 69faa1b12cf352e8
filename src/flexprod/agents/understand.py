"""Understanding: a task in words → an :class:`~flexprod.model.order.Order`, or a refusal.

Every way into the plant ends in the same order: JSON checked by
:func:`understand_order`, text read by an :class:`OrderReader`. The built-in reader
(:class:`KeywordReader`) reads with the twin's words (:mod:`flexprod.agents.task`) and then
decides what the words leave open, from the twin too: which of several skills a word means
("a logo": painted or engraved) by the shortest plan the material allows; which parameter a
value or a number belongs to ("red" is a value of ``select_color.color``; "8 mm" next to
"hole" is the first length parameter of drilling, ``diameter_mm``, unless a word names
another: "5 mm deep" is ``depth_mm``); units are converted to the parameter's unit.

What it cannot place it refuses, naming the detail: a material word the twin has no synonym
for, a colour the twin does not have, a bare number, a stock id or a slot the plant does not
have, a task in a language it does not read. When several things are wrong it names the
most fundamental: the language, an unknown stock id, a material the plant does not have, a
shape, a colour, then the details. :func:`understand` gives every reader the task as plain
text (terminal escape sequences removed whole). An LLM reader (the LLM issue) plugs in
behind the same :class:`OrderReader` protocol.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Protocol

from pydantic import ValidationError

from flexprod.agents.planner import best_target, stock
from flexprod.agents.shared_out import spelled_out
from flexprod.agents.task import Measure, TaskRequest, read_products
from flexprod.agents.wording import (
    GENERIC_COLOURS,
    IDENTIFIER,
    MODIFIER_WORDS,
    NUMBER_WORDS,
    SHADE_WORDS,
    SOLID_SHAPES,
    STOPWORDS,
    UNITS,
    URL_PATTERN,
    foreign_language,
    is_numeral,
    phrase,
    phrase_spans,
    stem,
    tokenize,
    unit_of,
)
from flexprod.errors import OrderError
from flexprod.model.description import ModuleSpec, ParameterSpec, PlantDescription, SkillSpec
from flexprod.model.order import (
    Order,
    ProductOrder,
    check_order,
    products_problem,
    quantity_problem,
)
from flexprod.model.skills import feature_parameters, order_parameters, storage_modules
from flexprod.model.state import OUTSIDE, PlantState, WorkpieceState
from flexprod.text_safety import plain_text
from flexprod.twin.view import TwinPlant

__all__ = ["KeywordReader", "OrderReader", "Understanding", "understand", "understand_order"]

#: a word shaped like an identifier (see :data:`~flexprod.agents.wording.IDENTIFIER`): it
#: must be one of the plant's, else it is refused, never read as words or a number
_ID_SHAPE = re.compile(r"(?<![A-Za-z0-9_-])" + IDENTIFIER + r"(?![A-Za-z0-9_-])", re.IGNORECASE)
#: words that name a dimension of a parameter ("5 mm deep" is a depth)
_DIMENSION_WORDS = {"deep": "depth", "wide": "width", "thick": "thick", "long": "length",
                    "high": "height", "tall": "height", "across": "diameter", "fast": "speed",
                    "strong": "power", "dry": "dry", "drying": "dry"}
#: the same by the stems a measure's neighbours are given in ("wide" is ``wid``), each with
#: the stems of the parameter names it may mean (a hole's width is its diameter)
_DIMENSION_STEMS: dict[str, set[str]] = {
    stem(word): {stem(name)} | ({stem("diameter")} if name == "width" else set())
    for word, name in _DIMENSION_WORDS.items()}


@dataclass
class Understanding:
    """The order read from a task, or why there is none (``kind`` as in the order model)."""

    task: str
    order: Order | None = None
    reason: str | None = None
    kind: str | None = None
    reader: str = "built-in reader"
    notes: list[str] = field(default_factory=list)

    @property
    def understood(self) -> bool:
        return self.order is not None


class OrderReader(Protocol):
    """Reads a task text into an order (built in: :class:`KeywordReader`; an LLM: later)."""

    name: str

    def read(self, text: str, twin: TwinPlant, state: PlantState) -> Understanding: ...


def understand(text: str, twin: TwinPlant, state: PlantState,
               reader: OrderReader | None = None) -> Understanding:
    """The order a task means, read by ``reader`` (default: the built-in reader).

    Every reader reads the task as plain text (:func:`~flexprod.text_safety.plain_text`):
    a terminal's escape sequences are no words of the customer, and left half in place
    ("\\x1b[31m" without its ESC) they read as "31 m"."""
    plain = plain_text(text)
    got = (reader or KeywordReader()).read(plain, twin, state)
    if plain != text:
        got.notes.insert(0, "removed control characters (such as terminal escape codes) "
                         "from the task")
    return got


def understand_order(order: Order, twin: TwinPlant, task: str | None = None) -> Understanding:
    """An order given as data, checked against the twin (the same checks as a read one)."""
    text = task or order.task or "(an order given as JSON)"
    try:
        checked = check_order(order, twin.description)
    except OrderError as exc:
        return Understanding(text, reason=str(exc), kind=exc.kind, reader="json")
    return Understanding(text, order=checked.model_copy(update={"task": order.task or task}),
                         reader="json")


class KeywordReader:
    """The built-in reader: English, the twin's words, no model (see the module doc)."""

    name = "built-in reader"

    def read(self, text: str, twin: TwinPlant, state: PlantState) -> Understanding:
        """The order ``text`` asks for, or a refusal naming the most fundamental problem:
        the language, an unknown stock id, a material the plant does not have, a shape it
        does not have, a colour, then the details of each product (see :func:`_product`)."""
        plant = twin.description
        lang = foreign_language(text)
        if lang is not None:
            return self._refuse(text, f"the task seems to be in {lang}: the built-in planner "
                                "reads English; an LLM backend (--agent openai:MODEL) reads "
                                "other languages", "language")
        masked, ids, unknown = _mask_ids(text, state, plant)
        if unknown:
            held = ", ".join(sorted(w.id for w, _ in stock(plant, state))) or "none"
            return self._refuse(text, f"{unknown}: no such workpiece (nor module) in the "
                                f"plant (in stock: {held})", "stock")
        masked, texts = _mask_texts(masked, plant)
        masked = _EVERY_OF_THEM.sub(r"\1", masked)  # "ship both of them": "ship both"
        spelled = spelled_out(masked, plant)  # "two sheets, one red and one blue"
        masked = spelled or masked
        requests = read_products(masked, plant, ids)
        notes = [n for req in requests for n in req.notes]
        if spelled is not None:
            notes.insert(0, "read a count shared out over its parts as one product each")
        try:  # what a product is made of comes before how it looks and what is done to it
            for req in requests:
                _material(req, plant, state)
        except OrderError as exc:
            return self._refuse(text, str(exc), exc.kind, notes)
        shape = next((t for t in tokenize(text) if t in SOLID_SHAPES
                      and stem(t) not in {stem(s) for s in plant.shapes}), None)
        if shape is not None:
            return self._refuse(text, f"{shape}: this plant makes {', '.join(plant.shapes)}",
                                "material", notes)
        colour = _unknown_colour(text, plant) or _unoffered_value(masked, plant)
        if colour is not None:
            return self._refuse(text, colour, "parameter", notes)
        unread = _unread_detail(masked, plant)  # stock ids and quoted texts taken out
        if unread is not None:
            return self._refuse(text, unread, "parameter", notes)
        rule = next((r for req in requests if (r := _rule_left_out(req, plant))), None)
        if rule is not None:
            return self._refuse(text, rule, "rules", notes)
        too_many = products_problem(len(requests))  # one order, not a catalogue
        if too_many is not None:
            return self._refuse(text, too_many, "parameter", notes)
        try:
            products = [_product(req, plant, state) for req in requests]
            products = _place_texts(products, texts, plant)
            order = check_order(Order(products=products, task=text), plant)
        except OrderError as exc:
            return self._refuse(text, str(exc), exc.kind, notes)
        except ValidationError as exc:  # a reading the order model rejects: say why, in words
            return self._refuse(text, _validation_text(exc), "parameter", notes)
        return Understanding(text, order=order, reader=self.name, notes=notes)

    def _refuse(self, text: str, reason: str, kind: str,
                notes: list[str] | None = None) -> Understanding:
        return Understanding(text, reason=reason, kind=kind, reader=self.name,
                             notes=notes or [])


def _validation_text(exc: ValidationError) -> str:
    """A validation error of the order model as a refusal reason (no links, no types)."""
    return "; ".join(f"{'.'.join(map(str, e['loc'])) or 'order'}: {e['msg']}"
                     for e in exc.errors()[:3])


def _mask_ids(text: str, state: PlantState, plant: PlantDescription
              ) -> tuple[str, dict[str, str], str | None]:
    """Stock ids in the text replaced by placeholder words; the first unknown id-like word
    (URLs are removed first: a task never brings a URL into a plan)."""
    ids: dict[str, str] = {}
    out = URL_PATTERN.sub(" ", text)
    for n, wp in enumerate(sorted(state.workpieces, key=len, reverse=True)):
        pattern = re.compile(r"(?<![A-Za-z0-9_-])" + re.escape(wp) + r"(?![A-Za-z0-9_-])",
                             re.IGNORECASE)
        if pattern.search(out):
            word = f"wpref{n}"
            ids[word] = wp
            out = pattern.sub(f" {word} ", out)
    names = {m.id.lower() for m in plant.modules} | {
        c.id.lower() for m in plant.modules for c in m.components} | {
        s.id.lower() for m in plant.modules for s in m.skills} | plant.material_words | {
        str(v).lower() for m in plant.modules for s in m.skills  # "FR-4", "RAL-9010"
        for p in order_parameters(m, s) for v in p.enum or []}
    unknown = next((m.group(0) for m in _ID_SHAPE.finditer(out)
                    if m.group(0).lower() not in names), None)
    return out, ids, unknown


_QUOTED = re.compile(r"[\"“„'‘]([A-Za-z][^\"”“'’]{0,60})[\"”’']")
_NAMED_TEXT = re.compile(r"\b(?:text|word|words|name|lettering|letters|inscription|label)"
                         r"\s+([A-Z][A-Za-z0-9-]*)")
_NAMED_PATTERN = re.compile(r"\b([a-z]{3,20})\s+pattern\b")


def _plant_words(plant: PlantDescription) -> set[str]:
    """Words (and their stems) that mean something to the plant: never a pattern's name
    ("an engraved star pattern": star is the name, engraved the skill)."""
    words = {w for m in plant.modules for s in m.skills
             for text in [*s.keywords, s.name, *s.adds_features, *s.adds_checks]
             for w in re.findall(r"[a-z]+", text.lower().replace("_", " "))}
    words |= {str(v).lower() for m in plant.modules for s in m.skills
              for p in order_parameters(m, s) for v in p.enum or []}
    return words | {stem(w) for w in words} | GENERIC_COLOURS | SHADE_WORDS


def _mask_texts(text: str, plant: PlantDescription) -> tuple[str, list[str]]:
    """Texts to print or engrave: quoted ("ACME"), named ("the text ACME") or a pattern's
    name ("a star pattern", "an engraved star pattern"); taken out of the text so their
    words are not read as wishes."""
    found: list[str] = []
    known = _plant_words(plant)

    def keep(m: re.Match[str]) -> str:
        found.append(m.group(1).strip())
        return " " + m.group(0).replace(m.group(1), "") + " "

    out = _QUOTED.sub(keep, text)
    out = _NAMED_TEXT.sub(keep, out)
    for m in _NAMED_PATTERN.finditer(out):
        word = m.group(1)
        if word not in STOPWORDS and word not in MODIFIER_WORDS and word not in known \
                and stem(word) not in known:
            found.append(word)
            out = out.replace(m.group(0), m.group(0).replace(word, " "), 1)
    return out, found


def _place_texts(products: list[ProductOrder], texts: list[str],
                 plant: PlantDescription) -> list[ProductOrder]:
    """Each text goes to the first product with a feature that takes a free text (a
    pattern's name); a text nothing takes is refused."""
    out = list(products)
    for value in texts:
        for n, product in enumerate(out):
            slot = next(((f, name) for f in product.features
                         for name, (_, par) in feature_parameters(plant, f).items()
                         if par.type == "str" and not par.enum), None)
            if slot is not None:
                feats = {k: dict(v) for k, v in product.features.items()}
                feats[slot[0]][slot[1]] = value
                out[n] = product.model_copy(update={"features": feats})
                break
        else:
            raise OrderError(f"{value!r}: nothing the task asks for takes a text (a pattern "
                             "is printed or engraved)", kind="parameter")
    return out


def _unknown_colour(text: str, plant: PlantDescription) -> str | None:
    """A common colour word the twin's colour parameters do not offer ("purple")."""
    colour_params = [(m, p) for m in plant.modules for s in m.skills
                     for p in order_parameters(m, s)
                     if p.enum and len(set(p.enum) & GENERIC_COLOURS) >= 2]
    if not colour_params:
        return None
    offered = {v for _, p in colour_params for v in p.enum or []}
    tokens = tokenize(text)
    mod, par = colour_params[0]
    for i, tok in enumerate(tokens):
        colour = tok in GENERIC_COLOURS or tok in offered
        if colour and i > 0 and tokens[i - 1] in SHADE_WORDS:  # "dark red": not red
            return (f"{tokens[i - 1]} {tok}: the {mod.name} has the colours "
                    f"{', '.join(par.enum or [])}, no shades of them")
        if tok in GENERIC_COLOURS and tok not in offered:
            return (f"{tok}: the {mod.name} has the colours "
                    f"{', '.join(par.enum or [])}")
    return None


#: words that make a value another one ("extra fine" is not fine)
_VALUE_MODIFIERS = {stem(w) for w in [*SHADE_WORDS, "extra", "ultra", "very", "super",
                                       "slightly", "semi", "half"]}


def _unoffered_value(text: str, plant: PlantDescription) -> str | None:
    """A named value the plant does not offer that would be read as one it does: a value
    with a modifier ("extra fine" grit where it has fine), a word of a value of more words
    alone ("walnut" where it has walnut_stain: the default colour was used). Not a word the
    twin knows otherwise ("stain" as a skill's keyword), nor where the task names one of
    the parameter's values ("coat it with teal stain")."""
    tokens = tokenize(text)
    stems = [stem(t) for t in tokens]
    known = _plant_words(plant)
    for mod, par in _named_value_parameters(plant):
        values = {phrase(str(v)): str(v) for v in par.enum or []}
        named = [k for k in values if phrase_spans(stems, k)]
        taken = {i for k in named if len(k) > 1 for a, b in phrase_spans(stems, k)
                 for i in range(a, b)}
        offered = f"the {mod.name} takes {', '.join(values.values())} for {par.name}"
        parts = {w: v for k, v in values.items() if len(k) > 1 for w in k
                 if (w,) not in values and w not in known}
        for i, st in enumerate(stems):
            if i in taken:
                continue
            if (st,) in values and i > 0 and stems[i - 1] in _VALUE_MODIFIERS:
                return f"{tokens[i - 1]} {tokens[i]}: {offered}"
            if st in parts and not named:
                return f"{tokens[i]}: {offered}; say {parts[st]!r} if that is the one"
            if _names_parameter(par, st) and i > 0 and not named \
                    and _unknown_word(tokens[i - 1], known):
                return f"{tokens[i - 1]} {tokens[i]}: {offered}"  # "fine grit" (P120, P180…)
    return None


def _names_parameter(par: ParameterSpec, word_stem: str) -> bool:
    return word_stem in {stem(w) for w in par.name.split("_") if len(w) > 2}


def _unknown_word(word: str, known: set[str]) -> bool:
    """A plain word that means nothing to the plant or to the reader ("fine" before "grit"
    where the grits are P120, P180: it was dropped and P120 used)."""
    return word.isalpha() and len(word) > 2 and word not in STOPWORDS \
        and stem(word) not in known and word not in known


def _named_value_parameters(plant: PlantDescription) -> list[tuple[ModuleSpec, ParameterSpec]]:
    return [(m, p) for m in plant.modules for s in m.skills if s.kind == "process"
            for p in order_parameters(m, s) if p.enum and all(isinstance(v, str) for v in p.enum)]


#: "both of them", "all of them", "each of them": every product, as "both" alone says
_EVERY_OF_THEM = re.compile(r"\b(both|all|each) of (?:them|these|those)\b", re.IGNORECASE)

#: a metric thread size ("M8", "M6x1"): a thread, which is more than a hole of that size
_THREAD_SIZE = re.compile(r"\bm\d{1,2}(?:x\d+(?:\.\d+)?)?\b")


def _unread_detail(text: str, plant: PlantDescription) -> str | None:
    """A detail the reader would otherwise drop or misread: a hole's radius where the plant
    takes diameters, a thread size, a choice of quantities ("one or two")."""
    tokens = tokenize(text)
    names = {p.name for m in plant.modules for s in m.skills for p in order_parameters(m, s)}
    if {"radius", "radii"} & set(tokens) and not any("radius" in n for n in names):
        diameters = sorted(n for n in names if "diameter" in n)
        if diameters:
            return f"radius: this plant takes diameters ({', '.join(diameters)}); give the diameter"
    ids = {s.id.lower() for m in plant.modules for s in m.skills} | {
        m.id.lower() for m in plant.modules}  # "skill M1" is the plant's milling
    thread = next((t.group(0) for t in _THREAD_SIZE.finditer(text.lower())
                   if t.group(0) not in ids), None)
    if thread and not any("thread" in k for m in plant.modules for s in m.skills
                          for k in s.keywords):
        return (f"{thread.upper()}: a thread size, and this plant cuts no threads "
                "(give a hole's diameter for a plain hole)")
    for i in range(len(tokens) - 2):
        a, b = tokens[i], tokens[i + 2]
        if tokens[i + 1] == "or" and all(w in NUMBER_WORDS or is_numeral(w) for w in (a, b)):
            return f"{a} or {b}: say exactly how many (or which size)"
    grade = _material_grade(tokens, plant)
    if grade is not None:
        return (f"{grade}: a material grade; this plant knows its materials by name only "
                f"({', '.join(plant.material_names)}): order without the grade")
    reference = _product_reference(tokens)
    if reference is not None:
        return (f"{reference!r}: the built-in reader does not tell products apart by "
                "reference; describe each product in full (\"three drilled steel sheets and "
                "two painted steel sheets\"), or use an LLM backend")
    return None


def _material_grade(tokens: list[str], plant: PlantDescription) -> str | None:
    """A number right after a material word ("stainless steel 316", "aluminium alloy 6061"),
    which would be read as a quantity or a number without a unit."""
    shapes = {stem(s) for s in plant.shapes}
    words = {w for m in plant.materials for name in [m.name, *m.synonyms]
             for w in tokenize(name) if stem(w) not in shapes} | {"alloy", "grade"}
    for i in range(len(tokens) - 1):
        nxt = tokens[i + 2] if i + 2 < len(tokens) else ""
        if tokens[i] in words and is_numeral(tokens[i + 1]) and nxt not in UNITS:
            return f"{tokens[i]} {tokens[i + 1]}"
    return None


def _product_reference(tokens: list[str]) -> str | None:
    """Words that count or pick products by reference to others ("two painted ones",
    "2 of each", "one of them", "another one"), which the built-in reader would misread."""
    def number(j: int) -> bool:
        return 0 <= j < len(tokens) and (tokens[j] in NUMBER_WORDS or is_numeral(tokens[j]))

    for i, tok in enumerate(tokens):
        nxt = tokens[i + 1] if i + 1 < len(tokens) else ""
        if tok == "ones" and (number(i - 1) or number(i - 2)):
            return " ".join(tokens[max(i - 2, 0):i + 1])
        if tok == "of" and nxt in ("them", "each") and number(i - 1) \
                and tokens[i - 1] not in ("both", "all", "each"):  # every product: no pick
            return f"{tokens[i - 1]} of {nxt}"
        if tok in ("another", "other") and nxt == "one":
            return f"{tok} one"
    return None


def _rule_left_out(req: TaskRequest, plant: PlantDescription) -> str | None:
    """A check the task asks to leave out that a process rule of the plant requires."""
    for skill_id, words in req.checks_ruled_out:
        skill = next((s for m in plant.modules for s in m.skills if s.id == skill_id), None)
        checks = set(skill.adds_checks) if skill else set()
        for rule in plant.rules:
            if rule.params.get("check") in checks:
                return (f"the task leaves out {words!r}, which the plant's rule {rule.id} "
                        f"requires: {rule.text}")
    return None


def _virtual(plant: PlantDescription, req: TaskRequest, state: PlantState,
             material: str) -> tuple[WorkpieceState, ModuleSpec] | None:
    """A workpiece to decide the reading on: the named one, a returned one, or a raw one."""
    items = stock(plant, state)
    if req.workpiece is not None:
        return next(((w, m) for w, m in items if w.id == req.workpiece), None)
    if req.returned:
        found = [(w, m) for w, m in items if w.returned and w.material == material]
        if found:
            return found[0]
    stores = storage_modules(plant) or [m for m in plant.modules
                                        if any(s.kind == "retrieve" for s in m.skills)]
    if not stores:
        return None
    return WorkpieceState("(raw)", material, req.shape or plant.shapes[0],
                          returned=req.returned), stores[0]


def _material(req: TaskRequest, plant: PlantDescription, state: PlantState) -> str | None:
    """What the product is made of; :class:`OrderError` (kind ``material``) when the words
    do not say it consistently: two materials for one product, or one they rule out."""
    named = list(dict.fromkeys(req.materials_named))
    if len(named) > 1:
        raise OrderError(f"one product of {' and '.join(named)}: a product is of one "
                         "material (order one product of each, or say which)", kind="material")
    ruled_out = [m for m in dict.fromkeys(req.materials_ruled_out) if m not in named]
    chosen = req.material or (state.workpieces[req.workpiece].material
                              if req.workpiece in state.workpieces else None)
    if ruled_out and (chosen is None or chosen in ruled_out):
        others = [m for m in plant.material_names if m not in ruled_out]
        raise OrderError(f"the task rules out {', '.join(ruled_out)}"
                         + (f" but asks for {chosen}" if chosen else
                            " without saying which material to use")
                         + f": name the material ({', '.join(others) or 'none is left'})",
                         kind="material")
    if req.workpiece is not None:
        wp = state.workpieces[req.workpiece]
        if req.material is not None and req.material != wp.material:
            raise OrderError(f"{wp.id} is {wp.material}, the task asks for {req.material}",
                             kind="material")
        return wp.material
    if req.material is None and req.unknown_material is not None:
        raise OrderError(f"{req.unknown_material} is not a material of this plant (it has "
                         f"{', '.join(plant.material_names)})", kind="material")
    return req.material


def _product(req: TaskRequest, plant: PlantDescription, state: PlantState) -> ProductOrder:
    """One product line from one reading (see the module doc); the first problem raised is
    the most fundamental: the material, an operation the plant lacks, then the details."""
    material = _material(req, plant, state)
    if req.unknown_operations:
        ops = ", ".join(repr(o) for o in dict.fromkeys(req.unknown_operations))
        names = sorted({s.name for m in plant.modules for s in m.skills if s.kind == "process"})
        raise OrderError(f"the task asks for {ops}, which no skill of this plant does (its "
                         "processing skills: " + ", ".join(names) + ")", kind="operation")
    problem = quantity_problem(req.quantity)
    if problem is not None:
        req.problems.append(("parameter", problem))
    if req.problems:
        kind, reason = req.problems[0]
        raise OrderError(reason, kind=kind)
    if not req.asks_for_something and req.plain:
        raise OrderError("a product of the task is to stay as it is: there is nothing to make "
                         "of it; order only the products to be worked on", kind="nothing")
    if not req.asks_for_something:
        names = sorted({s.name for m in plant.modules for s in m.skills if s.kind == "process"})
        raise OrderError("the task asks for nothing this plant can do (its processing "
                         "skills: " + ", ".join(names) + ")", kind="nothing")
    _separate_values(req)
    chosen, base = _chosen_skills(req, plant, state, material)
    features: dict[str, dict[str, str | int | float | bool]] = {}
    for g, sid in chosen.items():
        mod, skill = _skill(plant, sid)
        for feature in skill.adds_features:
            params = features.setdefault(feature, {})
            for word in req.values.get(g, []):
                _put(params, feature, *_value_param(mod, skill, word))
            for m in req.measures.get(g, []):
                _put(params, feature, *_measure_param(mod, skill, m))
            _keep_ruled_out(req, mod, skill, feature, params)
    rework: list[str] = []
    for group in req.rework_groups:
        for sid in group:
            feats = _skill(plant, sid)[1].adds_features
            if feats:
                rework.extend(f for f in feats if f not in rework)
                break
    checks = [c for sid in req.check_skills for c in _skill(plant, sid)[1].adds_checks]
    if req.feature_groups and not features and not rework and not checks and not req.ship:
        has = ", ".join(sorted(base.features)) or "no features"
        raise OrderError(f"nothing to do: {base.id} already has what the task asks for "
                         f"({has}); say what is to be done again (for example \"polish it "
                         "again\")", kind="nothing")
    destination = OUTSIDE if req.ship else (f"{req.slot[0]}/{req.slot[1]}" if req.slot
                                            else req.store_module)
    shape = _stock_shape(req, plant, state, material)
    return ProductOrder(quantity=req.quantity, material=material, shape=shape,
                        workpiece=req.workpiece, returned=req.returned, features=features,
                        rework=rework, checks=checks, destination=destination)


def _stock_shape(req: TaskRequest, plant: PlantDescription, state: PlantState,
                 material: str | None) -> str | None:
    """The shape the stock piece must have: a shape word of the task (one of the plant's
    shapes), unless a skill makes that form ("a nameplate" is milled from a sheet)."""
    if req.shape is None or req.workpiece is not None or _is_feature_word(req.shape, plant):
        return None
    return req.shape


def _is_feature_word(shape: str | None, plant: PlantDescription) -> bool:
    """A shape word that is also a skill's keyword ("nameplate" is milled, not stocked)."""
    if shape is None:
        return False
    return any(shape in s.keywords for m in plant.modules for s in m.skills)


def _skill(plant: PlantDescription, sid: str) -> tuple[ModuleSpec, SkillSpec]:
    found = plant.skill(sid)
    if found is None:  # pragma: no cover - the reader only yields the twin's skills
        raise OrderError(f"no skill {sid}", kind="operation")
    return found


def _chosen_skills(req: TaskRequest, plant: PlantDescription, state: PlantState,
                   material: str | None) -> tuple[dict[int, str], WorkpieceState]:
    """For each mention (group index), the skill that makes what it asks for; and the
    workpiece the choice was made on."""
    materials = [material] if material is not None else plant.material_names
    target: frozenset[str] | None = None
    reasons: list[str] = []
    existing: frozenset[str] = frozenset()
    piece: WorkpieceState | None = None
    for mat in materials:
        base = _virtual(plant, req, state, mat)
        if base is None:
            continue
        wp, home = base
        target, why = best_target(plant, req, wp, home, state)
        if target is not None:
            existing, piece = frozenset(wp.features), wp
            break
        reasons.extend(why)
    if target is None or piece is None:
        reason = reasons[0] if reasons else "no valid plan under the process rules"
        kind = "material" if " is not possible for " in reason else "rules"
        raise OrderError(reason, kind=kind)
    chosen: dict[int, str] = {}
    for g, group in enumerate(req.feature_groups):
        for sid in group:
            feats = set(_skill(plant, sid)[1].adds_features)
            if feats and feats <= target and (not feats <= existing
                                              or g in _rework_indexes(req)):
                chosen[g] = sid
                break
    return chosen, piece


def _separate_values(req: TaskRequest) -> None:
    """Two mentions with different values ("paint it red and put a blue logo on it") are two
    steps: the wider mention gives up the skills the narrower one needs."""
    groups = req.feature_groups
    for a in range(len(groups)):
        for b in range(len(groups)):
            va, vb = set(req.values.get(a, [])), set(req.values.get(b, []))
            if a == b or not va or not vb or va == vb or len(groups[a]) <= len(groups[b]):
                continue
            rest = [sid for sid in groups[a] if sid not in groups[b]]
            if rest:
                groups[a] = rest


def _rework_indexes(req: TaskRequest) -> set[int]:
    return {g for g, grp in enumerate(req.feature_groups) if grp in req.rework_groups}


def _put(params: dict[str, str | int | float | bool], feature: str, name: str,
         value: str | int | float) -> None:
    if name in params and params[name] != value:
        raise OrderError(f"{feature}: two values for {name} ({params[name]}, {value}); "
                         "say which one", kind="parameter")
    params[name] = value


def _keep_ruled_out(req: TaskRequest, mod: ModuleSpec, skill: SkillSpec, feature: str,
                    params: dict[str, str | int | float | bool]) -> None:
    """Refuse a feature that would get a value the task rules out: named ("not red, blue"
    is blue) or, where the task names none, the parameter's default ("any colour except
    signal white" was painted signal white, the default)."""
    for word in dict.fromkeys(req.values_ruled_out):
        try:
            name, value = _value_param(mod, skill, word)
        except OrderError:
            continue  # a value of another skill's parameter
        par = next(p for p in order_parameters(mod, skill) if p.name == name)
        if params.get(name, par.default) in (value, None):
            others = ", ".join(str(v) for v in par.enum or [] if str(v) != value)
            raise OrderError(f"{feature}: the task rules out {value} for {name}; say which "
                             f"it is to be ({others})", kind="parameter")


def _value_param(mod: ModuleSpec, skill: SkillSpec, word: str) -> tuple[str, str]:
    """The parameter and the value a value word names ("ral9010" names "RAL 9010")."""
    def squashed(text: str) -> str:
        return stem(re.sub(r"[\s_-]+", "", text.lower()))

    for par in order_parameters(mod, skill):
        for value in par.enum or []:
            if stem(str(value)) == stem(word) or squashed(str(value)) == squashed(word):
                return par.name, str(value)
    raise OrderError(f"{word!r}: the {mod.name} takes no such value", kind="parameter")


def _param_words(par: ParameterSpec) -> set[str]:
    words = [w for w in par.name.split("_") if w != (par.unit or "").lower()]
    return {stem(w) for w in [*words, *tokenize(par.description)] if len(w) > 2}


def _measure_param(mod: ModuleSpec, skill: SkillSpec, m: Measure) -> tuple[str, int | float]:
    """The parameter a number with a unit sets, and its value in the parameter's unit."""
    if m.dimension.startswith("param:"):  # "3 passes"
        value = m.value
        return m.dimension[6:], int(value) if float(value).is_integer() else value
    pars = [p for p in order_parameters(mod, skill)
            if (u := unit_of(p.unit)) is not None and u[0] == m.dimension]
    if not pars:
        raise OrderError(f"{m.value:g} {m.unit}: the {mod.name} takes no {m.dimension}",
                         kind="parameter")
    common = {stem(w) for w in _COMMON_NOUNS}
    par = None
    for word in m.near:  # the nearest word that names one of the parameters
        hints = _DIMENSION_STEMS.get(word, {word}) - common
        named = [p for p in pars if _param_words(p) & hints]
        if named:
            par = named[0]
            break
    if par is None and m.near and m.near[0] in _DIMENSION_STEMS and not any(
            w.startswith(h) or h.startswith(w) for p in pars for w in _param_words(p)
            for h in _DIMENSION_STEMS[m.near[0]]):  # "thick" is thickness_um
        # "bore a disc 2 mm deep" where the lathe takes only a bore diameter: not the bore
        said = next(w for w in _DIMENSION_WORDS if stem(w) == m.near[0])
        noun = {"thick": "thickness", "dry": "drying time"}.get(_DIMENSION_WORDS[said],
                                                               _DIMENSION_WORDS[said])
        raise OrderError(f"{m.value:g} {m.unit} {said}: the {mod.name} takes no "
                         f"{noun} (its {m.dimension} parameters: "
                         f"{', '.join(p.name for p in pars)})", kind="parameter")
    par = par or pars[0]
    factor = unit_of(par.unit)[1]  # type: ignore[index]
    value = round(m.value * m.factor / factor, 6)
    if float(value).is_integer():  # "8 mm" is 8, not 8.0
        return par.name, int(value)
    return par.name, value


#: words in parameter descriptions that name the workpiece, not a dimension
_COMMON_NOUNS = ("hole", "workpiece", "coat", "laser", "paint", "spindle", "pattern")
