"""The web console of the MES: live pages of the plant and its orders (see :mod:`.routes`)."""

from flexprod.console.routes import install_console

__all__ = ["install_console"]
