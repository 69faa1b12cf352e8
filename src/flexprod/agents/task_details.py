"""The details of a task beside its wishes: numbers with units, quantities, slots, stock ids,
module references, and where one product of a task ends and the next begins.

:mod:`flexprod.agents.task` reads what a task asks for with the twin's words; this module
finds, before that, the tokens that are details (so that "8 mm" or "slot B8" are not read as
wishes) and, after it, places each detail on the product and the mention it belongs to.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from flexprod.agents.wording import (
    DETERMINERS,
    GENERIC_SHAPES,
    NUMBER_WORDS,
    PER_UNITS,
    PRODUCT_MODIFIERS,
    PUNCT,
    UNITS,
    is_numeral,
    number_value,
    phrase_spans,
    stem,
    unit_of,
)
from flexprod.model.order import quantity_problem
from flexprod.model.skills import destination_parameter, order_parameters, storage_modules

if TYPE_CHECKING:
    from flexprod.agents.task import Occurrence, TaskRequest, _Vocabulary
    from flexprod.model.description import PlantDescription

__all__ = ["EVERY_WORDS", "PRODUCT_NOUNS", "Details", "Measure", "count_noun", "find_details",
           "place_details", "product_segments", "share_features", "takes_dimension",
           "vague_count"]

_MODIFIERS = PRODUCT_MODIFIERS
Ignored = Callable[..., str | None]

@dataclass(frozen=True)
class Measure:
    """A number with a unit in the task ("8 mm"), and the words next to it."""

    pos: int
    value: float
    unit: str
    dimension: str
    factor: float  # to the dimension's base unit (mm, s, 1/min, %)
    near: tuple[str, ...]  # stems of the words around it, nearest first ("deep", "diamet")



_MODULE_NOUNS = frozenset({"module", "machine", "cell", "station", "unit", "robot"})
_INSTRUMENT = frozenset({"with", "using", "by", "on", "via", "in", "at", "into"})
_STATEMENT_VERBS = frozenset({"is", "was", "are", "were", "seems", "seemed", "sounds",
                              "sounded", "looks", "looked", "has", "had", "gets", "got"})
_SLOT_WORDS = frozenset({"slot", "place", "position", "compartment", "shelf", "bin"})
PRODUCT_NOUNS = frozenset({"piece", "pieces", "workpiece", "workpieces", "part", "parts",
                            "product", "products", "unit", "units", "item", "items",
                            "copies", "copy", "sample", "samples", "pcs"})
_COUNT_AFTER = frozenset({"x", "of", "pcs"})
#: words before a number that make it the quantity ("qty 2", "x2")
_COUNT_BEFORE = frozenset({"qty", "quantity", "x", "count"})
#: words that ask for more than one without saying how many
_VAGUE = frozenset({"few", "some", "several", "many", "multiple", "various"})
_SEPARATORS = frozenset({"and", ",", ";", ".", "plus", "also", "!", "?"})
_INDEFINITE = frozenset({"a", "an", "another", "one", "some", "second", "other"})
_PLACEHOLDER = "wpref"
#: words after a ship word that make it apply to every product ("ship both")
EVERY_WORDS = frozenset({"both", "all", "them", "everything", "each", "every"})
#: number words that only count things ("a pair of"), never measure them
_COUNT_ONLY = frozenset({"pair", "couple", "dozen", "both", "one"})
#: unit words that may come before their number ("rpm 3000"): not the short or ambiguous
#: ones ("in 3", "min 5" is a minimum, "second 2" an ordinal)
_UNIT_BEFORE = frozenset(u for u in UNITS if len(u) > 2 and u not in (
    "min", "mins", "sec", "secs", "second"))


@dataclass
class Details:
    """Numbers, slots, stock ids and module references found before the vocabulary."""

    reserved: set[int] = field(default_factory=set)
    measures: list[Measure] = field(default_factory=list)
    numbers: list[int] = field(default_factory=list)  # number tokens not yet placed
    slots: list[tuple[int, str, str]] = field(default_factory=list)  # pos, module, slot
    stores: list[tuple[int, str, int]] = field(default_factory=list)  # pos, module, words
    bad_slots: list[tuple[int, str]] = field(default_factory=list)
    ids: list[tuple[int, str]] = field(default_factory=list)


def find_details(tokens: list[str], vocab: _Vocabulary, workpieces: dict[str, str]) -> Details:
    out = Details()
    stems = [stem(t) if t not in PUNCT else t for t in tokens]
    places = {p.name.lower(): (m.id, p.name) for m in storage_modules(vocab.plant)
              for p in m.places[1:]}
    slot_words = _SLOT_WORDS | _slot_parameter_words(vocab.plant)
    prefixes = {m.group(1) for name in places if (m := re.fullmatch(r"([a-z]{1,2})\d+", name))}
    out.stores = _stores_named(tokens, stems, vocab.plant)
    for pos, _, n in out.stores:  # "the finished goods rack": no "finish" wish
        out.reserved.update(range(pos, pos + n))
    # a named value with a number in it ("RAL 9010") is the value, not a number
    in_values = {i for key in vocab.value_phrases for a, b in phrase_spans(stems, key)
                 for i in range(a, b)}
    for i, tok in enumerate(tokens):
        if i in in_values:
            continue
        nxt = tokens[i + 1] if i + 1 < len(tokens) else None
        if tok.startswith(_PLACEHOLDER) and tok in workpieces:
            out.ids.append((i, workpieces[tok]))
            out.reserved.add(i)
        elif number_value(tok) is not None and tok not in _COUNT_ONLY and nxt in UNITS and (
                is_numeral(tok) or nxt not in ("in", "m", "s", "h")) and not (
                nxt == "in" and i + 2 < len(tokens) and tokens[i + 2] in DETERMINERS):
            found = _measure_with_unit(tokens, stems, i)
            if found is not None:
                out.measures.append(found[0])
                out.reserved.update(range(i, found[1]))
        elif (is_numeral(tok) or tok in NUMBER_WORDS and tok not in ("both", "pair", "couple")
              ) and nxt is not None and stem(nxt) in vocab.count_words:
            # "3 passes": a number the word after it names, a parameter without a unit
            value = number_value(tok)
            if value is not None:
                name = vocab.count_words[stem(nxt)]
                out.measures.append(Measure(i, value, nxt, f"param:{name}", 1.0, ()))
                out.reserved.update((i, i + 1))
        elif tok in slot_words and nxt is not None:
            if nxt in places:
                out.slots.append((i, *places[nxt]))
                out.reserved.update((i, i + 1))
            elif re.fullmatch(r"[a-z]{0,2}\d+", nxt):
                out.bad_slots.append((i, nxt))
                out.reserved.update((i, i + 1))
        elif tok in places and i > 0 and tokens[i - 1] in ("in", "into", "to", "at", "the") \
                and i not in out.reserved:
            out.slots.append((i, *places[tok]))
            out.reserved.add(i)
        elif i > 0 and tokens[i - 1] in ("in", "into", "to", "at") and i not in out.reserved \
                and (shape := re.fullmatch(r"([a-z]{1,2})\d{1,3}", tok)) is not None \
                and shape.group(1) in prefixes:
            out.bad_slots.append((i, tok))  # "store it in S11" where the shelf ends at S09
            out.reserved.add(i)
        elif is_numeral(tok) and i > 0 and tokens[i - 1] in _UNIT_BEFORE \
                and i - 1 not in out.reserved and nxt not in UNITS:
            written = _measure_unit_before(tokens, stems, i)  # "with rpm 3000"
            if written is not None:
                out.measures.append(written)
                out.reserved.update((i - 1, i))
        elif is_numeral(tok) and i not in out.reserved:
            out.numbers.append(i)
        if stems[i] in vocab.module_stems and nxt in _MODULE_NOUNS:
            before = [t for t in tokens[max(0, i - 3):i] if t not in DETERMINERS]
            if not (before and before[-1] in _INSTRUMENT):
                out.reserved.update((i, i + 1))  # "the painting module was loud": a module
        if i > 0 and tokens[i - 1] in DETERMINERS and nxt in _STATEMENT_VERBS and (
                i + 2 >= len(tokens) or number_value(tokens[i + 2]) is None) and any(
                k == "skill" for k, _ in vocab.phrases.get((stems[i],), [])):
            out.reserved.add(i)  # "the laser is broken": a statement about a module
    return out


def _measure_with_unit(tokens: list[str], stems: list[str], i: int
                       ) -> tuple[Measure, int] | None:
    """The measure of the number at ``i`` and the unit after it, and where it ends."""
    tok, unit = tokens[i], tokens[i + 1]
    dim, factor = UNITS[unit]
    per, used = _per(tokens, i + 2)  # "0.2 mm/rev": a feed, not a length
    if per is not None:
        dim = f"{dim}/{per}"
    end = i + 2 + used
    # nearest first, the words after the unit before those before the number: in "3 mm
    # deep and 6 mm wide", 6 mm is wide, not deep
    near = tuple(stems[j] for j in [*range(end, end + 3), *reversed(range(max(0, i - 3), i))]
                 if j < len(tokens) and tokens[j] not in PUNCT)
    value = number_value(tok)
    if value is None or value <= 0 and tok.startswith("0/"):
        return None
    return Measure(i, value, unit, dim, factor, near), end


def _measure_unit_before(tokens: list[str], stems: list[str], i: int) -> Measure | None:
    """A unit written like a parameter's name, before its number ("with rpm 3000")."""
    value = number_value(tokens[i])
    if value is None:
        return None
    unit = tokens[i - 1]
    dim, factor = UNITS[unit]
    near = tuple(stems[j] for j in [*range(max(0, i - 4), i - 1),
                                    *range(i + 1, min(len(tokens), i + 4))]
                 if tokens[j] not in PUNCT)
    return Measure(i, value, unit, dim, factor, near)


