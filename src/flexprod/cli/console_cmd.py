"""``flexprod console``: open the web console of a running MES.

The console is served by the MES itself (``/console/``); this command finds the MES's token
(``FLEXPROD_TOKEN``, else the one the MES published for this user), checks that the MES
answers, prints the sign-in link and opens it in the default browser.
"""

from __future__ import annotations

import os
import webbrowser
from typing import Annotated

import typer

from flexprod.cli.common import EXIT_ERROR, console

__all__ = ["console_link", "register"]


def console_link(mes_url: str, token: str | None) -> str:
    """The sign-in link: the token after ``#`` never reaches a server or its logs."""
    base = mes_url.rstrip("/") + "/console/login"
    return f"{base}#{token}" if token else base


def register(app: typer.Typer) -> None:
    """Add ``flexprod console``."""

    @app.command("console")
    def console_command(
        mes: Annotated[str, typer.Option("--mes", help="the MES's URL")] =
        "http://127.0.0.1:5030",
        open_browser: Annotated[bool, typer.Option(
            "--open/--no-open", help="open the link in the default browser")] = True,
    ) -> None:
        """Print the sign-in link of a running MES's web console and open it."""
        import httpx

        from flexprod.security.runtime import token_for
        from flexprod.security.tokens import ENV_TOKEN

        token = os.environ.get(ENV_TOKEN, "").strip() or token_for(mes)
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        try:
            answer = httpx.get(mes.rstrip("/") + "/", headers=headers, timeout=10.0)
        except httpx.HTTPError as exc:
            console.print(f"error: no MES answers at {mes}: {exc}", markup=False,
                          highlight=False)
            raise typer.Exit(EXIT_ERROR) from None
        if answer.status_code == 401 or not token:
            token = None
            console.print("no token of this MES found (FLEXPROD_TOKEN, or one it published "
                          "for you): sign in on the page with a token", markup=False)
        elif not answer.is_success:
            console.print(f"error: {mes} answered HTTP {answer.status_code}", markup=False)
            raise typer.Exit(EXIT_ERROR)
        link = console_link(mes, token)
        console.print(f"console    {link}", markup=False, highlight=False, soft_wrap=True)
        if open_browser:
            webbrowser.open(link)
