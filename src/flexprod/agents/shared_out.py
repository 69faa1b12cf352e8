"""Products shared out of one count: "two steel sheets, one painted red and one painted blue".

A person reads that as two products, each the head ("a steel sheet") with its own detail;
the keyword reader reads one product per noun phrase. So the task is spelled out before it
is read: "a steel sheet painted red and a steel sheet painted blue". The same for a list of
colours before one product ("a red and a blue painted steel sheet"), and for what two
products both get ("drill a steel sheet and an aluminium sheet, both painted red": each is
drilled and painted).

Only where the reading is sure: the parts add up to the count ("the other", "the rest" take
what is left) and the head names a product before any preposition ("two holes in a steel
sheet, one 5 mm and one 8 mm" are two holes of one sheet, not two sheets). Otherwise the text
stays as it is, and the reader refuses what it cannot tell apart.
"""

from __future__ import annotations

import re

from flexprod.agents.task_details import PRODUCT_NOUNS
from flexprod.agents.wording import GENERIC_COLOURS, GENERIC_SHAPES, NUMBER_WORDS, stem
from flexprod.model import PlantDescription
from flexprod.model.skills import order_parameters

__all__ = ["spelled_out"]

_PREPOSITIONS = frozenset({"with", "in", "into", "on", "of", "for", "from", "at", "to",
                           "that", "which"})
_COUNT = r"\d+|" + "|".join(w for w, n in NUMBER_WORDS.items() if 2 <= n <= 12
                            and w not in ("both", "pair", "couple", "dozen"))
#: the words that begin one part: how many of the count it takes
_ONE = (r"one|another|the\s+other|the\s+first|the\s+second|the\s+third|the\s+fourth|"
        r"the\s+last")
_REST = r"the\s+rest|the\s+others|the\s+remaining(?:\s+ones)?|the\s+other\s+ones"
_LEAD = rf"(?:{_REST}|{_ONE}|{_COUNT})"
_SHARED = re.compile(
    rf"\b(?P<count>{_COUNT})\s+(?P<head>[a-z][^,;:.!?()]*?)\s*(?P<sep>,|:|;|\(|\s[-–—]\s)"
    rf"\s*(?P<parts>{_LEAD}\b[^.;!?()]*)(?P<close>\))?", re.IGNORECASE)
_SPLIT = re.compile(rf"\s*(?:,\s*(?:and\s+)?|\s+and\s+)(?={_LEAD}\b)", re.IGNORECASE)
_PART = re.compile(
    rf"(?P<lead>{_REST}|{_ONE}|{_COUNT})\b(?:\s+ones?\b)?(?:\s+of\s+them\b)?"
    r"(?:\s+(?:should\s+be|is|are|to\s+be|be|gets?|in)\b)?\s*(?P<desc>.*)", re.IGNORECASE)
#: a detail after the parts that every product has ("…, both with a hole")
_COMMON = re.compile(r",?\s*(?:and\s+)?\b(?:both|each|all)(?:\s+of\s+them)?\s+(?P<desc>.+)$",
                     re.IGNORECASE)
#: what follows the parts and belongs to every product ("…, and store them in B1")
_AFTER = re.compile(r",?\s*(?:and\s+)?(?:then\s+)?\b(?:store|ship|deliver|send|put|place|"
                    r"bring|return|please|test|inspect|check)\b", re.IGNORECASE)
#: words after the parts that give something to every product ("…, with a hole in each",
#: "drill them"): spelled out, only the last part would get it
_FOR_ALL = re.compile(r"\b(?:each|both|all|them|these|those|every)\b", re.IGNORECASE)
#: two products, then what both get: "drill a steel sheet and an aluminium sheet, both
#: painted red" (the sentence's verb and its end go to each)
_BOTH = re.compile(r"(?P<first>[^.;!?]+?)\s+and\s+(?P<second>[^,.;!?]+?)\s*,\s*(?:and\s+)?"
                   r"(?:both|each|all)(?:\s+of\s+them)?\s+(?P<desc>[^.;!?]+)", re.IGNORECASE)


def spelled_out(text: str, plant: PlantDescription) -> str | None:
    """``text`` with each shared-out count written as one product per part, or ``None``
    when it has none (or none the reading is sure of)."""
    if len(text) > 2000:  # a catalogue, not an order of a few products (and the pattern
        return None       # is quadratic in count words)
    nouns = _product_nouns(plant)
    out = _SHARED.sub(lambda m: _shared(m, nouns) or m.group(0), text)
    out = _BOTH.sub(lambda m: _both(m, nouns) or m.group(0), out)
    out = _listed_values(out, nouns, _value_words(plant))
    return out if out != text else None


