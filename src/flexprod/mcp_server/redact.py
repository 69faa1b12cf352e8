"""What an agent host is shown of the plant's addresses: nothing it could call.

The twin's resources and the operator prompt name the control services' URLs (that is how
the paper's operator agent writes its calls, which the verifier then checks). A host's model
has no use for them, and one with an HTTP tool of its own could try them, so the MCP server
shows each control service's origin as ``<plant>``: ``<plant>/cnc_1/functionalities/drill``.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from flexprod.twin.view import TwinPlant

__all__ = ["PLACEHOLDER", "control_origins", "without_plant_urls"]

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
