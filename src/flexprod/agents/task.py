"""What a task text asks for, read with the words the digital twin holds.

The built-in planner (and the verifier, which needs to know what "solved" means) reads a task
such as "produce a steel nameplate and there should be a painted logo" into a
:class:`TaskRequest`: the material, the shape, the features to add, the checks asked for,
whether the product is a returned one and whether it is to be shipped.

Nothing here is written for one plant. The words come from the twin:

- *strong* words: skills' keywords, one-word skill names, feature names, materials and their
  synonyms, shapes;
- *weak* words, used only where no strong word matches: the action verb that begins a process
  skill's name or description ("deburr the edges") and the words of a process or ship skill's
  name, description and feature descriptions that no other skill uses ("contour", "edges");
- *values*: the enum values of the parameters of a process skill's functionalities ("red" is a
  colour the painting module's ``select_color`` takes), read only next to the workpiece or a
  feature ("a red steel sheet", "coat it in red", "a blue logo", "it should be blue").

Generic English handling lives in :mod:`flexprod.agents.wording`: clauses, background
sentences ("We had problems with laser parts last week, but ..."), negation, stems, and short
lists of generic engineering materials and manufacturing operations, so that "a titanium
sheet" or "weld two sheets" is refused by name. URLs in a task are removed before reading, so
a task can never smuggle a URL into a plan.

Chosen behaviour where wording is ambiguous (tested in tests/agents/test_agents_wording.py):

- Clauses end at sentence punctuation, commas and contrast words ("but", "however"). A clause
  with a past-time word ("last week", "yesterday", "previously") or a past form of be/have/do
  ("we had problems with laser parts") and no request word ("please", "need", "should",
  "could", ...) is *background*: it asks for nothing (its material is used only if no other
  clause names one). "This order only needs ...", "please only drill ..." overrides the
  clauses before it.
- A mention is negated by "no", "not", "without", "don't", "neither/nor", ... shortly before
  it in its clause ("don't forget to drill" is not a negation).
- A word that fits several skills ("paint", "logo") asks for one of them: the planner takes
  the shortest plan the material allows, ties broken by the twin's order ("paint a sheet" is
  a coat, P1; "a logo on plastic" is painted, since plastic cannot be engraved). A colour
  ("a red sheet") is a value of the painting functionalities' parameters, so it asks for
  paint; with "logo" it makes the logo a painted one.
- A count of a feature ("two holes") is refused: the plant makes a feature once per
  workpiece. A count of products ("two sheets", "3 x", "x2", "qty 2", "a pair of", "half a
  dozen") is the quantity; "three times", "twice" and a plural with no count ("a few
  sheets") are refused, asking which is meant.
- Several products: a new product begins at a material or a stock id after "and" or a comma
  (with "a", "an", a number or "another" before a material); one that names no feature takes
  its neighbour's; "ship both", "send them all" ship every product.
- Numbers with units (mm, cm, inch and ", µm, s, min, rpm, %), a unit written before its
  number like a parameter's name ("rpm 3000") and numbers a parameter's name follows ("3
  passes") are measures; a bare number is refused. A number keeps its sign ("-3 sheets" is
  refused: a count is a positive whole number, at most the order model's ``MAX_QUANTITY``);
  an identifier ("cnc_1", "wp-steel-3") is one word, never a number.
- A returned product: "returned", "a customer return", "the customer sent back ...", "they
  will send it back". The imperative "send it back" ships the product (T2); "send it to the
  painting module" and "leave it in the storage" do not.
- A returned product keeps its features; a mention it already has ("the nameplate") asks for
  nothing, unless the clause says "again" or the word has the prefix "re-" ("repolish"):
  then that step is done again. A plan that would only retrieve and store is refused.
- A generic manufacturing operation the twin has no word for ("weld", "bend", "3D print",
  "anodize") refuses the task and names the operation; so does an engineering material the
  plant does not have ("titanium", "carbon fibre").
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from flexprod.agents.task_details import (
    EVERY_WORDS,
    Measure,
    find_details,
    place_details,
    product_segments,
    share_features,
)
from flexprod.agents.wording import (
    CHECK_WORDS,
    COMMON_OPERATIONS,
    DETERMINERS,
    GENERIC_MATERIALS,
    GENERIC_OPERATIONS,
    GENERIC_SHAPES,
    MATERIAL_TAILS,
    NEGATIONS,
    PRODUCT_MODIFIERS,
    PUNCT,
    STOPWORDS,
    Clause,
    clauses,
    negated,
    phrase,
    phrase_spans,
    stem,
    tokenize,
    unit_of,
)
from flexprod.model.description import ModuleSpec, PlantDescription, SkillSpec
from flexprod.model.skills import order_parameters

__all__ = ["Measure", "Occurrence", "TaskRequest", "read_products", "read_task", "stem",
           "tokenize"]

_PUNCT = PUNCT
_DETERMINERS = DETERMINERS
_VERB_CONTEXT = frozenset({"and", "then", "please", "to", "be", "is", "are", "should", "must",
                           "will", "can", "also", "finally", "directly", "immediately", "get",
                           "want", "wants", "need", "needs", "afterwards", "later", "straight",
                           "just", "simply"})
_OBJECT_START = _DETERMINERS | frozenset({"it", "them", "to", "out", "off", "away", "back",
                                          "straight", "directly", "asap", "now", "today",
                                          "immediately", "quickly", "please", "afterwards",
                                          "urgently", "soon", "later", "too", "when", "once",
                                          "as", "right", "if", "after", "both", "all",
                                          "everything", "each"})
_MODIFIERS = PRODUCT_MODIFIERS
#: words after which a parameter value describes the product ("in red", "should be blue")
_VALUE_BEFORE = frozenset({"in", "be", "is", "are", "become", "becomes"})
#: verbs whose "X back" means the product came back ("the customer sent back the nameplate");
#: the present forms only with a subject before them ("they will send it back"), since the
#: imperative "send it back" asks to ship the product out
_BACK_PAST = frozenset({"sent", "shipped", "brought", "came", "gave", "given", "handed",
                        "mailed", "returned", "posted", "is", "was", "are", "were", "got"})
_BACK_PRESENT = frozenset({"send", "sends", "ship", "ships", "bring", "brings", "come",
                           "comes", "give", "gives", "hand", "mail", "return", "post"})
_SUBJECTS = frozenset({"will", "would", "customer", "customers", "they", "he", "she",
                       "client", "clients"})


@dataclass(frozen=True)
class Occurrence:
    """A phrase of the twin's vocabulary found in the task: where, and whether negated."""

    start: int
    end: int
    phrase: tuple[str, ...]
    negated: bool


