"""What a task text asks for, read with the words the digital twin holds.

The built-in planner (and the verifier, which needs to know what "solved" means) reads a task
such as "produce a steel nameplate and there should be a painted logo" into a
:class:`TaskRequest`: the material, the shape, the features to add, the checks asked for,
whether the product is a returned one and whether it is to be shipped.

Nothing here is written for one plant: the words come from the twin (skills' names and
keywords, materials' synonyms, shapes, feature names). Only generic English handling is
built in: a light stemmer, negation words, determiners, and a short list of engineering
materials so that "a titanium sheet" is recognised as a material the plant does not have.
URLs in a task are removed before reading, so a task can never smuggle a URL into a plan.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from flexprod.model.description import ModuleSpec, PlantDescription, SkillSpec

__all__ = ["Occurrence", "TaskRequest", "read_task", "stem", "tokenize"]

_URL = re.compile(r"\b[a-z][a-z0-9+.-]*://\S+", re.IGNORECASE)
_TOKEN = re.compile(r"[a-z0-9]+|[.,;:!?()]")
_PUNCT = frozenset(".,;:!?()")

#: generic English: words that negate what follows them within a clause
NEGATIONS = frozenset({"no", "not", "without", "never", "nor", "don", "doesn", "dont", "except",
                       "none", "neither", "avoid", "omit"})
#: words that end the scope of a negation
_CLAUSE_BREAKS = frozenset({"and", "but", "then", "also", "with", "plus"}) | _PUNCT
_DETERMINERS = frozenset({"a", "an", "the", "this", "that", "these", "those", "our", "my", "your",
                          "its", "their", "his", "her", "some", "any"})
_VERB_CONTEXT = frozenset({"and", "then", "please", "to", "be", "is", "are", "should", "must",
                           "will", "can", "also", "finally", "directly", "immediately", "get",
                           "want", "wants", "need", "needs", "afterwards", "later"})
_OBJECT_START = _DETERMINERS | frozenset({"it", "them", "to", "out", "off", "away", "back"})
#: generic engineering materials, to recognise a material the plant does not have
GENERIC_MATERIALS = frozenset({
    "titanium", "copper", "brass", "bronze", "iron", "glass", "ceramic", "ceramics", "carbon",
    "rubber", "leather", "paper", "cardboard", "gold", "silver", "zinc", "nickel", "tin",
    "lead", "magnesium", "chrome", "chromium", "concrete", "stone", "marble", "granite",
    "foam", "fabric", "cotton", "textile", "cork", "bamboo", "fiberglass", "fibreglass",
    "kevlar", "graphite", "tungsten", "platinum", "cobalt", "porcelain", "wax", "felt",
})
#: generic shape nouns: the word before one of these is usually a material
GENERIC_SHAPES = frozenset({"sheet", "plate", "board", "panel", "block", "bar", "rod", "tube",
                            "disc", "disk", "nameplate", "sign", "blank", "piece", "workpiece"})
_MODIFIERS = frozenset({
    "new", "small", "large", "big", "thin", "thick", "round", "square", "flat", "rectangular",
    "simple", "single", "raw", "plain", "old", "another", "one", "two", "three", "customer",
    "red", "blue", "green", "yellow", "black", "white", "grey", "gray", "orange", "purple",
    "same", "other", "second", "first", "returned", "faulty", "name", "each", "every",
})


def stem(word: str) -> str:
    """A light, consistent suffix stripper: ``holes``/``hole``, ``drilled``/``drill``."""
    w = word.lower()
    if len(w) > 4 and w.endswith("ies"):
        w = w[:-3] + "y"
    elif len(w) > 5 and w.endswith("ing"):
        w = w[:-3]
    elif len(w) > 4 and (w.endswith("ed") or (w.endswith("es") and not w.endswith("ses"))):
        w = w[:-2]
    elif len(w) > 3 and w.endswith("s") and not w.endswith("ss"):
        w = w[:-1]
    if len(w) > 3 and w.endswith("e"):
        w = w[:-1]
    if len(w) > 3 and w[-1] == w[-2] and w[-1] not in "aeiou":
        w = w[:-1]
    return w


def tokenize(text: str) -> list[str]:
    """Lower-case words and clause punctuation, URLs removed."""
    return _TOKEN.findall(_URL.sub(" ", text.lower()))


def _phrase(text: str) -> tuple[str, ...]:
    return tuple(stem(t) for t in tokenize(text.replace("_", " ")) if t not in _PUNCT)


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
    ship: bool = False
    ship_skill: str | None = None
    #: human-readable notes of what was recognised (for explanations and debugging)
    notes: list[str] = field(default_factory=list)

    @property
    def asks_for_something(self) -> bool:
        return bool(self.feature_groups or self.check_skills or self.ship)


def _find(tokens: list[str], stems: list[str], phrase: tuple[str, ...]) -> list[tuple[int, int]]:
    n = len(phrase)
    if n == 0:
        return []
    return [(i, i + n) for i in range(len(stems) - n + 1) if tuple(stems[i:i + n]) == phrase]


def _negated(tokens: list[str], start: int) -> bool:
    for j in range(start - 1, max(-1, start - 5), -1):
        tok = tokens[j]
        if tok in _CLAUSE_BREAKS:
            return False
        if tok in NEGATIONS or (tok == "t" and j > 0 and tokens[j - 1] in {"don", "doesn"}):
            return True
    return False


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
                if len(_phrase(skill.name)) == 1:  # "drilling": a skill named by one word
                    words.append(skill.name)
                feature_words = [f.replace("_", " ") for f in skill.adds_features]
                for w in [*words, *feature_words]:
                    self._add(_phrase(w), ("skill", skill.id))
        for mat in plant.materials:
            for w in [mat.name, *mat.synonyms]:
                self._add(_phrase(w), ("material", mat.name))
        for shape in plant.shapes:
            self._add(_phrase(shape), ("shape", shape))
        self.known_stems = {s for p in self.phrases for s in p}
        self.returned_skills = _returned_skill_ids(plant)

    def _add(self, phrase: tuple[str, ...], meaning: tuple[str, str]) -> None:
        if phrase:
            entry = self.phrases.setdefault(phrase, [])
            if meaning not in entry:
                entry.append(meaning)

    def occurrences(self, tokens: list[str]) -> list[tuple[Occurrence, list[tuple[str, str]]]]:
        """Non-overlapping matches, longest phrase first (so "painted logo" beats "logo")."""
        stems = [stem(t) if t not in _PUNCT else t for t in tokens]
        found: list[tuple[int, int, tuple[str, ...]]] = []
        for phrase in self.phrases:
            for s, e in _find(tokens, stems, phrase):
                found.append((s, e, phrase))
        found.sort(key=lambda x: (-(x[1] - x[0]), x[0]))
        taken: set[int] = set()
        out: list[tuple[Occurrence, list[tuple[str, str]]]] = []
        for s, e, phrase in found:
            if any(i in taken for i in range(s, e)):
                continue
            taken.update(range(s, e))
            occ = Occurrence(s, e, phrase, _negated(tokens, s))
            out.append((occ, self.phrases[phrase]))
        out.sort(key=lambda x: x[0].start)
        return out


def _returned_word(tokens: list[str], i: int) -> bool:
    """ "a returned product", "a customer return" -- but not "return it to the storage"."""
    tok = tokens[i]
    if tok == "returned":
        return True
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


def read_task(text: str, plant: PlantDescription) -> TaskRequest:
    """Read a task text with the twin's vocabulary (see the module docstring)."""
    vocab = _vocabulary(plant)
    tokens = tokenize(text)
    req = TaskRequest(text=text)
    returned_skills = vocab.returned_skills
    if any(_returned_word(tokens, i) for i in range(len(tokens))):
        req.returned = True
        req.notes.append("the task refers to a returned product")
    for occ, meanings in vocab.occurrences(tokens):
        words = " ".join(tokens[occ.start:occ.end])
        if occ.negated:
            req.notes.append(f"ignored negated {words!r}")
            continue
        kinds = {k for k, _ in meanings}
        if "material" in kinds and req.material is None:
            req.material = next(v for k, v in meanings if k == "material")
            req.notes.append(f"material {req.material} from {words!r}")
        if "shape" in kinds and req.shape is None:
            req.shape = next(v for k, v in meanings if k == "shape")
        skill_ids = [v for k, v in meanings if k == "skill"]
        process = [s for s in skill_ids if vocab.skills[s][1].kind == "process"]
        checks = [s for s in skill_ids if vocab.skills[s][1].kind == "check"]
        ships = [s for s in skill_ids if vocab.skills[s][1].kind == "ship"]
        if process:
            if process not in req.feature_groups:
                req.feature_groups.append(process)
                req.notes.append(f"{words!r} asks for one of {', '.join(process)}")
        elif checks:
            if any(s in returned_skills for s in checks) and not (
                    occ.phrase == ("return",) and not _returned_word(tokens, occ.start)):
                req.returned = True
            for s in checks:
                if s not in returned_skills and s not in req.check_skills:
                    req.check_skills.append(s)
        if ships and _verb_position(tokens, occ) and not req.ship:
            req.ship = True
            req.ship_skill = ships[0]
            req.notes.append(f"{words!r} asks to ship the product ({ships[0]})")
    if req.material is None:
        req.unknown_material = _unknown_material(tokens, vocab)
    return req


def _unknown_material(tokens: list[str], vocab: _Vocabulary) -> str | None:
    """A material-like word the plant does not know ("titanium", "copper sheet")."""
    shapes = {stem(s) for s in GENERIC_SHAPES} | {stem(s) for s in vocab.plant.shapes}
    for i, tok in enumerate(tokens):
        if tok in _PUNCT:
            continue
        if stem(tok) in vocab.known_stems and tok not in GENERIC_MATERIALS:
            continue
        if tok in GENERIC_MATERIALS or (tok.endswith("ium") and len(tok) > 5):
            return tok
        nxt = tokens[i + 1] if i + 1 < len(tokens) else None
        if (nxt is not None and stem(nxt) in shapes and tok.isalpha() and len(tok) >= 3
                and tok not in _MODIFIERS and tok not in _DETERMINERS
                and tok not in NEGATIONS and not tok.endswith(("ed", "ing", "al", "ar", "ly"))):
            return tok
    return None
