"""The ``flexprod`` command line: one sub-module per layer registers its commands.

Exit codes: 0 success; 1 an error (bad input, unreachable service); 2 a task refused;
3 an order failed or was held; 64 the command line is wrong (EX_USAGE: an unknown option or
command, a missing argument, a value an option does not take).
"""

from __future__ import annotations

from typing import Annotated

import typer

from flexprod.cli import (
    access_cmd,
    agent_cmd,
    bench_cmd,
    console_cmd,
    mcp_cmd,
    mes_cmd,
    plant_cmd,
    twin_cmd,
    watch_cmd,
)
from flexprod.cli.common import UsageGroup

__all__ = ["app", "main"]

app = typer.Typer(
    name="flexprod",
    help="LLM agents plan and control a modular production system through its digital twins.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    cls=UsageGroup,
)


def _print_version(value: bool) -> None:
    if value:
        from flexprod import __version__

        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", is_eager=True, callback=_print_version,
        help="Print the flexprod version and exit.")] = False) -> None:
    """LLM agents plan and control a modular production system through its digital twins."""


@app.command()
def version() -> None:
    """Print the flexprod version."""
    from flexprod import __version__

    typer.echo(__version__)


for _module in (plant_cmd, twin_cmd, agent_cmd, mes_cmd, watch_cmd, console_cmd, mcp_cmd,
                bench_cmd, access_cmd):
    _module.register(app)


def main() -> None:
    """Console-script entry point (and ``python -m flexprod``)."""
    app()