@dataclass
class TaskRequest:
    """What the task asks for, in the twin's terms."""

    text: str
    material: str | None = None
    unknown_material: str | None = None
    shape: str | None = None
    #: each group is one mention; one of its options (skill ids) must be used
    feature_groups: list[list[str]] = field(default_factory=list)
    #: skill ids of check skills the task asks for explicitly
    check_skills: list[str] = field(default_factory=list)
    returned: bool = False
    #: the product is to stay as it is ("a plain steel sheet", "… and one not")
    plain: bool = False
    ship: bool = False
    ship_skill: str | None = None
    #: mentions to be done again on a product that already has them ("polish it again",
    #: "repaint it"); each is also in ``feature_groups``
    rework_groups: list[list[str]] = field(default_factory=list)
    #: manufacturing operations the task asks for that no skill of the plant names
    unknown_operations: list[str] = field(default_factory=list)
    #: human-readable notes of what was recognised (for explanations and debugging)
    notes: list[str] = field(default_factory=list)
    #: the token position of each feature group's mention (parallel to ``feature_groups``)
    group_positions: list[int] = field(default_factory=list)
    #: group index -> parameter values read for it ("red")
    values: dict[int, list[str]] = field(default_factory=dict)
    #: group index -> numbers with units read for it ("8 mm")
    measures: dict[int, list[Measure]] = field(default_factory=dict)
    #: how many such products ("two", "3 x")
    quantity: int = 1
    #: a stock id the task names (from a placeholder, see :func:`read_products`)
    workpiece: str | None = None
    #: a slot of a storage module to put the product into
    slot: tuple[str, str] | None = None
    store_module: str | None = None  # a storage module named as the destination
    #: details the reader found but could not place: (refusal kind, reason)
    problems: list[tuple[str, str]] = field(default_factory=list)
    #: "ship both", "send them all": the shipping is for every product of the task
    ship_all: bool = False
    #: every material the product's words name, and those they rule out ("not steel",
    #: "anything but wood"): what the product is made of must agree with both
    materials_named: list[str] = field(default_factory=list)
    materials_ruled_out: list[str] = field(default_factory=list)
    #: named values the task rules out ("any colour except signal white")
    values_ruled_out: list[str] = field(default_factory=list)
    #: check skills the task asks to leave out ("do not test it"), and the words that did
    checks_ruled_out: list[tuple[str, str]] = field(default_factory=list)

    @property
    def asks_for_something(self) -> bool:
        return bool(self.feature_groups or self.check_skills or self.ship
                    or self.unknown_operations)


