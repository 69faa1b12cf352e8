"""CLI commands of the agent layer: ``flexprod prompt manager|operator`` and ``flexprod plan``.

Offline (the default) they work on the reference plant (or ``--plant FILE``) through
``twin_from_description`` and its initial stock; with ``--aas URL`` they read the twin from an
AAS server and the live state from the status services the twin names.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Any

import typer

from flexprod.cli.common import (
    EXIT_REFUSED,
    NumberedGroup,
    check_hint,
    check_mode,
    clip,
    console,
    fail,
    missing_task,
    plan_table,
    print_json,
    require_task,
    task_title,
    usage_error,
)
from flexprod.errors import FlexprodError

__all__ = ["prompt_app", "register"]

prompt_app = typer.Typer(name="prompt", no_args_is_help=True,
                         help="Print the prompt an agent would send (paste it into any "
                         "chat model).")

PlantOpt = Annotated[Path | None, typer.Option("--plant", help="plant description file "
                                               "(default: the reference plant)")]
ModeOpt = Annotated[str | None, typer.Option(
    "--mode", callback=check_mode, help="how a model works: understand (it reads the task "
    "into an order, the built-in planner plans it; the default) or plan (the paper's: it "
    "plans the skills)")]
HintOpt = Annotated[str | None, typer.Option(
    "--hint", callback=check_hint,
    help="planner: let the built-in keyword reader help the model (results say so)")]
AasOpt = Annotated[str | None, typer.Option("--aas", help="read the twin from this AAS server "
                                            "and the live state from the plant")]
RegistryOpt = Annotated[str | None, typer.Option(
    "--registry", help="read the twin starting from this AAS Registry (its shell descriptors "
    "name the servers) and the live state from the plant")]
ControlOpt = Annotated[str, typer.Option("--control-url", help="control-service base URL of an "
                                         "offline twin")]


def _load(plant: Path | None, aas: str | None, control_url: str,
          registry: str | None = None) -> tuple[Any, Any]:
    """(TwinPlant, PlantState) offline from a description, or live from an AAS server or
    registry."""
    if aas is not None and registry is not None:
        usage_error("give --aas (an AAS server) or --registry (an AAS Registry), not both")
    if aas is not None or registry is not None:
        import httpx

        from flexprod.security.client import BearerAuth
        from flexprod.stack import read_twin
        from flexprod.twin.live import fetch_state

        twin = read_twin(str(registry or aas), registry=registry is not None)
        from flexprod.mes.plant_client import is_opcua

        if any(is_opcua(u) for u in twin.status_urls.values()):
            return twin, _opcua_state(twin)
        with httpx.Client(timeout=10.0, auth=BearerAuth()) as client:
            return twin, fetch_state(twin, client)
    from flexprod.model import initial_state, load_description
    from flexprod.twin.view import twin_from_description

    desc = load_description(plant)
    return twin_from_description(desc, control_url), initial_state(desc)


def _opcua_state(twin: Any) -> Any:
    """The live state of a plant whose status services are OPC UA variables, read through
    the MES's plant client (the one that speaks both protocols, at the twin's URLs only)."""
    import asyncio

    from flexprod.mes.plant_client import PlantClient

    async def read() -> Any:
        client = PlantClient(twin, timeout_s=10.0)
        try:
            return await client.live_state()
        finally:
            await client.aclose()

    return asyncio.run(read())


@prompt_app.command("manager")
def prompt_manager(
    task: Annotated[str, typer.Argument(help="the task")] = "produce a steel sheet with a hole",
    plant: PlantOpt = None, aas: AasOpt = None, registry: RegistryOpt = None,
    control_url: ControlOpt = "http://127.0.0.1:5010",
) -> None:
    """Print the manager agent's prompt for a task (paper Table 2)."""
    from flexprod.agents.prompts import manager_prompt

    require_task(task)
    try:
        twin, state = _load(plant, aas, control_url, registry)
        typer.echo(manager_prompt(twin, task, state))
    except FlexprodError as exc:
        fail(exc)


@prompt_app.command("operator")
def prompt_operator(
    module: Annotated[str, typer.Argument(help="module id, e.g. robotino_7")],
    skill: Annotated[str | None, typer.Argument(help="skill id (default: its first)")] = None,
    param: Annotated[list[str] | None, typer.Option("--param", "-p",
                                                    help="skill parameter NAME=VALUE")] = None,
    plant: PlantOpt = None, aas: AasOpt = None, registry: RegistryOpt = None,
    control_url: ControlOpt = "http://127.0.0.1:5010",
) -> None:
    """Print an operator agent's prompt for a skill of a module (paper Table 3)."""
    from flexprod.agents.prompts import default_request, operator_prompt
    from flexprod.agents.types import SkillStep

    try:
        twin, state = _load(plant, aas, control_url, registry)
        mod = twin.description.module(module)
        if mod is None:
            fail(f"unknown module {module!r} (modules: "
                 f"{', '.join(m.id for m in twin.description.modules)})")
        if not mod.skills:
            fail(f"module {module} has no skills")
        skill_id = skill or mod.skills[0].id
        if mod.skill(skill_id) is None:
            fail(f"module {module} has no skill {skill_id!r} "
                 f"(skills: {', '.join(s.id for s in mod.skills)})")
        params: dict[str, Any] = {}
        example = default_request(twin, module, skill_id)
        if example is not None:
            params.update(example[0].params)
            if aas is None:
                state = example[1]
        known = [p.name for p in mod.skill(skill_id).parameters]
        for item in param or []:
            key, sep, value = item.partition("=")
            if not sep:
                usage_error(f"--param needs NAME=VALUE, got {item!r}")
            if key.strip() not in known:
                fail(f"skill {skill_id} of {module} has no parameter {key.strip()!r} "
                     f"(parameters: {', '.join(known) or 'none'})")
            params[key.strip()] = value.strip()
        typer.echo(operator_prompt(twin, SkillStep(skill=skill_id, module=module,
                                                   params=params), state))
    except FlexprodError as exc:
        fail(exc)


