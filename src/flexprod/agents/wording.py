"""Generic English for reading task texts: clauses, background sentences, negation, stems.

Nothing here belongs to one plant: the plant's own words (skills, materials, shapes) come from
the twin and are matched in :mod:`flexprod.agents.task`. This module only knows how customers
write English: which clause of a text is the request and which is small talk or history
("We had problems with laser parts last week, but this order only needs a drilled steel
sheet"), what negates a mention ("no paint", "don't polish it"), which generic engineering
materials and manufacturing operations exist (so that "a titanium sheet" or "weld two sheets"
can be refused by name when the twin has no such word), and a light stemmer.
"""

from __future__ import annotations

import re
from collections.abc import Set as AbstractSet
from dataclasses import dataclass

from flexprod.model.order import MAX_QUANTITY

__all__ = [
    "CLAUSE_BREAKS",
    "DETERMINERS",
    "GENERIC_COLOURS",
    "GENERIC_MATERIALS",
    "CHECK_WORDS",
    "COMMON_OPERATIONS",
    "GENERIC_OPERATIONS",
    "GENERIC_SHAPES",
    "IDENTIFIER",
    "MODIFIER_WORDS",
    "SOLID_SHAPES",
    "MATERIAL_TAILS",
    "NEGATIONS",
    "PRODUCT_MODIFIERS",
    "PUNCT",
    "STOPWORDS",
    "NUMBER_WORDS",
    "PER_UNITS",
    "UNITS",
    "URL_PATTERN",
    "Clause",
    "clauses",
    "foreign_language",
    "is_numeral",
    "number_value",
    "unit_of",
    "negated",
    "phrase",
    "phrase_spans",
    "stem",
    "tokenize",
]

#: a scheme is short: unbounded, "a-a-a-…" would be scanned to its end from every letter
_URL = re.compile(r"\b[a-z][a-z0-9+.-]{0,31}://\S+", re.IGNORECASE)
#: what a URL in a task looks like (removed before reading)
URL_PATTERN = _URL
#: an identifier: letters joined by "-" or "_" to a part with a digit ("cnc_1", "wp-steel-3",
#: "robot_7b"); one token, never a number ("cnc_1" is not the number 1)
IDENTIFIER = r"[a-z][a-z0-9]*(?:[-_][a-z0-9]+)*?[-_][a-z]*\d[a-z0-9]*(?:[-_][a-z0-9]+)*"
#: an identifier begins a word: without this, a long run such as "a-a-a-…" is tried again
#: from every letter in it (quadratic in the task's length)
_WORD_START = r"(?<![a-z0-9_-])"
#: a minus sign that begins a number ("-3"), not one between two words or numbers ("5-8")
_SIGN = r"(?:(?<![a-z0-9.])-)?"
_TOKEN = re.compile(_WORD_START + IDENTIFIER + "|" + _SIGN + r"\d+/\d+|" + _SIGN + r"\d+(?:\.\d+)?"
                    r"|[a-z0-9]+|[.,;:!?()%]")
PUNCT = frozenset(".,;:!?()")
_TIMES_COUNT = re.compile(r"\bx(\d+)\b")
_INCH_MARK = re.compile(r"(\d)\s*(?:\"|''|″|”)")
#: the diameter sign, as drawings write a hole or a bore: "Ø8", "⌀ 6.5 mm" (lower-cased Ø)
_DIAMETER_SIGN = re.compile(
    r"[ø⌀∅]\s*(\d+(?:[.,]\d+)?)(\s*(?:mm|cm|um|inch|inches|millimet\w*|centimet\w*|"
    r"in(?!\s+(?:a|an|the|this|that|our|my|your|it)\b))\b)?")  # "Ø8 in a sheet": no inches
#: two sizes of one product ("1200 x 400 mm", "600mm x 300mm", "800 by 400 mm")
_SIZES = re.compile(r"\b(\d+(?:\.\d+)?)\s*(mm|cm|m|in|inch|inches|ft)?\s*(?:x|×|by)\s*"
                    r"(\d+(?:\.\d+)?)\s*(mm|cm|m|in|inch|inches|ft)\b")