def _words(text: str) -> list[str]:
    return [t for t in tokenize(text.replace("_", " ")) if t not in _PUNCT]


class _Vocabulary:
    """Every phrase of the twin that can be recognised, with what it means."""

    def __init__(self, plant: PlantDescription):
        self.plant = plant
        # phrase -> list of (kind, key): ("skill", skill id) / ("material", name) / ("shape", s)
        self.phrases: dict[tuple[str, ...], list[tuple[str, str]]] = {}
        self.skills: dict[str, tuple[ModuleSpec, SkillSpec]] = {}
        for mod in plant.modules:
            for skill in mod.skills:
                self.skills.setdefault(skill.id, (mod, skill))
                words = list(skill.keywords)
                if len(phrase(skill.name)) == 1:  # "drilling": a skill named by one word
                    words.append(skill.name)
                feature_words = [f.replace("_", " ") for f in skill.adds_features]
                for w in [*words, *feature_words]:
                    self._add(self.phrases, phrase(w), ("skill", skill.id))
        for mat in plant.materials:
            for w in [mat.name, *mat.synonyms]:
                self._add(self.phrases, phrase(w), ("material", mat.name))
        for shape in plant.shapes:
            self._add(self.phrases, phrase(shape), ("shape", shape))
        self.weak = self._weak_words()
        self._add_family_words()
        self.values = self._value_words()
        self.value_phrases = self._value_phrases()
        self.known_stems = {s for p in [*self.phrases, *self.weak] for s in p}
        self.returned_skills = _returned_skill_ids(plant)
        #: stems of the names of numeric parameters without a unit ("passes") -> the name
        self.count_words = {
            stem(w): par.name for mod, skill in self._process_skills()
            for par in order_parameters(mod, skill)
            if par.type in ("int", "float") and unit_of(par.unit) is None
            for w in par.name.split("_") if len(w) > 2}
        self.module_stems = {stem(w) for m in plant.modules
                             for w in _words(m.name)[:1] + [m.kind, m.id]}
        self.operations = self._unknown_operations()
        #: stems of the general words for checking where the plant has checks ("do not
        #: inspect it" leaves them out)
        self.check_stems = {stem(w) for w in CHECK_WORDS if " " not in w} \
            if self._check_skills() else set()

    def _unknown_operations(self) -> list[tuple[str, ...]]:
        """Operations the plant lacks: the generic ones no plant has under their name, and
        the common families the twin has no word of ("paint" where nothing coats)."""
        values = {phrase(v) for v in self.values} | set(self.value_phrases)
        generic = [p for p in (phrase(o) for o in GENERIC_OPERATIONS)  # "chamfer" as a
                   if p not in self.phrases and p not in self.weak and p not in values]  # value
        stop = {stem(w) for w in STOPWORDS}
        families = [*COMMON_OPERATIONS, *([] if self._check_skills() else [CHECK_WORDS])]
        absent = [p for family in families for p in (phrase(o) for o in family)
                  if not any((set(phrase(o)) - stop) & self.known_stems for o in family)]
        return list(dict.fromkeys([*generic, *absent]))

    def _check_skills(self) -> list[str]:
        return [sid for sid, (_, s) in self.skills.items() if s.kind == "check"]

    @staticmethod
    def _add(table: dict[tuple[str, ...], list[tuple[str, str]]], key: tuple[str, ...],
             meaning: tuple[str, str]) -> None:
        if key:
            entry = table.setdefault(key, [])
            if meaning not in entry:
                entry.append(meaning)

    def _process_skills(self) -> list[tuple[ModuleSpec, SkillSpec]]:
        return [(m, s) for m, s in self.skills.values() if s.kind == "process"]

    def _weak_words(self) -> dict[tuple[str, ...], list[tuple[str, str]]]:
        """Words of process skills' names and descriptions (see the module doc)."""
        weak: dict[tuple[str, ...], list[tuple[str, str]]] = {}
        feature_text = {f.name: f.description for f in self.plant.features}
        owners: dict[str, set[str]] = {}
        wanted: set[str] = set()
        for _, skill in self.skills.values():
            texts = [skill.name, skill.description,
                     *(feature_text.get(f, "") for f in skill.adds_features)]
            if skill.kind in ("process", "ship"):
                wanted.add(skill.id)
                for text in texts[:2]:  # the action verb that begins the name or description
                    words = _words(text)
                    if (skill.kind == "process" and words and words[0] not in STOPWORDS
                            and len(words[0]) >= 3):
                        self._add(weak, (stem(words[0]),), ("skill", skill.id))
            for text in texts:
                for w in _words(text):
                    if len(w) >= 4 and w.isalpha() and w not in STOPWORDS:
                        owners.setdefault(stem(w), set()).add(skill.id)
        taken = {s for p in self.phrases for s in p if len(p) == 1} | {
            s for p, means in self.phrases.items() for k, _ in means if k != "skill" for s in p}
        for s, ids in owners.items():
            if len(ids) == 1 and s not in taken and ids <= wanted:  # only this skill uses it
                self._add(weak, (s,), ("skill", next(iter(ids))))
        return {p: m for p, m in weak.items() if p not in self.phrases}

    def _add_family_words(self) -> None:
        """A customer's word for what one skill does, where the twin has another word of its
        family (``wording.COMMON_OPERATIONS``): "varnish" for the spray booth that says
        "spray", "van" for the robot that ships. Only where one skill has the family's
        words: two would make the word ambiguous (it stays unread, as before)."""
        for family in COMMON_OPERATIONS:
            keys = [phrase(w) for w in family]
            owners = {v for key in keys for table in (self.phrases, self.weak)
                      for k, v in table.get(key, []) if k == "skill"}
            if len(owners) != 1:
                continue
            sid = next(iter(owners))
            for key in keys:
                if key not in self.phrases and key not in self.weak:
                    self._add(self.weak, key, ("skill", sid))

    def _value_words(self) -> dict[str, list[str]]:
        """Enum values of the parameters of process skills' functionalities → skill ids."""
        values: dict[str, list[str]] = {}
        for mod, skill in self._process_skills():
            for name in skill.realised_by:
                func = mod.functionality(name)
                if func is None:
                    continue
                for par in func.parameters:
                    for v in par.enum or []:
                        w = re.sub(r"[\s_-]+", "", str(v).lower())  # "RAL 9010": ral9010
                        if len(w) >= 3 and re.fullmatch(r"[a-z][a-z0-9]*", w) \
                                and w not in STOPWORDS:  # "p180" too
                            ids = values.setdefault(stem(w), [])
                            if skill.id not in ids:
                                ids.append(skill.id)
        return values

    def _value_phrases(self) -> dict[tuple[str, ...], tuple[str, list[str]]]:
        """Enum values of more than one word ("walnut_stain", "extra fine") → (the value,
        skill ids): read as a phrase, "walnut stain" as written."""
        phrases: dict[tuple[str, ...], tuple[str, list[str]]] = {}
        for mod, skill in self._process_skills():
            for par in order_parameters(mod, skill):
                for v in par.enum or []:
                    key = phrase(str(v))
                    if len(key) > 1:
                        ids = phrases.setdefault(key, (str(v), []))[1]
                        if skill.id not in ids:
                            ids.append(skill.id)
        return phrases

    def occurrences(self, tokens: list[str], reserved: set[int]
                    ) -> list[tuple[Occurrence, list[tuple[str, str]]]]:
        """Non-overlapping matches, longest phrase first (so "painted logo" beats "logo");
        strong words before weak ones; value words only next to the workpiece or a feature."""
        stems = [stem(t) if t not in _PUNCT else t for t in tokens]
        taken = set(reserved)
        out: list[tuple[Occurrence, list[tuple[str, str]]]] = []
        # a value of more words first: "clear lacquer" is a colour, not the skill "lacquer"
        values: list[tuple[int, int, str, list[str]]] = []
        for key, (value, ids) in sorted(self.value_phrases.items(), key=lambda x: -len(x[0])):
            for s, e in phrase_spans(stems, key):
                if not any(i in taken for i in range(s, e)):
                    taken.update(range(s, e))
                    values.append((s, e, value, ids))
        for table in (self.phrases, self.weak):
            found: list[tuple[int, int, tuple[str, ...]]] = []
            for key in table:
                for s, e in phrase_spans(stems, key):
                    found.append((s, e, key))
            found.sort(key=lambda x: (-(x[1] - x[0]), x[0]))
            for s, e, key in found:
                if any(i in taken for i in range(s, e)):
                    continue
                taken.update(range(s, e))
                out.append((Occurrence(s, e, key, negated(tokens, s)), table[key]))
        for i, st in enumerate(stems):  # "do not inspect it": every check left out
            if st in self.check_stems and i not in taken and negated(tokens, i):
                out.append((Occurrence(i, i + 1, (st,), True),
                            [("skill", sid) for sid in self._check_skills()]))
                taken.add(i)
        out.sort(key=lambda x: x[0].start)
        starts = {occ.start for occ, _ in out}
        ends = {occ.end for occ, _ in out if any(k == "skill" for k, _ in _)}
        values += [(i, i + 1, tokens[i], self.values[st]) for i, st in enumerate(stems)
                   if i not in taken and st in self.values]
        for s, e, value, ids in values:
            prev = tokens[s - 1] if s > 0 else None
            near = prev in _VALUE_BEFORE or e in starts or s in ends or (s - 1) in ends
            # a value far from any mention still belongs to the task: it is attached to a
            # mention of its clause later ("paint a plastic sheet red")
            kind = "skill" if near else "vskill"
            out.append((Occurrence(s, e, tuple(stems[s:e]), negated(tokens, s)),
                        [("value", value)] + [(kind, sid) for sid in ids]))
        out.sort(key=lambda x: x[0].start)
        return out


