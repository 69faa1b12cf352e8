"""CLI commands of the plant layer: ``flexprod plant serve`` and ``flexprod plant check``."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.markup import escape

from flexprod.cli.access_cmd import (
    AllowHostOpt,
    CorsOpt,
    TokensOpt,
    serve_published,
    start_access,
)
from flexprod.cli.common import (
    EXIT_ERROR,
    check_time_scale,
    console,
    err_console,
    fail,
    listen,
    usage_error,
)
from flexprod.errors import DescriptionError, FlexprodError

if TYPE_CHECKING:  # the model is imported when a command reads a plant (--help stays fast)
    from rich.table import Table

    from flexprod.model.description import ModuleSpec, PlantDescription, SkillSpec

__all__ = ["plant_app", "register", "schema_problems", "skill_problems", "summary_table"]

plant_app = typer.Typer(help="The simulated plant and its REST control services.",
                        no_args_is_help=True)


def summary_table(plant: PlantDescription) -> Table:
    """One row per module: kind, components, functionalities, skills, places."""
    from rich.table import Table
    from rich.text import Text

    table = Table(title=Text(f"{plant.name} ({plant.id})"))
    for col in ("module", "kind", "components", "functionalities", "skills", "places"):
        table.add_column(col)
    for mod in plant.modules:
        table.add_row(*(Text(cell) for cell in (
            mod.id, mod.kind, str(len(mod.components)), str(len(mod.functionalities)),
            ", ".join(s.id for s in mod.skills) or "-", str(len(mod.places)))))
    return table


def schema_problems(file: Path) -> list[str]:
    """Every problem pydantic finds in a plant file, each as ``load_description`` words its
    first one (the file, the path inside it, the fault; a misspelt key before the "missing"
    one it causes); empty when the file is no YAML mapping or its schema holds."""
    import yaml
    from pydantic import ValidationError

    from flexprod.model.description import PlantDescription, _loc_to_path
    from flexprod.model.yaml_limits import load_yaml_file

    try:
        data = load_yaml_file(file)
        PlantDescription.model_validate(data)
    except (OSError, yaml.YAMLError):
        return []
    except ValidationError as exc:
        out = []
        for err in sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden"):
            loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and "[" in x))
            msg = err["msg"]
            if err["type"] == "extra_forbidden":
                msg, loc = f"unknown key {loc[-1]!r}", loc[:-1]
            out.append(str(DescriptionError(msg, file=str(file),
                                            path=_loc_to_path(loc, data))))
        return out
    return []


def reference_texts(file: Path) -> list[str]:
    """Every dangling reference of a file whose form is right (a file that does not even
    parse has none to list: its own error says why)."""
    import yaml
    from pydantic import ValidationError

    from flexprod.model.description import PlantDescription, reference_problems
    from flexprod.model.yaml_limits import YamlLimitError, load_yaml_file

    try:
        plant = PlantDescription.model_validate(load_yaml_file(file))
    except (OSError, ValueError, ValidationError, FlexprodError, yaml.YAMLError,
            YamlLimitError):
        return []
    return [str(p) for p in reference_problems(plant, file=str(file))]


#: a skill of these kinds brings a workpiece somewhere: one of its calls must move it
_MOVERS = ("retrieve", "store", "transport", "ship")


def skill_problems(plant: PlantDescription, file: Path) -> list[str]:
    """The skills that add nothing: no effect at all in the calls that realise them, a
    process (check) skill that names no feature (check) it adds or names one none of its
    calls adds, a retrieve, store, transport or ship skill none of whose calls moves a
    workpiece. The planner would plan such a skill for nothing, and the MES would find the
    promised effect missing on the plant."""
    return [str(DescriptionError(text, file=str(file),
                                 path=f"modules[{mi}] ({mod.id}).skills[{si}] ({skill.id})"))
            for mi, mod in enumerate(plant.modules) for si, skill in enumerate(mod.skills)
            for text in _adds_nothing(mod, skill)]


def _adds_nothing(mod: ModuleSpec, skill: SkillSpec) -> list[str]:
    from flexprod.model.expressions import parse_effect

    calls = ", ".join(skill.realised_by)
    effects = [parse_effect(cl.expr) for name in skill.realised_by
               if (func := mod.functionality(name)) is not None for cl in func.effects]
    if not effects:
        return [f"the skill adds nothing: none of its functionalities ({calls}) has an effect"]
    out = []
    for kind, declared, function, what in (
            ("process", skill.adds_features, "add_feature", "feature"),
            ("check", skill.adds_checks, "add_check", "check")):
        if skill.kind != kind:
            continue
        if not declared:
            out.append(f"the skill adds nothing: a {kind} skill names the {what}s it adds "
                       f"(adds_{what}s), and this one names none")
        made = _constants(effects, function)
        if made is None:  # a computed argument: it may add any of them
            continue
        for name in declared:
            if name not in made:
                out.append(f"the skill says it adds the {what} {name!r}, but none of its "
                           f"functionalities ({calls}) has the effect {function}({name!r})")
    if skill.kind in _MOVERS and not any(e.function == "move" for e in effects):
        out.append(f"the skill moves nothing: a {skill.kind} skill brings a workpiece "
                   f"somewhere, and none of its functionalities ({calls}) has a move() effect")
    return out


def _constants(effects: list[Any], function: str) -> set[str] | None:
    """The constant arguments of the ``function`` effects (None: one is computed, so any)."""
    found: set[str] = set()
    for eff in effects:
        if eff.function == function:
            arg = eff.args[0] if eff.args else None
            if not isinstance(arg, ast.Constant):
                return None
            found.add(str(arg.value))
    return found


@plant_app.command("check")
def check(file: Annotated[Path, typer.Argument(help="the plant description (YAML)")]) -> None:
    """Validate a plant description: a summary, or every problem found and exit 1."""
    from flexprod.model.description import load_description

    try:
        plant = load_description(file)
        problems = skill_problems(plant, file)
    except FlexprodError as exc:
        plant, problems = None, schema_problems(file) or reference_texts(file) or [str(exc)]
    if problems:
        for text in problems:
            err_console.print(f"[bold red]error:[/] {escape(text)}", highlight=False)
        if len(problems) > 1:
            err_console.print(f"{len(problems)} problems in {escape(str(file))}",
                              highlight=False)
        raise typer.Exit(EXIT_ERROR)
    assert plant is not None
    console.print(f"[bold green]OK[/] {escape(str(file))}: {len(plant.modules)} modules, "
                  f"{sum(len(m.skills) for m in plant.modules)} skills, "
                  f"{sum(len(m.functionalities) for m in plant.modules)} functionalities, "
                  f"{len(plant.stock)} workpieces in stock", highlight=False)
    console.print(summary_table(plant))


@plant_app.command("serve")
def serve(
    plant_file: Annotated[Path | None, typer.Option(
        "--plant", help="plant description (YAML); default: the reference plant")] = None,
    host: Annotated[str, typer.Option(help="interface to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port")] = 5010,
    module: Annotated[list[str] | None, typer.Option(
        "--module", help="serve only this module (repeatable); without --distributed/--peer "
        "the whole plant is still simulated in this process")] = None,
    time_scale: Annotated[str, typer.Option(
        callback=check_time_scale, help="instant | realtime | a speed factor N")] = "instant",
    peer: Annotated[list[str] | None, typer.Option(
        "--peer", help="MODULE=URL of another process owning that module (repeatable); "
        "implies --distributed")] = None,
    distributed: Annotated[bool, typer.Option(
        "--distributed", help="this process owns only the --module modules (one module per "
        "process); the others are reached through --peer")] = False,
    disturbances: Annotated[Path | None, typer.Option(
        "--disturbances", help="a seeded profile of random disturbances (YAML) for soak "
        "runs: defects, faulty material, broken tools, offline modules, recharging")] = None,
    state: Annotated[Path | None, typer.Option(
        "--state", help="keep the plant's state, event log and idempotency store in this "
        "SQLite file; a restart on it goes on where the plant was")] = None,
    opcua: Annotated[int | None, typer.Option(
        "--opcua", metavar="PORT", help="also serve the modules over OPC UA on this port "
        "(opc.tcp://HOST:PORT/flexprod/, same plant, same tokens; see docs/opcua.md)")] = None,
    opcua_host: Annotated[str | None, typer.Option(
        "--opcua-host", help="interface for OPC UA (default: --host)")] = None,
    tokens: TokensOpt = None,
    allow_host: AllowHostOpt = None,
    cors_origin: CorsOpt = None,
) -> None:
    """Run the control services of a simulated plant with uvicorn (behind tokens), and
    with --opcua the same modules as an OPC UA server."""
    from flexprod.model.description import load_description
    from flexprod.plant.clock import TimeScale
    from flexprod.plant.distributed import HttpPeers, parse_peers
    from flexprod.plant.disturbances import load_profile
    from flexprod.plant.journal import PlantJournal
    from flexprod.plant.service import create_control_app
    from flexprod.plant.simulator import SimulatedPlant

    if (peer or distributed) and not module:
        usage_error("a distributed process needs --module (the modules it owns)")
    if opcua is not None and not 1 <= opcua <= 65535:
        usage_error("--opcua takes a port 1..65535")
    try:
        desc = load_description(plant_file)
        profile = load_profile(disturbances) if disturbances is not None else None
        journal = PlantJournal(state) if state is not None else None
        scale = TimeScale.parse(time_scale)
        peers = parse_peers(peer or [])
        for m in peers:
            if desc.module(m) is None:
                raise ValueError(f"--peer names unknown module {m!r}")
        if peers or distributed:
            sim = SimulatedPlant(desc, time_scale=scale, owned=module,
                                 peers=HttpPeers(peers) if peers else None,
                                 disturbances=profile, journal=journal)
        else:
            sim = SimulatedPlant(desc, time_scale=scale, disturbances=profile, journal=journal)
        access = start_access(tokens, host, allow_host, cors_origin)
        app = create_control_app(sim, modules=module or None, access=access.access,
                                 distributed=bool(peers or distributed))
    except ValueError as exc:
        fail(str(exc))
    except FlexprodError as exc:
        fail(exc)
    served = ", ".join(module) if module else f"all {len(desc.modules)} modules"
    mode = (f"distributed, peers: {', '.join(f'{k}={v}' for k, v in peers.items()) or 'none'}"
            if peers or distributed else "whole plant simulated here")
    sock = listen(host, port, "plant control services")
    also: list[str] = []
    if opcua is not None:
        endpoint = _attach_opcua(app, sim, opcua_host or host, opcua, module, access.access)
        mode += f"; OPC UA on {endpoint}"
        also.append(endpoint)
    if journal is not None:
        mode += f"; state in {state}" + (" (went on from it)" if sim.restored else "")
    if profile is not None:
        mode += f"; random disturbances at rate {profile.rate:g}, seed {profile.seed}"
    console.print(f"serving {desc.name} ({served}; {mode}; time scale {scale}) on "
                  f"http://{host}:{port}", highlight=False, markup=False)
    serve_published(app, sock, access, "plant", host, port, also)


def _attach_opcua(app: Any, sim: Any, host: str, port: int, modules: list[str] | None,
                  access: Any) -> str:
    """Serve the plant over OPC UA with the app (same loop, same tokens); its endpoint.

    The port is tried here first, so that a port in use is one clear line, not a failed
    start-up deep in the app's lifespan."""
    from flexprod.plant.opcua import serve_opcua

    listen(host, port, "OPC UA server").close()
    return serve_opcua(app, sim, host=host, port=port, modules=modules or None,
                       access=access).endpoint


def register(app: typer.Typer) -> None:
    """Add this layer's commands to the main app."""
    app.add_typer(plant_app, name="plant")
