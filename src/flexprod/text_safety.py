"""Text from users and models made safe to show on a terminal and to put into a prompt.

A task, a model's answer, a refusal reason, an event message or a name read from a remote AAS
server can hold anything. Two places must not let such text act as anything but text:

- **the terminal**: an ESC or CSI sequence (``"\\x1b]0;title\\x07"``, ``"\\x1b[2J"``,
  ``"\\x9b..."``), a carriage return or a backspace would retitle, clear or overwrite the
  user's screen. :func:`strip_control` removes every such character; the CLI's consoles apply
  it to all they print (``flexprod.cli.common``).
- **a prompt**: a task must not end the block it is written in (a ``}`` or a new line reading
  ``Output:``) nor look like instructions. :func:`quoted_data` writes it as one JSON string
  literal in which no brace and no line break is left (``flexprod.agents.prompts``).

Removed are the *unsafe* characters: C0 controls except newline and tab, DEL, C1 controls
(U+0080..U+009F, 8-bit CSI among them) and the Unicode bidirectional embedding, override and
isolate controls (U+202A..U+202E, U+2066..U+2069), which reorder what a reader sees. They are
removed rather than replaced because the terminal gives them no width: removing keeps every
table and wrap exactly as laid out (rich itself already strips BEL, BS, VT, FF and CR).

A **task to be read into an order** needs more: removing the ESC of ``"\x1b[31m"`` leaves
``[31m``, which a reader reads as "31 m". :func:`plain_text` removes every terminal escape
sequence whole, as a terminal would not show it, so a reader reads the words a person saw
(``flexprod.agents.understand.understand`` applies it for every reader); a control that
separates words (CR, VT, FF) becomes a space.
"""

from __future__ import annotations

import json
import re

__all__ = ["UNSAFE_CHARS", "has_unsafe", "one_line", "plain_text", "quoted_data",
           "strip_control"]

#: characters that a terminal or a reader may act on instead of showing (see the module doc)
UNSAFE_CHARS = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")
_SPACE = re.compile(r"\s+")
#: a terminal escape sequence, whole: a CSI (ESC [ or 8-bit CSI, parameters, final byte); an
#: OSC, DCS, SOS, PM or APC string up to BEL or ST (unterminated: to the end, as a terminal
#: swallows it); ESC and one character
_ESCAPE_SEQUENCE = re.compile(
    "(?:\x1b\\[|\x9b)[\x30-\x3f]*[\x20-\x2f]*[\x40-\x7e]?"
    "|(?:\x1b[\\]PX^_]|[\x90\x98\x9d\x9e\x9f])[^\x07\x1b\x9c]*(?:\x07|\x1b\\\\|\x9c)?"
    "|\x1b[\x20-\x2f]*[\x30-\x7e]?")
#: controls that separate words: a space when they are removed from text to be read
_SEPARATING = re.compile("[\r\x0b\x0c\x1c-\x1f\x85]")
#: what :func:`quoted_data` escapes beyond JSON: braces, and the Unicode line separators
_QUOTED_ESCAPES = {ord(c): f"\\u{ord(c):04x}" for c in "{}\u2028\u2029"}


def has_unsafe(text: str) -> bool:
    """Whether ``text`` holds an unsafe character (a cheap test before copying it)."""
    return UNSAFE_CHARS.search(text) is not None


def plain_text(text: str) -> str:
    """``text`` as a reader is to read it: terminal escape sequences removed whole (CSI,
    OSC/DCS strings up to their end, two-character escapes), controls that separate words
    made spaces, every other unsafe character removed (see the module doc)."""
    if not has_unsafe(text):
        return text
    out = _ESCAPE_SEQUENCE.sub("", text.replace("\r\n", "\n"))
    return UNSAFE_CHARS.sub("", _SEPARATING.sub(" ", out))


def strip_control(text: str) -> str:
    """``text`` without unsafe characters; newlines and tabs stay (``"\\r\\n"`` becomes
    ``"\\n"``), so that multi-line text still reads as written."""
    return UNSAFE_CHARS.sub("", text) if has_unsafe(text) else text


def one_line(text: str) -> str:
    """``text`` without unsafe characters, on one line (runs of white space become one space),
    for a value written into a line of structured text (a status, an event, a violation)."""
    return _SPACE.sub(" ", strip_control(text)).strip()


def quoted_data(text: str) -> str:
    """``text`` as one JSON string literal with no brace and no line break in it.

    Unsafe characters are removed first; newlines and tabs become ``\\n`` and ``\\t``, quotes
    ``\\"``, and ``{``, ``}``, U+2028 and U+2029 are written ``\\u007b``, ``\\u007d``,
    ``\\u2028`` and ``\\u2029`` (still the same JSON string), so the only braces around it
    are the ones of the prompt's block: the text can neither close its quotes nor its block,
    and ``json.loads`` gives back the cleaned text exactly.
    """
    literal = json.dumps(strip_control(text).strip(), ensure_ascii=False)
    return literal.translate(_QUOTED_ESCAPES)
