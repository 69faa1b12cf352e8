"""CLI commands of the twin layer: ``flexprod twin serve|export|show``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from flexprod.cli.access_cmd import (
    AllowHostOpt,
    AnonymousReadOpt,
    ControlHostOpt,
    CorsOpt,
    TokensOpt,
    serve_published,
    start_access,
)
from flexprod.cli.common import console, fail, listen, print_json, usage_error
from flexprod.errors import FlexprodError

if TYPE_CHECKING:
    from flexprod.twin.builder import TwinEnvironment

__all__ = ["register", "twin_app"]

twin_app = typer.Typer(name="twin", help="Digital twins: build, serve and export the plant's AAS.",
                       no_args_is_help=True)

PlantOpt = Annotated[Path | None, typer.Option("--plant", help="plant description file "
                                               "(default: the reference plant)")]
ControlOpt = Annotated[str, typer.Option("--control-url",
                                         help="base URL of the plant's control services")]


def _environment(plant: Path | None, control_url: str) -> TwinEnvironment:
    """The twin of a description file (imports kept lazy: ``--help`` stays fast)."""
    from flexprod.model import load_description
    from flexprod.twin.builder import build_twin

    return build_twin(load_description(plant), control_url)


@twin_app.command()
def serve(
    plant: PlantOpt = None,
    host: Annotated[str, typer.Option(help="interface to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="port (8081 as an Eclipse BaSyx environment)")] = 8081,
    control_url: ControlOpt = "http://127.0.0.1:5010",
    prefix: Annotated[str, typer.Option(help="path prefix of the API (default: none)")] = "",
    tokens: TokensOpt = None,
    allow_host: AllowHostOpt = None,
    cors_origin: CorsOpt = None,
    anonymous_read: AnonymousReadOpt = False,
) -> None:
    """Serve the plant's twin over the AAS HTTP/REST API v3.0 (behind tokens)."""
    from flexprod.twin.server import TwinStore, create_aas_app

    try:
        env = _environment(plant, control_url)
    except FlexprodError as exc:
        fail(exc)
    access = start_access(tokens, host, allow_host, cors_origin)
    app = create_aas_app(TwinStore(env), prefix=prefix, access=access.for_aas(anonymous_read))
    sock = listen(host, port, "AAS server")
    console.print(f"serving the AAS of {len(env.shells)} shells, {len(env.submodels)} submodels "
                  f"on http://{host}:{port}{prefix} (control services: {control_url})",
                  highlight=False, markup=False)
    serve_published(app, sock, access, "aas", host, port)


#: the format an export's file name asks for
FORMAT_OF = {".json": "json", ".xml": "xml", ".aasx": "aasx"}


@twin_app.command("export")
def export(
    out: Annotated[Path, typer.Argument(help="the file to write (.json, .xml or .aasx)")],
    fmt: Annotated[str | None, typer.Option(
        "--format", help="json, aasx or xml (default: from the file's extension)")] = None,
    plant: PlantOpt = None,
    control_url: ControlOpt = "http://127.0.0.1:5010",
) -> None:
    """Write the plant's twin to an AAS file (JSON, AASX or XML, as its extension says)."""
    from flexprod.twin.export import export_twin

    if fmt is None:
        fmt = FORMAT_OF.get(out.suffix.lower())
        if fmt is None:
            usage_error(f"cannot tell the format of {out.name!r} from its extension: name the "
                        "file .json, .xml or .aasx, or give --format json|xml|aasx")
    if fmt not in ("json", "aasx", "xml"):
        usage_error(f"unknown format {fmt!r} (json, aasx, xml)")
    if not out.parent.is_dir():
        fail(f"cannot write {out}: the folder {out.parent} does not exist")
    try:
        env = _environment(plant, control_url)
        export_twin(env, out, fmt)  # type: ignore[arg-type]
    except FlexprodError as exc:
        fail(exc)
    typer.echo(f"wrote {len(env.shells)} shells, {len(env.submodels)} submodels to {out} "
               f"({fmt})")


@twin_app.command()
def show(
    url: Annotated[str, typer.Argument(help="base URL of an AAS API v3 server")] =
    "http://127.0.0.1:8081",
    prefix: Annotated[str, typer.Option(help="path prefix of the API")] = "",
    control_host: ControlHostOpt = None,
    registry: Annotated[bool, typer.Option(
        "--registry", help="URL is an AAS Registry: start from its shell descriptors")] = False,
) -> None:
    """Read the plant from an AAS server (or registry) and print what the agents see (JSON)."""
    from flexprod.security.hosts import ControlHosts
    from flexprod.twin.client import TwinClient

    try:
        hosts = ControlHosts.parse(control_host) if control_host else None
        with TwinClient(url, prefix=prefix, control_hosts=hosts, registry=registry) as client:
            twin = client.plant()
    except FlexprodError as exc:
        fail(exc)
    print_json({
        "plant": twin.description.id,
        "aas_url": twin.aas_url,
        "modules": {m.id: {"shell": twin.shell_ids.get(m.id), "status": twin.status_urls[m.id],
                           "skills": [s.id for s in m.skills],
                           "functionalities": {f.name: twin.url(m.id, f.name)
                                               for f in m.functionalities}}
                    for m in twin.description.modules},
        "events_url": twin.events_url,
    })


def register(app: typer.Typer) -> None:
    """Add this layer's commands to the main app."""
    app.add_typer(twin_app, name="twin")