def _per(tokens: list[str], j: int) -> tuple[str | None, int]:
    """What the unit before ``j`` is per, and how many tokens say it: "mm per rev" ("mm/rev"
    reads so too, :func:`~flexprod.agents.wording.tokenize`)."""
    if j + 1 < len(tokens) and tokens[j] == "per" and tokens[j + 1] in PER_UNITS:
        return PER_UNITS[tokens[j + 1]], 2
    return None, 0


def _slot_parameter_words(plant: PlantDescription) -> set[str]:
    """The plant's own word for a slot: the name of its store calls' slot parameter
    ("store it in bay F2")."""
    words = set()
    for mod in storage_modules(plant):
        for skill in mod.skills:
            par = destination_parameter(mod, skill)
            if par is not None:
                words |= {w for w in par.name.lower().split("_") if len(w) > 2}
    return words


def _stores_named(tokens: list[str], stems: list[str], plant: PlantDescription
                  ) -> list[tuple[int, str, int]]:
    """Storage modules named as where a product goes, by id or name, after "in", "into",
    "to" or "at" ("store it in the finished goods rack"; "from the raw rack" is a source)."""
    stores = storage_modules(plant)
    if len(stores) < 2:
        return []  # one storage: every product goes there anyway
    out = []
    for i in range(len(tokens)):
        j = i - 1
        while j >= 0 and tokens[j] in DETERMINERS:
            j -= 1
        if j < 0 or tokens[j] not in ("in", "into", "to", "at", "inside", "on", "onto") \
                or not any(stem(t) in _STORE_VERBS for t in tokens[max(0, j - 5):j]):
            continue  # "the disc that is in the raw rack" says where it is, not where it goes
        for mod in stores:
            for words in (mod.id, mod.name):  # "rack_done" is read as "rack done"
                name = tuple(stem(w) for w in re.findall(r"[a-z0-9]+", words.lower()))
                if name and tuple(stems[i:i + len(name)]) == name:
                    out.append((i, mod.id, len(name)))
                    break
    return out