#: a rate written with a slash ("0.2 mm/rev", "50 mm/s"), which the tokens would lose
_PER_SLASH = re.compile(r"\b(mm|cm|m|um|in)\s*/\s*(?=[a-z])", re.IGNORECASE)
_DECIMAL_COMMA = re.compile(r"(\d),(\d+)(?=\s*(?:mm|cm|m|um|in|inch|inches|s|min|%)\b)")

#: words that negate what follows them within a clause
NEGATIONS = frozenset({"no", "not", "without", "never", "nor", "don", "doesn", "dont", "except",
                       "none", "neither", "avoid", "omit", "skip"})
#: words that cancel a negation before them ("don't forget to drill")
_NEGATION_CANCELS = frozenset({"forget", "fail", "hesitate"})
#: words that end the scope of a negation
CLAUSE_BREAKS = frozenset({"and", "but", "then", "also", "with", "plus", "just", "only"}) | PUNCT
#: sentence ends and contrast words: where one clause of a text ends and the next begins
_SENTENCE_END = frozenset(".;:!?()")
_CONTRAST = frozenset({"but", "however", "although", "though", "whereas", "while", "yet"})
#: time words that place a clause in the past ("last week", "yesterday")
_PAST_TIME = frozenset({"yesterday", "ago", "previously", "earlier", "formerly", "recently",
                        "past"})
_LAST_WHAT = frozenset({"week", "month", "year", "time", "order", "batch", "delivery",
                        "shipment", "night", "quarter", "season", "visit", "meeting", "monday",
                        "tuesday", "wednesday", "thursday", "friday", "saturday", "sunday"})
#: past forms of be/have/do and of a few reporting verbs: a narrative, not a request
_PAST_AUX = frozenset({"had", "was", "were", "did", "met", "used", "moved", "arrived",
                       "happened", "went", "wrote", "saw", "told"})
_PRONOUNS = frozenset({"i", "we", "you", "he", "she", "they", "my", "our", "someone"})
#: words that make a clause a request whatever its tense
_REQUEST = frozenset({"please", "need", "needs", "want", "wants", "require", "requires",
                      "should", "must", "shall", "like", "could", "would", "let",
                      "make", "produce", "give", "ensure"})
#: "this order only needs ...": an exclusive request overrides what came before it
_EXCLUSIVE = frozenset({"only", "just", "solely", "merely"})
_NEEDS = frozenset({"need", "needs", "want", "wants", "require", "requires", "ask", "asks",
                    "is", "are", "be"})

DETERMINERS = frozenset({"a", "an", "the", "this", "that", "these", "those", "our", "my",
                         "your", "its", "their", "his", "her", "some", "any"})

#: generic English words that carry no production meaning (for words read from descriptions)
STOPWORDS = DETERMINERS | NEGATIONS | frozenset({
    "and", "or", "but", "then", "also", "with", "plus", "into", "onto", "from", "for", "of",
    "on", "in", "at", "to", "by", "as", "such", "so", "that", "which", "who", "whom", "what",
    "it", "them", "they", "we", "you", "i", "he", "she", "is", "are", "be", "been", "being",
    "was", "were", "has", "have", "had", "do", "does", "did", "can", "could", "will", "would",
    "should", "must", "may", "might", "shall", "make", "makes", "made", "produce", "product",
    "products", "workpiece", "workpieces", "material", "materials", "part", "parts", "piece",
    "pieces", "item", "items", "example", "instance", "e", "g", "eg", "ie", "whole", "entire",
    "all", "each", "every", "both", "either", "other", "another", "same", "more", "most",
    "less", "least", "very", "much", "many", "few", "one", "two", "three", "first", "second",
    "last", "final", "new", "old", "good", "well", "way", "ways", "thing", "things", "use",
    "used", "using", "get", "gets", "put", "puts", "take", "takes", "give", "gives", "set",
    "sets", "let", "lets", "need", "needs", "want", "wants", "like", "please", "here", "there",
    "where", "when", "how", "why", "up", "down", "out", "off", "over", "under", "through",
    "about", "after", "before", "between", "while", "than", "too", "again", "further", "own",
    "desired", "given", "certain", "specific", "module", "machine", "modules", "machines",
    "plant", "production", "area", "process", "step", "steps", "task", "order",
})