def _shared(m: re.Match[str], nouns: set[str]) -> str | None:
    count = _number(m.group("count"))
    head = m.group("head").strip()
    if count is None or not _names_product(head, nouns):
        return None
    parts_text, after = m.group("parts"), ""
    cut = _AFTER.search(parts_text)
    if cut is not None:
        parts_text, after = parts_text[:cut.start()], parts_text[cut.start():]
    common = _COMMON.search(parts_text)
    if common is not None:
        parts_text = parts_text[:common.start()]
    later = m.string[m.end():]
    own = re.sub(r"\bof\s+them\b", " ", parts_text, flags=re.IGNORECASE)  # "one of them"
    if _FOR_ALL.search(own) or _FOR_ALL.search(after) or _FOR_ALL.search(later):
        return None  # a detail for every product the spelled-out text would give one
    parts = [_PART.fullmatch(p.strip()) for p in _SPLIT.split(parts_text.strip())]
    if len(parts) < 2 or any(p is None or not p.group("desc").strip() for p in parts):
        return None
    shares = _shares([p.group("lead") for p in parts if p], count)
    if shares is None:
        return None
    one = _singular(head, nouns)
    products = [f"{_article(one)} {one}" if n == 1 else f"{n} {head}" for n in shares]
    each = f" {common.group('desc').strip()}" if common is not None else ""
    spelled = " and ".join(f"{what} {p.group('desc').strip()}{each}"
                           for what, p in zip(products, parts, strict=True) if p)
    close = ")" if m.group("close") and m.group("sep") != "(" else ""
    return spelled + close + after


def _both(m: re.Match[str], nouns: set[str]) -> str | None:
    """"drill a steel sheet and an aluminium sheet, both painted red": "drill a steel sheet
    painted red and drill an aluminium sheet painted red"."""
    first, second, desc = m.group("first").strip(), m.group("second").strip(), \
        m.group("desc").strip()
    words = first.split()
    start = next((i for i, w in enumerate(words) if w.lower() in ("a", "an", "one", "the")),
                 None)
    if start is None or not _names_product(" ".join(words[start:]), nouns) \
            or not _names_product(second, nouns) or " and " in f" {first} ":
        return None
    verb = " ".join(words[:start])
    second = f"{verb} {second}" if verb and not second.lower().startswith(verb.lower()) \
        else second
    return f"{first} {desc} and {second} {desc}"


def _shares(leads: list[str], count: int) -> list[int] | None:
    """How many each part takes, when they add up to ``count``."""
    fixed = [None if re.fullmatch(_REST, lead, re.IGNORECASE) else
             1 if re.fullmatch(_ONE, lead, re.IGNORECASE) else _number(lead) for lead in leads]
    rest = [i for i, n in enumerate(fixed) if n is None]
    left = count - sum(n for n in fixed if n is not None)
    if len(rest) > 1 or (rest and rest[0] != len(fixed) - 1):
        return None
    if rest:
        if left < 1:
            return None
        fixed[rest[0]] = left
    elif left != 0:
        return None
    return [int(n) for n in fixed if n is not None]


def _listed_values(text: str, nouns: set[str], values: set[str]) -> str:
    """"a red and a blue painted steel sheet": one product per value."""
    word = "|".join(sorted((re.escape(v) for v in values), key=len, reverse=True))
    listed = re.compile(
        rf"\b(?P<values>(?:a|an|one)\s+(?:{word})(?:\s*(?:,|and|,\s*and)\s*(?:a|an|one)\s+"
        rf"(?:{word}))+)\s+(?P<rest>[a-z][^,;:.!?()]*)", re.IGNORECASE)

    def spell(m: re.Match[str]) -> str:
        rest = m.group("rest").strip()
        if not _names_product(rest, nouns):
            return m.group(0)
        named = re.findall(rf"\b(?:a|an|one)\s+({word})\b", m.group("values"), re.IGNORECASE)
        return " and ".join(f"{_article(v)} {v} {rest}" for v in named)

    return listed.sub(spell, text)


def _names_product(phrase: str, nouns: set[str]) -> bool:
    """Whether the words before the phrase's first preposition name a product."""
    for word in re.findall(r"[a-z_]+", phrase.lower()):
        if word in _PREPOSITIONS:
            return False
        if stem(word) in nouns:
            return True
    return False


def _singular(head: str, nouns: set[str]) -> str:
    def one(m: re.Match[str]) -> str:
        w = m.group(0)
        if stem(w) in nouns and w.lower() != stem(w):
            for cut in ("es", "s"):
                if w.lower().endswith(cut) and stem(w[:-len(cut)]) == stem(w):
                    return w[:-len(cut)]
        return w
    return re.sub(r"[A-Za-z]+", one, head)


def _article(phrase: str) -> str:
    return "an" if phrase[:1].lower() in "aeiou" else "a"


def _number(word: str) -> int | None:
    low = word.lower()
    if low.isdigit():
        return int(low)
    return NUMBER_WORDS.get(low)


def _product_nouns(plant: PlantDescription) -> set[str]:
    words = {*plant.shapes, *GENERIC_SHAPES, *PRODUCT_NOUNS, *plant.material_words}
    return {stem(w) for w in words}


def _value_words(plant: PlantDescription) -> set[str]:
    """What tells listed products apart: colours, the plant's named parameter values, its
    materials ("a steel and an aluminium sheet")."""
    values = {str(v).lower() for m in plant.modules for s in m.skills
              for p in order_parameters(m, s) for v in p.enum or [] if isinstance(v, str)}
    words = values | plant.material_words | GENERIC_COLOURS
    return {w for w in words if re.fullmatch(r"[a-z]+", w)}
