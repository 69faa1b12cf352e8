"""Shared CLI helpers: the console, exit codes, error reporting."""

from __future__ import annotations

import json
import sys
from typing import Any, NoReturn

import typer
from rich.console import Console

from flexprod.errors import FlexprodError

__all__ = ["EXIT_ERROR", "EXIT_FAILED", "EXIT_OK", "EXIT_REFUSED", "console", "fail", "print_json"]

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_REFUSED = 2
EXIT_FAILED = 3

console = Console()
err_console = Console(stderr=True)


def fail(error: str | FlexprodError, code: int = EXIT_ERROR) -> NoReturn:
    """Print an error in red on stderr and exit with ``code``."""
    err_console.print(f"[bold red]error:[/] {error}", highlight=False)
    raise typer.Exit(code)


def print_json(data: Any) -> None:
    """Print machine-readable output on stdout, nothing else."""
    sys.stdout.write(json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")
    sys.stdout.flush()