#: words that describe a product in front of its noun ("a new red steel sheet")
PRODUCT_MODIFIERS = frozenset({
    "new", "small", "large", "big", "thin", "thick", "round", "square", "flat", "rectangular",
    "simple", "single", "raw", "plain", "old", "another", "one", "two", "three", "customer",
    "red", "blue", "green", "yellow", "black", "white", "grey", "gray", "orange", "purple",
    "same", "other", "second", "first", "returned", "faulty", "name", "each", "every",
    "spare", "finished", "nice", "good", "shiny", "smooth", "sample", "test",
})

#: adjectives customers put before a product or a pattern ("a simple pattern", "a new sheet")
MODIFIER_WORDS = frozenset({
    "new", "small", "large", "big", "thin", "thick", "round", "square", "flat", "simple",
    "single", "nice", "good", "fancy", "custom", "company", "painted", "engraved", "printed",
    "laser", "our", "their", "same", "other", "different", "little", "decorative",
})

#: generic engineering materials, to recognise a material the plant does not have
GENERIC_MATERIALS = frozenset({
    "titanium", "copper", "brass", "bronze", "iron", "glass", "ceramic", "ceramics", "carbon",
    "rubber", "leather", "paper", "cardboard", "gold", "silver", "zinc", "nickel", "tin",
    "lead", "magnesium", "chrome", "chromium", "concrete", "stone", "marble", "granite",
    "foam", "fabric", "cotton", "textile", "cork", "bamboo", "fiberglass", "fibreglass",
    "kevlar", "graphite", "tungsten", "platinum", "cobalt", "porcelain", "wax", "felt",
    "composite", "resin", "epoxy", "nylon", "silicone", "teflon", "ptfe", "pvc",
})
#: second words of a two-word material name ("carbon fibre")
MATERIAL_TAILS = frozenset({"fibre", "fiber", "composite", "alloy", "reinforced", "glass"})
#: generic shape nouns: the word before one of these is usually a material
GENERIC_SHAPES = frozenset({"sheet", "plate", "board", "panel", "block", "bar", "rod", "tube",
                            "disc", "disk", "nameplate", "sign", "blank", "piece", "workpiece",
                            "gear", "bracket"})
#: shapes that are not flat stock: asked for where a plant has no such shape, they are refused
SOLID_SHAPES = frozenset({"tube", "tubes", "rod", "rods", "bar", "bars", "cube", "cubes",
                          "block", "blocks", "disc", "discs", "disk", "disks", "gear", "gears",
                          "bracket", "brackets", "pipe", "pipes", "cylinder", "cylinders",
                          "ring", "rings", "sphere", "spheres", "ball", "balls"})