def _returned_word(tokens: list[str], i: int) -> bool:
    """ "a returned product", "a customer return", "the customer sent back the nameplate" --
    but not "return it to the storage", "on the back" or "sent back to the customer"."""
    tok = tokens[i]
    if tok == "returned":
        return True
    if tok == "back":
        prev = tokens[i - 1] if i > 0 else None
        nxt = tokens[i + 1] if i + 1 < len(tokens) else None
        if prev in _DETERMINERS or nxt in ("to", "side", "of"):
            return False
        for k in range(max(0, i - 4), i):
            if tokens[k] in _BACK_PAST or (tokens[k] in _BACK_PRESENT and k > 0
                                           and tokens[k - 1] in _SUBJECTS):
                return True
        return False
    return stem(tok) == "return" and i > 0 and (tokens[i - 1] in _DETERMINERS
                                                or tokens[i - 1] == "customer")


def _verb_position(tokens: list[str], occ: Occurrence) -> bool:
    """Whether a one-word mention reads as an instruction ("and send it") or a destination
    ("to the customer"), not as a noun elsewhere ("the customer returned", "customer logo")."""
    if len(occ.phrase) > 1:
        return True
    prev = tokens[occ.start - 1] if occ.start > 0 else None
    prev2 = tokens[occ.start - 2] if occ.start > 1 else None
    nxt = tokens[occ.end] if occ.end < len(tokens) else None
    if prev == "to" or (prev in _DETERMINERS and prev2 == "to"):
        return True
    before_ok = prev is None or prev in _PUNCT or prev in _VERB_CONTEXT
    after_ok = nxt is None or nxt in _PUNCT or nxt in _OBJECT_START
    return before_ok and after_ok


