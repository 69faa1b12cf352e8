"""Paging of list answers (IDTA 01002 3.0 §11.5): ``limit`` and an opaque ``cursor``.

The cursor is the base64url-encoded index of the next item; none is given after the last
page, so that clients stop there.
"""

from __future__ import annotations

from typing import Any

from flexprod.errors import TwinRequestError
from flexprod.twin.ids import b64url_decode, b64url_encode

__all__ = ["paged"]


def _limit(limit: str | None) -> int | None:
    if limit is None:
        return None
    try:
        value = int(limit)
    except ValueError:
        raise TwinRequestError(f"limit must be a positive integer, not {limit!r}") from None
    if value < 1:
        raise TwinRequestError(f"limit must be a positive integer, not {limit!r}")
    return value


def _page(items: list[Any], limit: str | None, cursor: str | None) -> tuple[list[Any], str | None]:
    """A page of ``items`` and the cursor of the next page (None at the end)."""
    n = _limit(limit)
    start = 0
    if cursor is not None:
        try:
            start = int(b64url_decode(cursor))
        except (TwinRequestError, ValueError):
            raise TwinRequestError(f"{cursor!r} is not a cursor this server gave out") from None
        if start < 0 or start > len(items):
            raise TwinRequestError(f"{cursor!r} is not a cursor this server gave out")
    end = len(items) if n is None else min(len(items), start + n)
    return items[start:end], (b64url_encode(str(end)) if end < len(items) else None)


def paged(items: list[Any], limit: str | None, cursor: str | None) -> dict[str, Any]:
    page, next_cursor = _page(items, limit, cursor)
    meta: dict[str, Any] = {} if next_cursor is None else {"cursor": next_cursor}
    return {"paging_metadata": meta, "result": page}