#: generic manufacturing operations, to refuse one the plant's twin does not name. A twin
#: word always wins over these (a plant with a welding skill keyword "weld" welds).
GENERIC_OPERATIONS: tuple[str, ...] = (
    "3d print", "3d printed", "3d printing", "additive manufacturing", "weld", "welding",
    "laser cut", "laser cutting", "water jet", "waterjet", "plasma cut",
    "solder", "soldering", "braze", "brazing", "bend", "bent", "bending", "fold", "folding",
    "cast", "casting", "forge", "forging", "glue", "gluing", "rivet", "riveting", "assemble",
    "sew", "sewing", "knit", "weave", "mould", "mold", "molding", "moulding",
    "injection mould", "injection mold", "extrude", "extrusion", "anodize", "anodise",
    "anodizing", "anodising", "galvanize", "galvanise", "galvanizing", "sandblast",
    "heat treat", "heat treatment", "harden", "hardening", "laminate", "crimp", "thread",
    "tap a thread", "weld together", "powder coat", "electroplate", "chrome plate",
    "countersink", "countersunk", "countersinking", "counterbore", "counterbored",
    "chamfer", "chamfered", "chamfering", "deburr", "deburred", "deburring", "ream",
    "reamed", "reaming", "knurl", "knurled", "knurling", "bevel", "bevelled", "beveled",
    "threaded", "tapped hole", "x-ray", "x-rayed", "xray", "wash", "washed", "washing",
    "flying probe", "ultrasonic", "sterilize", "sterilise",
)
#: what many plants do, in the words customers use, one family per line: asked of a plant
#: whose twin has no word of the family, it is an operation the plant lacks (refused, never
#: dropped); a family the twin has a word of is the twin's to read
COMMON_OPERATIONS: tuple[tuple[str, ...], ...] = (
    ("paint", "painted", "painting", "coat", "coated", "coating", "lacquer", "lacquered",
     "varnish", "varnished", "spray", "sprayed"),
    ("polish", "polished", "polishing", "buff", "buffed"),
    ("engrave", "engraved", "engraving", "etch", "etched", "laser", "lasered"),
    ("print", "printed", "printing", "stamp", "stamped", "emboss", "embossed"),
    ("mill", "milled", "milling"),
    ("cut", "saw", "sawn", "sawed"),
    ("drill", "drilled", "drilling", "hole", "holes", "bore", "bored", "boring", "punch",
     "punched"),
    ("grind", "grinding", "sand", "sanded", "sanding"),
    ("ship", "shipped", "shipping", "dispatch", "dispatched", "to the customer", "van",
     "truck", "lorry", "courier"),
)
#: words for checking in general: asked of a plant without any check, refused; ruled out
#: ("do not inspect it") where the plant's rules require a check, refused as a rule left out
CHECK_WORDS: tuple[str, ...] = ("inspect", "inspected", "inspection", "inspecting", "test",
                                "tested", "testing", "quality test", "quality check",
                                "quality control", "quality")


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
    """Lower-case words and clause punctuation, URLs removed. A number keeps its sign ("-3"
    must not read as 3) and an identifier is one token ("cnc_1" must not read as 1)."""
    low = _URL.sub(" ", text.lower()).replace("µ", "u").replace("μ", "u")
    low = low.replace("\u2212", "-")  # the minus sign
    low = _INCH_MARK.sub(r"\1 inch ", low)  # 1/2" is half an inch
    low = low.replace("&", " and ").replace("+", " and ")
    low = _TIMES_COUNT.sub(r"x \1", low)  # "x2" is "x 2"
    low = _DIAMETER_SIGN.sub(_diameter, low)
    low = _PER_SLASH.sub(r"\1 per ", low)
    low = _SIZES.sub(_sizes, low)
    low = _DECIMAL_COMMA.sub(r"\1.\2", low)  # 8,5 mm is 8.5 mm
    return _TOKEN.findall(low)


def _diameter(m: re.Match[str]) -> str:
    """"Ø8" is a diameter of 8 mm: a drawing's sizes without a unit are millimetres
    (ISO 129-1); a unit written after it stays."""
    return f" diameter {m.group(1)} {(m.group(2) or 'mm').strip()} "


def _sizes(m: re.Match[str]) -> str:
    """"1200 x 400 mm" is 1200 mm long and 400 mm wide; "3 x 8 mm" stays three of 8 mm (a
    count: no unit after the first number, and no more than an order's quantity)."""
    first, unit = m.group(1), m.group(2)
    if unit is None and float(first) <= MAX_QUANTITY:
        return m.group(0)
    unit = unit or m.group(4)
    return f" {first} {unit} long and {m.group(3)} {m.group(4)} wide "


def phrase_spans(stems: list[str], key: tuple[str, ...]) -> list[tuple[int, int]]:
    """Where the phrase ``key`` (stems) occurs in ``stems``: (start, end) of each."""
    n = len(key)
    if n == 0:
        return []
    return [(i, i + n) for i in range(len(stems) - n + 1) if tuple(stems[i:i + n]) == key]


def phrase(text: str) -> tuple[str, ...]:
    """The stems of a phrase of the twin (``painted_pattern`` reads as two words)."""
    return tuple(stem(t) for t in tokenize(text.replace("_", " ")) if t not in PUNCT)


#: the first half of a contraction with "n't" ("isn't" reads as ``isn``, ``t``)
_NOT_CONTRACTED = frozenset({"don", "doesn", "didn", "isn", "aren", "wasn", "weren", "won",
                             "can", "couldn", "shouldn", "wouldn", "mustn"})