def _ships(tokens: list[str], occ: Occurrence, vocab: _Vocabulary) -> bool:
    """A ship word that is not "send it back" (a return), "send it to the painting module" or
    "leave it in the storage" (a place inside the plant)."""
    if not _verb_position(tokens, occ):
        j = occ.start - 1
        while j >= 0 and tokens[j] in _DETERMINERS:
            j -= 1  # "put it in the van", "load it onto the truck": where it leaves in
        return j >= 0 and tokens[j] in ("in", "into", "onto", "on") and j < occ.start - 1
    after = tokens[occ.end:occ.end + 6]
    for j, tok in enumerate(after):
        if tok in _PUNCT or tok in ("and", "then"):
            break
        if tok == "back" and _returned_word(tokens, occ.end + j):
            return False
        if tok in ("to", "in", "at", "into", "inside"):
            rest = [t for t in after[j + 1:] if t not in _DETERMINERS]
            if rest and stem(rest[0]) in vocab.module_stems:
                return False
            break
    return True


def _returned_skill_ids(plant: PlantDescription) -> set[str]:
    """Check skills that apply only to returned products (their precondition says so)."""
    ids = set()
    for mod in plant.modules:
        for skill in mod.skills:
            exprs = " ".join(c.expr for c in skill.preconditions)
            if skill.kind == "check" and "wp.returned" in exprs and "not wp.returned" not in exprs:
                ids.add(skill.id)
    return ids


_VOCABULARIES: dict[int, tuple[PlantDescription, _Vocabulary]] = {}


def _vocabulary(plant: PlantDescription) -> _Vocabulary:
    """The vocabulary of a plant, built once per description object."""
    hit = _VOCABULARIES.get(id(plant))
    if hit is not None and hit[0] is plant:
        return hit[1]
    if len(_VOCABULARIES) > 32:
        _VOCABULARIES.clear()
    vocab = _Vocabulary(plant)
    _VOCABULARIES[id(plant)] = (plant, vocab)
    return vocab