#: verbs that send a product somewhere (a storage named after one is its destination)
_STORE_VERBS = frozenset(stem(w) for w in (
    "store", "put", "keep", "place", "bring", "return", "leave", "deliver", "move", "send",
    "stow", "take", "go", "goes", "file", "stock"))


def count_noun(tokens: list[str], i: int, vocab: _Vocabulary,
                found: dict[int, list[tuple[str, str]]]) -> str | None:
    """What the number at ``i`` counts: ``"product"``, ``"feature"`` or ``None``."""
    nxt = tokens[i + 1] if i + 1 < len(tokens) else None
    if nxt in _COUNT_AFTER:
        return "product"
    shapes = {stem(s) for s in [*vocab.plant.shapes, *GENERIC_SHAPES]}
    for j in range(i + 1, min(len(tokens), i + 6)):
        tok = tokens[j]
        if tok in PUNCT or tok in ("and", "or", "with", "into", "in", "on", "for"):
            return None
        meanings = found.get(j, [])
        if stem(tok) in shapes or tok in PRODUCT_NOUNS:
            return "product"
        if any(k == "skill" for k, _ in meanings) and j == i + 1 \
                and not any(k == "value" for k, _ in meanings) \
                and not tok.endswith(("ed", "ing")):
            return "feature"  # "two holes", "3 logos", "1 hole" (not "two blue sheets")
    return None



