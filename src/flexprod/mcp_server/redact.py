"""What an agent host is shown of the plant's addresses: nothing it could call.

The twin's resources and the operator prompt name the control services' URLs (that is how
the paper's operator agent writes its calls, which the verifier then checks). A host's model
has no use for them, and one with an HTTP tool of its own could try them, so the MCP server
shows each control service's origin as ``<plant>``: ``<plant>/cnc_1/functionalities/drill``.
"""

from __future__ import annotations

import re
from typing import Any
from urllib.parse import urlsplit

from flexprod.twin.view import TwinPlant

__all__ = ["PLACEHOLDER", "control_origins", "only_known_origins", "without_plant_urls"]

PLACEHOLDER = "<plant>"


def control_origins(twin: TwinPlant) -> list[str]:
    """Every ``scheme://host:port`` the twin's service URLs use, longest first."""
    origins = set()
    for url in twin.allowed_urls:
        parts = urlsplit(url)
        if parts.scheme and parts.netloc:
            origins.add(f"{parts.scheme}://{parts.netloc}")
    return sorted(origins, key=len, reverse=True)


def without_plant_urls(text: str, origins: list[str]) -> str:
    """``text`` with each control service's origin replaced by :data:`PLACEHOLDER`."""
    for origin in origins:
        text = text.replace(origin, PLACEHOLDER)
    return text


_ORIGIN = re.compile(r"\b(?:https?|opc\.tcp)://(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9-]+"
                     r"(?:\.[A-Za-z0-9-]+)*)(?::\d+)?", re.IGNORECASE)


def only_known_origins(data: Any, known: set[str]) -> Any:
    """``data`` (an MES answer, a message) with every URL origin but the ``known`` ones
    (the MES's, the AAS server's) shown as :data:`PLACEHOLDER`: an MES's reason may name a
    control service it could not reach ("cannot read the plant's events at http://…"), and
    the twin that lists those may be what is unreachable."""
    if isinstance(data, str):
        return _ORIGIN.sub(lambda m: m.group(0) if m.group(0).lower().rstrip("/") in known
                           else PLACEHOLDER, data)
    if isinstance(data, dict):
        return {k: only_known_origins(v, known) for k, v in data.items()}
    if isinstance(data, list):
        return [only_known_origins(v, known) for v in data]
    return data