#: "anything but steel", "any material but wood": a "but" that rules out what follows
_ANY_BUT = frozenset({"any", "anything", "everything", "all", "material", "materials"})
#: two words that rule out what follows ("instead of steel", "rather than wood")
_RULE_OUT_PAIRS = frozenset({("instead", "of"), ("rather", "than"), ("other", "than")})


def negated(tokens: list[str], start: int) -> bool:
    """Whether a mention at ``start`` is negated by a word shortly before it in its clause
    ("no hole", "isn't painted", "anything but steel", "instead of steel")."""
    for j in range(start - 1, max(-1, start - 5), -1):
        tok = tokens[j]
        if tok == "with" and j > 0 and tokens[j - 1] in ("not", "no", "nor"):
            return True  # "not with a pattern"
        if tok in _LEAVING_OUT and _is_negation(tokens, j - 1):
            return False  # "do not skip the inspection", "never without it": asked for
        if j > 0 and (tokens[j - 1], tok) in _RULE_OUT_PAIRS:
            return True
        if tok == "but" and j > 0 and (tokens[j - 1] in _ANY_BUT or j > 1
                                       and tokens[j - 2] in ("any", "every")):
            return True  # "anything but steel", "any colour but black"
        if tok in CLAUSE_BREAKS:
            return False
        if tok in _NEGATION_CANCELS:
            return False
        if tok in NEGATIONS or (tok == "t" and j > 0 and tokens[j - 1] in _NOT_CONTRACTED):
            return True
    return False


#: negations that mean leaving something out: negated themselves, they ask for it
_LEAVING_OUT = frozenset({"without", "skip", "omit", "avoid"})


def _is_negation(tokens: list[str], j: int) -> bool:
    """Whether ``tokens[j]`` (or the two before it) negates: "not", "never", "don't"."""
    return any(k >= 0 and (tokens[k] in ("not", "no", "never", "nor")
                           or tokens[k] == "t" and k > 0 and tokens[k - 1] in _NOT_CONTRACTED)
               for k in (j, j - 1))


@dataclass(frozen=True)
class Clause:
    """A stretch of the task text ``tokens[start:end]`` and how it reads."""

    start: int
    end: int
    #: history or small talk ("we had problems with laser parts last week"): no request
    background: bool
    #: background only by a past verb form, with no time word ("a sheet that was drilled"):
    #: may still describe the product when no other clause asks for anything
    narrative: bool
    #: "this order only needs ...": overrides the requests of the clauses before it
    exclusive: bool


def _background(words: list[str], mentions: AbstractSet[int] = frozenset()) -> str | None:
    """``"time"`` (a past-time word), ``"past"`` (a past verb form) or ``None`` (a request).
    A past form that is a request of the plant's ("saw" for a plant that saws: one of
    ``mentions``) is no narrative."""
    if any(w in _REQUEST for w in words):
        return None
    for i, w in enumerate(words):
        if w in _PAST_TIME or (w == "last" and i + 1 < len(words)
                               and words[i + 1] in _LAST_WHAT):
            return "time"
    if len(words) > 1 and words[0] in _PRONOUNS and words[1].endswith("ed"):
        return "past"  # "I polished my shoes today": the speaker's own story
    return "past" if any(w in _PAST_AUX and n not in mentions for n, w in enumerate(words)) \
        else None


def _is_exclusive(words: list[str], mentions: set[int]) -> bool:
    """ "this order only needs ...", "so please only drill ...": not "and just polish it"."""
    if words and words[0] in ("and", "then", "also", "plus"):
        return False
    for i, w in enumerate(words):
        if w in _EXCLUSIVE:
            near = words[max(0, i - 2):i] + words[i + 1:i + 3]
            if any(n in _NEEDS for n in near):
                return True
            if w == "only" and (i + 1 in mentions or i + 2 in mentions):
                return True
    return False


