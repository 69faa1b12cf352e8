"""Identifiers of the twin: AAS/submodel/asset ids, idShorts, and base64url for URL paths.

Ids are stable URNs derived from the plant and module ids, so the same description always
yields the same twin (and a client can rely on them across restarts). idShorts follow
Constraint AASd-002; a name that is not a valid idShort is sanitised and the real name is kept
in a qualifier (see :mod:`flexprod.twin.values`).
"""

from __future__ import annotations

import base64
import binascii
import re

from flexprod.errors import TwinRequestError

__all__ = [
    "asset_id",
    "b64url_decode",
    "b64url_encode",
    "component_asset_id",
    "component_shell_id",
    "component_submodel_id",
    "id_short_for",
    "is_valid_id_short",
    "plant_asset_id",
    "plant_shell_id",
    "plant_submodel_id",
    "shell_id",
    "submodel_id",
]

_ID_SHORT_RE = re.compile(r"[A-Za-z]([A-Za-z0-9_-]*[A-Za-z0-9_])?")
_B64URL_RE = re.compile(r"[A-Za-z0-9_-]*={0,2}")


def _urn(plant_id: str, *parts: str) -> str:
    return ":".join(["urn:flexprod", plant_id, *parts])


def plant_shell_id(plant_id: str) -> str:
    return _urn(plant_id, "aas")


def plant_asset_id(plant_id: str) -> str:
    return _urn(plant_id, "asset")


def plant_submodel_id(plant_id: str, name: str) -> str:
    return _urn(plant_id, "sm", name)


def shell_id(plant_id: str, module_id: str) -> str:
    return _urn(plant_id, "aas", module_id)


def asset_id(plant_id: str, module_id: str) -> str:
    return _urn(plant_id, "asset", module_id)


def submodel_id(plant_id: str, module_id: str, name: str) -> str:
    return _urn(plant_id, "sm", module_id, name)


def component_shell_id(plant_id: str, module_id: str, component_id: str) -> str:
    return _urn(plant_id, "aas", module_id, component_id)


def component_asset_id(plant_id: str, module_id: str, component_id: str) -> str:
    return _urn(plant_id, "asset", module_id, component_id)


def component_submodel_id(plant_id: str, module_id: str, component_id: str, name: str) -> str:
    return _urn(plant_id, "sm", module_id, component_id, name)


def is_valid_id_short(name: str) -> bool:
    """Whether ``name`` satisfies AASd-002 and the 128-character limit of NameType."""
    return len(name) <= 128 and _ID_SHORT_RE.fullmatch(name) is not None


def id_short_for(name: str, taken: set[str] | None = None) -> str:
    """A valid idShort for ``name`` (the name itself when possible), unique within ``taken``.

    ``taken`` is updated with the result, so siblings get distinct idShorts.
    """
    candidate = name
    if not is_valid_id_short(candidate):
        candidate = re.sub(r"[^A-Za-z0-9_-]", "_", candidate)
        if not candidate or not candidate[0].isalpha():
            candidate = "x" + candidate
        if candidate.endswith("-"):
            candidate += "_"
        candidate = candidate[:120]
    if taken is not None:
        base, n = candidate, 1
        while candidate in taken:
            n += 1
            candidate = f"{base[:115]}_{n}"
        taken.add(candidate)
    return candidate


def b64url_encode(identifier: str) -> str:
    """Unpadded base64url of an identifier's UTF-8 bytes (how the AAS API puts ids in paths)."""
    return base64.urlsafe_b64encode(identifier.encode("utf-8")).decode("ascii").rstrip("=")


def b64url_decode(encoded: str) -> str:
    """Decode an unpadded (or correctly padded) base64url identifier; TwinRequestError if bad."""
    if not _B64URL_RE.fullmatch(encoded) or not encoded:
        raise TwinRequestError(f"{encoded!r} is not a base64url-encoded identifier")
    stripped = encoded.rstrip("=")
    if len(stripped) % 4 == 1 or (len(encoded) != len(stripped) and len(encoded) % 4 != 0):
        raise TwinRequestError(f"{encoded!r} is not a base64url-encoded identifier")
    padded = stripped + "=" * (-len(stripped) % 4)
    try:
        return base64.urlsafe_b64decode(padded).decode("utf-8")
    except (binascii.Error, UnicodeDecodeError) as exc:
        raise TwinRequestError(f"{encoded!r} is not a base64url-encoded identifier") from exc