def _clause_of(parts: list[Clause], i: int) -> int:
    for n, c in enumerate(parts):
        if c.start <= i < c.end:
            return n
    return len(parts) - 1


def read_task(text: str, plant: PlantDescription) -> TaskRequest:
    """The first (usually the only) product a task asks for (see :func:`read_products`)."""
    return read_products(text, plant)[0]


def read_products(text: str, plant: PlantDescription,
                  workpieces: dict[str, str] | None = None) -> list[TaskRequest]:
    """Read a task into one request per product it names (see the module doc).

    ``workpieces`` maps placeholder words (``wpref0``) that a caller put into the text in
    place of stock ids to those ids, so that an id is read as the product it names.
    """
    vocab = _vocabulary(plant)
    tokens = _split_re(tokenize(text), vocab)
    stems = [stem(t) if t not in _PUNCT else t for t in tokens]
    details = find_details(tokens, vocab, workpieces or {})
    reserved: set[int] = set(details.reserved)
    operations: list[tuple[int, str]] = []
    for key in sorted(vocab.operations, key=len, reverse=True):
        for a, b in phrase_spans(stems, key):
            if any(i in reserved for i in range(a, b)) or (
                    b < len(tokens) and tokens[b] in GENERIC_MATERIALS):  # "cast iron"
                continue
            reserved.update(range(a, b))
            if not negated(tokens, a):
                words = re.sub(r"(\d) (?=[a-z]\b)", r"\1", " ".join(tokens[a:b]))
                operations.append((a, words))
    found = vocab.occurrences(tokens, reserved)
    by_start = {occ.start: m for occ, m in found}

    def asks(occ: Occurrence, meanings: list[tuple[str, str]]) -> bool:
        return not occ.negated and any(k == "skill" and vocab.skills[v][1].kind == "process"
                                       for k, v in meanings)

    parts = clauses(tokens, {o.start for o, m in found if asks(o, m)})
    # a clause that says "this order only needs ..." overrides the clauses before it
    cut = max((n for n, c in enumerate(parts) if c.exclusive
               and any(asks(o, m) and _clause_of(parts, o.start) == n for o, m in found)),
              default=0)

    def ignored(i: int, narrative_ok: bool = False) -> str | None:
        n = _clause_of(parts, i)
        if parts[n].background and not (narrative_ok and parts[n].narrative):
            return "background"
        if n < cut:
            return "overridden by a later 'only'"
        return None

    segments = product_segments(tokens, found, details, ignored)
    products: list[TaskRequest] = []
    for lo, hi in segments:
        ctx = _Collect(text, tokens, vocab, found, operations, parts, ignored, lo, hi)
        req = ctx.collect(False)
        if not req.asks_for_something and any(c.narrative for c in parts):
            # "a steel sheet that was drilled and polished": a past form describing the product
            described = ctx.collect(True)
            if described.asks_for_something and described.material is not None:
                req = described
                req.notes.append("read the product from a clause in the past tense")
        place_details(req, tokens, vocab, details, by_start, ignored, lo, hi)
        said = [t for t in tokens[lo:hi] if t not in _PUNCT]
        req.plain = bool(_PLAIN & set(said)) or bool(said) and said[-1] in ("not", "no")
        products.append(req)
    share_features(products)
    everyone = next((r for r in products if r.ship_all), None)
    if everyone is not None:
        for req in products:
            req.ship, req.ship_skill = True, req.ship_skill or everyone.ship_skill
    if len(products) == 1 and products[0].material is None:
        products[0].material = _fallback_material(found, vocab, ignored)
        if products[0].material is not None:
            products[0].notes.append(f"material {products[0].material} from a background "
                                     "clause")
    for (lo, hi), req in zip(segments, products, strict=True):
        if req.material is None and req.workpiece is None:
            req.unknown_material = _unknown_material(tokens[lo:hi], vocab)
    return products


#: words that say a product is to stay as it is
_PLAIN = frozenset({"plain", "unprocessed", "untreated", "unpainted", "undrilled"})


def _fallback_material(found: list[tuple[Occurrence, list[tuple[str, str]]]],
                       vocab: _Vocabulary, ignored: Any) -> str | None:
    for occ, meanings in found:
        mat = next((v for k, v in meanings if k == "material"), None)
        if mat is not None and not occ.negated:
            return mat
    return None