def clauses(tokens: list[str], mentions: set[int] | frozenset[int] = frozenset()
            ) -> list[Clause]:
    """Split a task into clauses at sentence ends, commas and contrast words; ``mentions``
    are the positions where a request of the plant's vocabulary begins."""
    bounds: list[tuple[int, int]] = []
    start = 0
    for i, tok in enumerate(tokens):
        if tok in _SENTENCE_END or tok == ",":
            bounds.append((start, i + 1))
            start = i + 1
        elif tok in _CONTRAST and i > start:
            bounds.append((start, i))
            start = i
    if start < len(tokens):
        bounds.append((start, len(tokens)))
    out = []
    for s, e in bounds:
        idx = [i for i in range(s, e) if tokens[i] not in PUNCT]
        words = [tokens[i] for i in idx]
        local = {n for n, i in enumerate(idx) if i in mentions}
        why = _background(words, local)
        if why is None and tokens[e - 1] == ")" and not any(w in _REQUEST for w in words):
            why = "time"  # "(the painted ones are in slot B8)": an aside
        out.append(Clause(s, e, why is not None, why == "past", _is_exclusive(words, local)))
    return out


#: number words a customer writes for a count ("two sheets", "a dozen")
NUMBER_WORDS: dict[str, int] = {
    "one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8,
    "nine": 9, "ten": 10, "eleven": 11, "twelve": 12, "dozen": 12, "pair": 2, "couple": 2,
    "both": 2,
}

#: unit words -> (dimension, factor to the dimension's base: mm, s, 1/min, %)
UNITS: dict[str, tuple[str, float]] = {
    "mm": ("length", 1.0), "millimeter": ("length", 1.0), "millimetre": ("length", 1.0),
    "millimeters": ("length", 1.0), "millimetres": ("length", 1.0),
    "cm": ("length", 10.0), "centimeter": ("length", 10.0), "centimetre": ("length", 10.0),
    "centimeters": ("length", 10.0), "centimetres": ("length", 10.0),
    "m": ("length", 1000.0), "meter": ("length", 1000.0), "metre": ("length", 1000.0),
    "meters": ("length", 1000.0), "metres": ("length", 1000.0),
    "in": ("length", 25.4), "inch": ("length", 25.4), "inches": ("length", 25.4),
    "ft": ("length", 304.8), "foot": ("length", 304.8), "feet": ("length", 304.8),
    "um": ("length", 0.001), "micron": ("length", 0.001), "microns": ("length", 0.001),
    "micrometer": ("length", 0.001), "micrometre": ("length", 0.001),
    "micrometers": ("length", 0.001), "micrometres": ("length", 0.001),
    "s": ("time", 1.0), "sec": ("time", 1.0), "secs": ("time", 1.0), "second": ("time", 1.0),
    "seconds": ("time", 1.0), "min": ("time", 60.0), "mins": ("time", 60.0),
    "minute": ("time", 60.0), "minutes": ("time", 60.0), "h": ("time", 3600.0),
    "hour": ("time", 3600.0), "hours": ("time", 3600.0),
    "rpm": ("rate", 1.0), "%": ("ratio", 1.0), "percent": ("ratio", 1.0),
    "pct": ("ratio", 1.0),
    "c": ("temperature", 1.0), "celsius": ("temperature", 1.0), "degc": ("temperature", 1.0),
}
#: how the twin writes a parameter's unit -> (dimension, factor)
_PARAM_UNITS: dict[str, tuple[str, float]] = {
    "mm": ("length", 1.0), "cm": ("length", 10.0), "m": ("length", 1000.0),
    "um": ("length", 0.001), "µm": ("length", 0.001), "in": ("length", 25.4),
    "s": ("time", 1.0), "min": ("time", 60.0), "h": ("time", 3600.0),
    "1/min": ("rate", 1.0), "rpm": ("rate", 1.0), "%": ("ratio", 1.0),
    "c": ("temperature", 1.0), "°c": ("temperature", 1.0), "degc": ("temperature", 1.0),
    "celsius": ("temperature", 1.0),
}


#: what a rate is per ("0.2 mm/rev", "mm per tooth", "mm/min") -> its one name
PER_UNITS: dict[str, str] = {
    "rev": "rev", "revs": "rev", "revolution": "rev", "revolutions": "rev", "r": "rev",
    "tooth": "tooth", "teeth": "tooth", "min": "min", "minute": "min", "s": "s", "sec": "s",
    "second": "s",
}