def plan_command(
    task: Annotated[str | None, typer.Argument(help="the task in words")] = None,
    order_file: Annotated[Path | None, typer.Option(
        "--order", help="an order as JSON (a file, or - for stdin) instead of words")] = None,
    agent: Annotated[str | None, typer.Option("--agent", help="planner | openai:MODEL | "
                                              "llamacpp:PATH.gguf (default: $FLEXPROD_AGENT "
                                              "or planner)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
    rounds: Annotated[int, typer.Option("--rounds", help="repair rounds for LLM agents")] = 3,
    plant: PlantOpt = None, aas: AasOpt = None, registry: RegistryOpt = None,
    control_url: ControlOpt = "http://127.0.0.1:5010",
    mode: ModeOpt = None,
    hint: HintOpt = None,
) -> None:
    """Plan a task (or an order as JSON): the verified plan of every workpiece (exit 0), or
    the refusal (exit 2)."""
    from rich.markup import escape

    from flexprod.agents.manager import ManagerAgent
    from flexprod.cli.mes_cmd import read_order_file
    from flexprod.model.order import order_text

    order = read_order_file(order_file) if order_file is not None else None
    if order is None:
        require_task(task if task is not None else missing_task())
    text = task or (order.task if order is not None and order.task else "the order")
    try:
        twin, state = _load(plant, aas, control_url, registry)
        manager = ManagerAgent(agent or os.environ.get("FLEXPROD_AGENT"), max_rounds=rounds,
                               mode=mode, hint=hint)
        plans = manager.plan_order(text, twin, state, order)
    except FlexprodError as exc:
        fail(exc)
    first = plans[0]
    understood = order_text(twin.description, first.order) if first.order else None
    if as_json:
        print_json({"outcome": first.outcome, "reason": first.reason, "kind": first.kind,
                    "order": first.order.model_dump(mode="json") if first.order else None,
                    "steps": _steps_json(first) if first.outcome == "planned" else [],
                    "workpieces": [{"workpiece": p.workpiece, "steps": _steps_json(p)}
                                   for p in plans if p.outcome == "planned"],
                    "rounds": first.rounds, "backend": first.backend})
    else:
        if understood:
            console.print(f"Understood: {escape(understood)}", highlight=False)
        if first.outcome == "planned":
            for p in plans:
                console.print(_plan_table(text, p))
        else:
            console.print(f"[bold yellow]refused:[/] {escape(clip(first.reason or '', text))}",
                          highlight=False)
    if first.outcome != "planned":
        raise typer.Exit(EXIT_REFUSED)


def _steps_json(plan: Any) -> list[dict[str, Any]]:
    return [{"skill": s.skill, "module": s.module, "params": s.params} for s in plan.steps]


def _plan_table(task: str, result: Any) -> Any:
    """The plan of one workpiece as a table (parameters beside each skill), as demo shows it."""
    from rich.text import Text

    title = Text(task_title(task)) + Text(
        f"  (workpiece {result.workpiece}, {len(result.steps)} steps, {result.backend}, "
        f"{result.rounds} round(s))", style="dim")
    return plan_table(title, ((s.skill, s.module, s.params, s.explanation)
                              for s in result.steps))


order_app = typer.Typer(name="order", no_args_is_help=True, cls=NumberedGroup,
                        help="Orders: one of a running MES (order N [--follow], as order "
                        "show N), and their JSON Schema for a plant (order schema).")


@order_app.command("schema")
def order_schema_command(plant: PlantOpt = None, aas: AasOpt = None,
                         registry: RegistryOpt = None,
                         control_url: ControlOpt = "http://127.0.0.1:5010") -> None:
    """Print the JSON Schema of an order for the plant (features, parameters, ranges,
    units and enum values from the twin)."""
    from flexprod.model.order import order_schema

    try:
        twin, _ = _load(plant, aas, control_url, registry)
    except FlexprodError as exc:
        fail(exc)
    print_json(order_schema(twin.description))


def register(app: typer.Typer) -> None:
    """Add this layer's commands to the main app."""
    app.add_typer(prompt_app, name="prompt")
    app.add_typer(order_app, name="order")
    app.command("plan")(plan_command)