class _Collect:
    """Collects what the tokens ``[lo, hi)`` ask for (one product of the task)."""

    def __init__(self, text: str, tokens: list[str], vocab: _Vocabulary,
                 found: list[tuple[Occurrence, list[tuple[str, str]]]],
                 operations: list[tuple[int, str]], parts: list[Clause], ignored: Any,
                 lo: int, hi: int) -> None:
        self.text, self.tokens, self.vocab = text, tokens, vocab
        self.found = [(o, m) for o, m in found if lo <= o.start < hi]
        self.operations = [(p, w) for p, w in operations if lo <= p < hi]
        self.parts, self.ignored = parts, ignored
        self.lo, self.hi = lo, hi

    def collect(self, narrative_ok: bool) -> TaskRequest:  # noqa: C901 - one pass, in order
        tokens, vocab = self.tokens, self.vocab
        returned = any(_returned_word(tokens, i) for i in range(self.lo, self.hi))
        req = TaskRequest(text=self.text, returned=returned)
        if returned:
            req.notes.append("the task refers to a returned product")
        for pos, words in self.operations:
            if self.ignored(pos, narrative_ok) is None:
                req.unknown_operations.append(words)
                req.notes.append(f"{words!r} is an operation no skill of the plant names")
        last_verb: tuple[int, list[str]] | None = None  # end and options of the last mention
        mentions: list[tuple[int, str, list[str], int | None]] = []  # value words
        value_groups: set[int] = set()
        for occ, meanings in self.found:
            words = " ".join(tokens[occ.start:occ.end])
            kinds = {k for k, _ in meanings}
            why = self.ignored(occ.start, narrative_ok)
            material = next((v for k, v in meanings if k == "material"), None)
            if material is not None and why is None:
                (req.materials_ruled_out if occ.negated else req.materials_named).append(
                    material)
            if occ.negated:
                if why is None:
                    req.checks_ruled_out += [
                        (v, words) for k, v in meanings
                        if k == "skill" and vocab.skills[v][1].kind == "check"]
                    req.values_ruled_out += [v for k, v in meanings if k == "value"]
                req.notes.append(f"ignored negated {words!r}")
                continue
            if material is not None and why is None and req.material is None:
                req.material = material
                req.notes.append(f"material {req.material} from {words!r}")
            if "shape" in kinds and req.shape is None and why is None:
                req.shape = next(v for k, v in meanings if k == "shape")
            skill_ids = [v for k, v in meanings if k == "skill"]
            if why is not None:
                if skill_ids:
                    req.notes.append(f"ignored {words!r} ({why})")
                continue
            if "value" in kinds:
                options = [v for k, v in meanings if k in ("skill", "vskill")]
                own = None
                if skill_ids and skill_ids not in req.feature_groups:
                    own = len(req.feature_groups)
                    value_groups.add(own)
                    req.feature_groups.append(skill_ids)
                    req.group_positions.append(occ.start)
                value = next(v for k, v in meanings if k == "value")
                mentions.append((occ.start, value, options, own))
                continue
            process = [s for s in skill_ids if vocab.skills[s][1].kind == "process"]
            checks = [s for s in skill_ids if vocab.skills[s][1].kind == "check"]
            ships = [s for s in skill_ids if vocab.skills[s][1].kind == "ship"]
            if process and last_verb is not None and _object_of(tokens, last_verb[0], occ) \
                    and not set(process) & set(last_verb[1]) and "shape" not in kinds:
                # "engrave our emblem": the object is what the verb makes, not a second step
                req.notes.append(f"{words!r} read as the object of the mention before it")
                process = []
            if process:
                last_verb = (occ.end, process)
                if process not in req.feature_groups:
                    req.feature_groups.append(process)
                    req.group_positions.append(occ.start)
                    req.notes.append(f"{words!r} asks for one of {', '.join(process)}")
                clause = self.parts[_clause_of(self.parts, occ.start)]
                again = (occ.start > 0 and tokens[occ.start - 1] == "re") or "again" in tokens[
                    clause.start:clause.end]
                if again and process not in req.rework_groups:
                    req.rework_groups.append(process)
                    req.notes.append(f"{words!r} is to be done again")
            elif checks:
                if any(s in vocab.returned_skills for s in checks) and not (
                        occ.phrase == ("return",) and not _returned_word(tokens, occ.start)):
                    req.returned = True
                for s in checks:
                    if s not in vocab.returned_skills and s not in req.check_skills:
                        req.check_skills.append(s)
            if ships and not req.ship and _ships(tokens, occ, vocab):
                req.ship = True
                req.ship_skill = ships[0]
                req.ship_all = bool(set(tokens[occ.end:occ.end + 3]) & EVERY_WORDS)
                req.notes.append(f"{words!r} asks to ship the product ({ships[0]})")
        _attach_values(req, mentions, value_groups)
        return req