def product_segments(tokens: list[str], found: list[tuple[Occurrence, list[tuple[str, str]]]],
              details: Details, ignored: Ignored) -> list[tuple[int, int]]:
    """Token ranges, one per product: a new product begins at a material (or a stock id)
    that follows a separator ("and", a comma) and an indefinite word ("and an aluminium
    sheet"); "the steel sheet" again is the same product."""
    anchors: list[tuple[int, int, bool]] = []
    for occ, meanings in found:
        if any(k == "material" for k, _ in meanings) and not occ.negated \
                and ignored(occ.start) is None:
            anchors.append((occ.start, occ.end, False))
    anchors.extend((i, i + 1, True) for i, _ in details.ids if ignored(i) is None)
    anchors.sort()
    starts = [0]
    prev_end = anchors[0][1] if anchors else 0
    for a, b, is_id in anchors[1:]:
        between = tokens[prev_end:a]
        before = [t for t in tokens[max(0, a - 3):a] if t not in _MODIFIERS or t in
                  _INDEFINITE or t in NUMBER_WORDS]
        indefinite = any(t in _INDEFINITE or number_value(t) is not None for t in before)
        seps = [prev_end + k for k, t in enumerate(between) if t in _SEPARATORS]
        if seps and (indefinite or is_id):  # a stock id is always a piece of its own
            starts.append(seps[-1])
        prev_end = b
    bounds = [*starts[1:], len(tokens)]
    return list(zip(starts, bounds, strict=True))


def share_features(products: list[TaskRequest]) -> None:
    """A product that names no feature takes those of its neighbour ("drill a steel sheet
    and an aluminium sheet", "a steel and an aluminium sheet, both with a hole")."""
    if len(products) < 2:
        return
    for i, req in enumerate(products):
        if req.feature_groups or req.check_skills or req.unknown_operations or req.plain:
            continue  # "a drilled steel sheet and a plain one": the plain one stays plain
        order = [*range(i - 1, -1, -1), *range(i + 1, len(products))]
        donor = next((products[j] for j in order if products[j].feature_groups), None)
        if donor is not None:
            req.feature_groups = [list(g) for g in donor.feature_groups]
            req.group_positions = list(donor.group_positions)
            req.values = {k: list(v) for k, v in donor.values.items()}
            req.measures = {k: list(v) for k, v in donor.measures.items()}
            req.rework_groups = [list(g) for g in donor.rework_groups]
            req.ship = req.ship or donor.ship
            req.ship_skill = req.ship_skill or donor.ship_skill
            req.notes.append("takes the features of the product next to it")