def unit_of(unit: str | None) -> tuple[str, float] | None:
    """The dimension and factor of a parameter's unit as the twin writes it (``None``: no
    unit this reader can convert to). A rate is its unit's dimension per what it is per:
    ``mm/rev`` is ``("length/rev", 1.0)``."""
    if unit is None:
        return None
    low = unit.strip().lower()
    if low in _PARAM_UNITS:
        return _PARAM_UNITS[low]
    top, _, per = low.partition("/")
    if top in _PARAM_UNITS and per.strip() in PER_UNITS:
        dim, factor = _PARAM_UNITS[top]
        return f"{dim}/{PER_UNITS[per.strip()]}", factor
    return None


def is_numeral(token: str) -> bool:
    """Whether a token is written in digits (``"8"``, ``"-3"``, ``"1/4"``; not ``"cnc_1"``),
    as :func:`tokenize` makes them."""
    return token.removeprefix("-")[:1].isdigit()  # an identifier begins with a letter


def number_value(token: str) -> float | None:
    """``"8"`` → 8, ``"-3"`` → -3, ``"2.5"`` → 2.5, ``"two"`` → 2; ``None`` for anything
    else (an identifier such as ``"cnc_1"`` among it)."""
    if token in NUMBER_WORDS:
        return float(NUMBER_WORDS[token])
    if not is_numeral(token):
        return None
    try:
        if "/" in token:  # "1/4 inch"
            num, den = token.split("/", 1)
            return float(num) / float(den) if float(den) else None
        return float(token)
    except ValueError:
        return None


#: common colour words, to refuse one the twin's colour parameters do not offer
GENERIC_COLOURS = frozenset({
    "red", "blue", "green", "yellow", "black", "white", "grey", "gray", "orange", "purple",
    "violet", "pink", "brown", "cyan", "magenta", "turquoise", "beige", "navy", "maroon",
    "crimson", "teal", "olive", "lime", "indigo", "silver", "gold", "golden", "bronze",
    "ivory", "scarlet", "burgundy", "azure", "charcoal", "aqua", "khaki", "lavender", "lilac",
    "mauve", "amber", "ochre",
})
#: words that ask for a shade of a colour ("dark red"), which no colour parameter offers
SHADE_WORDS = frozenset({"dark", "light", "pale", "bright", "deep", "neon", "pastel",
                         "metallic"})

#: frequent function words of languages customers write in, to say which one a task is in
_LANGUAGE_WORDS: dict[str, frozenset[str]] = {
    "English": frozenset({"the", "a", "an", "and", "with", "of", "to", "in", "into", "on",
                          "it", "please", "is", "for", "from", "make", "produce", "sheet"}),
    "German": frozenset({"ein", "eine", "einen", "einem", "einer", "der", "die", "das", "und",
                         "mit", "bitte", "ist", "auf", "aus", "den", "dem", "ich", "wir",
                         "loch", "bohre", "bohren", "fertige", "herstellen", "stahl"}),
    "French": frozenset({"le", "la", "les", "une", "des", "et", "avec", "dans", "pour",
                         "sur", "est", "trou", "percer", "fabriquer", "plaque", "acier"}),
    "Spanish": frozenset({"el", "los", "las", "una", "unos", "y", "con", "por", "favor",
                          "para", "es", "agujero", "chapa", "acero", "hacer", "taladrar"}),
    "Italian": frozenset({"il", "lo", "gli", "uno", "di", "che", "con", "per", "foro",
                          "lamiera", "acciaio", "fare", "forare"}),
    "Dutch": frozenset({"een", "het", "en", "met", "van", "voor", "gat", "plaat", "staal",
                        "boor", "maken"}),
}


def foreign_language(text: str) -> str | None:
    """The language a task seems to be written in when it is not English, else ``None``."""
    letters = [c for c in text if c.isalpha()]
    if letters and sum(1 for c in letters if c.isascii() or c in "äöüßéèêàçñíóúâîôû") \
            < len(letters) / 2:
        return "a language other than English (a script the built-in reader does not read)"
    words = re.findall(r"[a-zäöüßéèêàçñíóúâîôû]+", text.lower())
    counts = {lang: sum(1 for w in words if w in vocab) for lang, vocab in
              _LANGUAGE_WORDS.items()}
    english = counts.pop("English")
    lang, best = max(counts.items(), key=lambda kv: kv[1])
    if best >= 2 and best > english:
        return lang
    return None