def _attach_values(req: TaskRequest, mentions: list[tuple[int, str, list[str], int | None]],
                   value_groups: set[int]) -> None:
    """Give each value word ("red") to the nearest mention whose skills take it ("paint",
    "logo"); a value with no such mention keeps the group it made ("a red sheet")."""
    absorbed: set[int] = set()
    for pos, word, options, own in mentions:
        cands = [g for g, grp in enumerate(req.feature_groups)
                 if g not in value_groups and set(grp) & set(options)]
        if cands:
            g = min(cands, key=lambda g: (abs(req.group_positions[g] - pos), g))
            req.feature_groups[g] = [s for s in req.feature_groups[g] if s in options]
            req.values.setdefault(g, []).append(word)
            if own is not None:
                absorbed.add(own)
        elif own is not None:
            req.values.setdefault(own, []).append(word)
        elif options:  # "... and a plastic sheet blue": the value asks for its skill itself
            if options not in req.feature_groups:
                req.feature_groups.append(list(options))
                req.group_positions.append(pos)
            req.values.setdefault(req.feature_groups.index(list(options)), []).append(word)
    if absorbed:
        keep = [g for g in range(len(req.feature_groups)) if g not in absorbed]
        req.values = {keep.index(g): v for g, v in req.values.items() if g in keep}
        req.feature_groups = [req.feature_groups[g] for g in keep]
        req.group_positions = [req.group_positions[g] for g in keep]
    groups: list[list[str]] = []
    positions: list[int] = []
    values: dict[int, list[str]] = {}
    for g, grp in enumerate(req.feature_groups):  # restricted groups may now coincide
        if grp not in groups:
            groups.append(grp)
            positions.append(req.group_positions[g])
        values.setdefault(groups.index(grp), []).extend(req.values.get(g, []))
    req.feature_groups, req.group_positions = groups, positions
    req.values = {g: v for g, v in values.items() if v}


def _object_of(tokens: list[str], verb_end: int, occ: Occurrence) -> bool:
    """Whether a one-word mention directly follows the mention before it, with only a
    determiner between ("engrave our emblem", "print a picture")."""
    between = tokens[verb_end:occ.start]
    return len(occ.phrase) == 1 and len(between) <= 1 and all(t in _DETERMINERS
                                                             for t in between)


def _split_re(tokens: list[str], vocab: _Vocabulary) -> list[str]:
    """ "repaint", "repolish" → "re", "paint": a process word with the prefix of repetition."""
    out: list[str] = []
    for tok in tokens:
        rest = tok[2:]
        if (tok.startswith("re") and len(rest) >= 4 and (stem(tok),) not in vocab.phrases
                and any(k == "skill" and vocab.skills[v][1].kind == "process"
                        for k, v in vocab.phrases.get((stem(rest),), []))):
            out.extend(["re", rest])
        else:
            out.append(tok)
    return out


def _unknown_material(tokens: list[str], vocab: _Vocabulary) -> str | None:
    """A material-like word the plant does not know ("titanium", "copper sheet")."""
    shapes = {stem(s) for s in GENERIC_SHAPES} | {stem(s) for s in vocab.plant.shapes}
    for i, tok in enumerate(tokens):
        if tok in _PUNCT:
            continue
        nxt = tokens[i + 1] if i + 1 < len(tokens) else None
        if stem(tok) in vocab.known_stems and tok not in GENERIC_MATERIALS:
            continue
        if tok in GENERIC_MATERIALS or (tok.endswith("ium") and len(tok) > 5):
            return f"{tok} {nxt}" if nxt in MATERIAL_TAILS else tok
        plain = (tok.isalpha() and len(tok) >= 3 and tok not in _MODIFIERS
                 and tok not in _DETERMINERS and tok not in NEGATIONS and tok not in STOPWORDS
                 and not tok.endswith(("ed", "ing", "al", "ar", "ly")))
        if nxt is not None and stem(nxt) in shapes and plain:
            return tok
        # "a sheet of beech", "a board made of oak"
        if plain and i >= 2 and tokens[i - 1] in ("of", "from") and (
                stem(tokens[i - 2]) in shapes or tokens[i - 2] == "made"):
            return tok
    return None