def place_details(req: TaskRequest, tokens: list[str], vocab: _Vocabulary,
                   details: Details, by_start: dict[int, list[tuple[str, str]]],
                   ignored: Ignored, lo: int, hi: int) -> None:
    """Quantities, measures, slots, stock ids and unplaced numbers of one product."""
    inside = [i for i in range(lo, hi) if ignored(i) is None]
    for pos, wp in details.ids:
        if lo <= pos < hi and req.workpiece is None:
            req.workpiece = wp
    for pos, module, slot in details.slots:
        if lo <= pos < hi and ignored(pos) is None:
            req.slot = (module, slot)
    for pos, module, _ in details.stores:
        if lo <= pos < hi and ignored(pos) is None and req.slot is None:
            req.store_module = module
    for pos, name in details.bad_slots:
        if lo <= pos < hi:
            slots = ", ".join(p.name for m in storage_modules(vocab.plant) for p in m.places[1:])
            req.problems.append(("stock", f"slot {name.upper()}: not a slot of this plant "
                                 f"(slots: {slots})"))
    for m in details.measures:
        if not lo <= m.pos < hi or ignored(m.pos) is not None:
            continue
        cands = [g for g, grp in enumerate(req.feature_groups)
                 if any(takes_dimension(vocab, sid, m.dimension) for sid in grp)]
        if cands:
            g = min(cands, key=lambda g: (abs(req.group_positions[g] - m.pos), g))
            req.measures.setdefault(g, []).append(m)
        else:
            req.problems.append(("parameter", f"{m.value:g} {m.unit}: nothing the task asks "
                                 f"for takes a {m.dimension}"))
    counted = False
    for i in inside:
        word = tokens[i]
        value = number_value(word)
        if word in ("twice", "thrice") or (value is not None and i + 1 < len(tokens)
                                           and tokens[i + 1] == "times"):
            req.problems.append(("parameter", f"{' '.join(tokens[i:i + (2 if value else 1)])}: "
                                 "say whether you mean that many workpieces (\"two sheets\") "
                                 "or a parameter (\"3 passes\")"))
            continue
        if value is None or i in details.reserved:
            continue
        if word in ("pair", "couple", "dozen") and not (i > 0 and tokens[i - 1] in ("a", "an")):
            continue
        if word == "dozen" and i > 1 and tokens[i - 2] == "half":
            value = 6.0  # "half a dozen"
        before = [t for t in tokens[max(0, i - 2):i] if t != ":"]
        what = "product" if before and before[-1] in _COUNT_BEFORE else \
            count_noun(tokens, i, vocab, by_start)
        if what == "product" and not counted:
            counted = True
            problem = quantity_problem(value)  # the order model's limits, said in words
            if problem is None:
                req.quantity = int(value)
            else:
                req.problems.append(("parameter", problem))
        elif what == "feature" and value > 1:
            req.problems.append(("parameter", f"{word} {tokens[i + 1]}: this plant makes each "
                                 "feature once per workpiece; order one per workpiece"))
        elif what == "feature" and value != 1:  # "-3 holes", "0 holes", "0.5 holes"
            req.problems.append(("parameter", f"{word} {tokens[i + 1]}: a count is a positive "
                                 "whole number; leave out what is not wanted"))
        elif what is None and is_numeral(word) and i in details.numbers:
            req.problems.append(("parameter", f"{word!r}: a number without a unit; say what it "
                                 "is (for example '8 mm hole' or 'two sheets')"))
    if not counted and req.workpiece is None:
        vague_count(req, tokens, vocab, inside)


def vague_count(req: TaskRequest, tokens: list[str], vocab: _Vocabulary,
                 inside: list[int]) -> None:
    """ "a few sheets", "some steel plates", "steel sheets with a hole": more than one, but
    how many is not said; a guess would be a silent drop."""
    shapes = {stem(s) for s in [*vocab.plant.shapes, *GENERIC_SHAPES]}
    for i in inside:
        tok = tokens[i]
        if stem(tok) in shapes and tok.endswith("s") and stem(tok) != tok and \
                not tok.endswith("ss"):
            vague = [t for t in tokens[max(0, i - 4):i] if t in _VAGUE]
            req.problems.append(("parameter", f"{' '.join([*vague[:1], tok])}: say how many "
                                 "(for example 'two sheets' or '3 x sheets')"))
            return


def takes_dimension(vocab: _Vocabulary, skill_id: str, dimension: str) -> bool:
    """Whether a skill's order parameters include one measured in ``dimension`` (or, for
    ``param:NAME``, one of that name)."""
    mod, skill = vocab.skills[skill_id]
    if dimension.startswith("param:"):
        return any(p.name == dimension[6:] for p in order_parameters(mod, skill))
    return any((u := unit_of(p.unit)) is not None and u[0] == dimension
               for p in order_parameters(mod, skill))
