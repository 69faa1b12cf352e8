"""The MES executor: an order goes from task text to a finished product, over HTTP.

For each order: the manager agent plans (verified) from the live state; for each skill step
the operator agent of its module plans the functionality calls (verified; it sees the live
status first); the MES sends them to the URLs the twin holds, each with an
``Idempotency-Key`` and a timeout. Everything is written to SQLite first (write-ahead): a call
is stored as ``planned``, marked ``sent`` before it goes out, and its result is stored when it
comes back. A restarted MES (:meth:`Mes.start`) resumes every running order from its last
completed call: a call that was sent but has no result is sent again with the *same* key,
and the plant answers with the stored result instead of executing it twice.

Faults: an answer ``503`` with ``retryable: true`` is retried once (a new attempt, a new key);
a call with no answer (timeout, connection lost) is sent once more with the same key. Anything
else (a 409 precondition, a permanent fault, a second failure) makes the operator re-plan the
step once from the current live state; if that fails too the order is ``held`` with the
reason and the workpiece's last known place.

Several orders run at once; :mod:`flexprod.mes.locks` decides which modules each one holds
at each step, so that the robot and each module serve one order at a time and no deadlock
can occur.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
from collections.abc import AsyncIterator, Callable, Coroutine
from dataclasses import dataclass
from typing import Any, Literal

import httpx

from flexprod.agents.operator_search import release_calls, workpiece_of
from flexprod.agents.types import OperatorPlan, ProcessPlan, SkillStep
from flexprod.errors import (
    AgentError,
    ExecutionError,
    FlexprodError,
    MesError,
    PlanRefused,
)
from flexprod.mes.agents import OrderAgents
from flexprod.mes.locks import AdmissionGate, ModuleLocks, Route, route_of
from flexprod.mes.mirror import PlantMirror
from flexprod.mes.observe import (
    effect_problems,
    made_before,
    observed_modules,
    product_problems,
    touched_modules,
)
from flexprod.mes.plant_client import CallOutcome, PlantClient
from flexprod.mes.recovery import (
    NO_REPLAN,
    Recovery,
    StepFailure,
    already_stored,
    choose_recovery,
    modules_down,
)
from flexprod.mes.store import ACTIVE_STATES, TERMINAL_STATES, OrderStore
from flexprod.model.order import (
    Order,
    ProductOrder,
    check_order,
    named_piece_problem,
    order_text,
)
from flexprod.model.recovery import cause_of
from flexprod.model.semantics import apply_call, handover_ready
from flexprod.model.skills import applied_parameters, is_mover
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant, state_from_statuses

__all__ = ["Mes", "MesConfig", "clock_text", "order_summary", "planning_view"]

log = logging.getLogger(__name__)


#: rounds of planning outside the planning lock before an order plans holding it
_OPTIMISTIC_PLANS = 3
#: a task this long is read in a thread even by the built-in agents (about 0.4 s at the cap)
_LONG_TASK_CHARS = 2000


def _by(who: str | None) -> str:
    """' by NAME (ROLE)' for an event's message, or nothing when nobody is known."""
    return f" by {who}" if who else ""


@dataclass(frozen=True)
class MesConfig:
    """Tunables of the executor."""

    call_timeout_s: float = 60.0  # per functionality call (plant time passes inside it)
    retries: int = 1  # for a retryable failure (503 retryable, or no answer)
    replans: int = 1  # operator re-plans of a step after a failure
    # "manual": every order waits, planned, until it is approved (POST /orders/{id}/approve);
    # "auto": only the orders whose request asks for it
    approval: Literal["auto", "manual"] = "auto"


def clock_text(seconds: float | None) -> str:
    """``12.4`` → ``00:00:12``, the paper's event-log clock."""
    total = int(max(seconds or 0.0, 0.0))
    return f"{total // 3600:02d}:{total % 3600 // 60:02d}:{total % 60:02d}"


def planning_view(state: PlantState, claimed: set[str], requested: str | None) -> PlantState:
    """The state the manager plans a new order on: other orders' workpieces taken out.

    A workpiece another order works on is not available (and the places it blocks now will be
    free when this order gets there: the locks see to that). With a requested workpiece, it
    is the only one left, so the manager must plan with it.
    """
    view = state.copy()
    drop = set(claimed)
    if requested is not None:
        drop |= set(view.workpieces) - {requested}
    for places in view.places.values():
        for place, holder in places.items():
            if holder in drop:
                places[place] = None
    for wp in drop:
        view.workpieces.pop(wp, None)
    return view


def _requested_clash(state: PlantState, wp_id: str, plan: ProcessPlan) -> str | None:
    """Why the workpiece an order names does not fit its product, if that is why it was
    refused ("no raw steel sheet is in stock" alone was untrue: the stock was left out for
    the named piece); ``None`` when the piece fits and the refusal is another one."""
    products = plan.order.products if plan.order is not None else []
    if len(products) != 1:
        return None
    wp, product = state.workpieces[wp_id], products[0]
    clash = named_piece_problem(wp, product)
    if clash is None and wp.features and not product.returned and not product.rework:
        clash = f"{wp_id} already has {', '.join(sorted(wp.features))}: it is no raw piece"
    return None if clash is None else f"the workpiece the order names does not fit: {clash}"


#: orders whose workpieces stay where they are until someone recovers them
STUCK: tuple[str, ...] = ("held", "failed")


class _NotAvailable(PlanRefused):
    """The workpiece an order asks for is another order's, or not in the plant."""


@dataclass(frozen=True)
class _Planned:
    """What the manager planned for an order, and the plant it planned on."""

    plans: list[ProcessPlan]
    live: PlantState
    claimed: set[str]  # other orders' workpieces
    held: set[str]  # of those, the held and failed orders' (they stay where they are)


class _Held(Exception):
    """A step could not be carried out: the recovery decides what happens next."""

    def __init__(self, text: str, failure: StepFailure | None = None) -> None:
        super().__init__(text)
        self.failure = failure or StepFailure(text)


def _product_of(detail: dict[str, Any], plant: Any) -> dict[str, Any] | None:
    """One workpiece made by an order (or job): what the plant last showed of it, with the
    parameters the plant applied (read from the events its calls returned)."""
    product = detail.get("product") or {}
    wp_id = detail.get("workpiece")
    if wp_id is None:
        return None
    loc = None
    for row in reversed(detail.get("locations", [])):
        if row["workpiece"] == wp_id:
            loc = {"module": row["module"], "place": row["place"]}
            break
    events = [ev for c in detail.get("calls", []) if c["state"] == "done"
              for ev in ((c.get("result") or {}).get("events") or []) if isinstance(ev, dict)]
    params = applied_parameters(plant, events, wp_id) if plant is not None else {}
    features = product.get("features", [])
    return {"id": wp_id, "material": product.get("material"), "shape": product.get("shape"),
            "features": features,
            "feature_params": {f: v for f, v in params.items() if f in features},
            "checks": product.get("checks", []), "location": product.get("location", loc)}


def order_summary(detail: dict[str, Any], plant: Any = None) -> dict[str, Any]:
    """The machine-readable result of an order (what ``flexprod demo --json`` prints): its
    plan, the first product as ``workpiece`` and every product made under ``products``."""
    parts = detail.get("job_details") or [detail]
    plan = detail.get("plan") or {}
    steps = [{"skill": s["skill"], "module": s["module"], "params": s.get("params") or {}}
             for part in parts for s in (part.get("plan") or {}).get("steps", [])]
    calls = [c for part in parts for c in part.get("calls", [])]
    sent = [c for c in calls if c["state"] in ("done", "failed", "sent")]
    done = [c for c in sent if c["state"] == "done" and c.get("finished_s") is not None]
    makespan = 0.0
    if done:
        makespan = round(max(c["finished_s"] for c in done)
                         - min(c["started_s"] for c in done), 3)
    products = [p for part in parts if (p := _product_of(part, plant)) is not None]
    return {"order": detail["id"], "outcome": detail["state"], "reason": detail.get("reason"),
            "kind": detail.get("refusal_kind") or plan.get("kind"),
            "understood": detail.get("order"), "plan": steps,
            "workpiece": products[0] if products else None, "products": products,
            "makespan_s": makespan, "calls": len(sent)}


class Mes:
    """Orders in, finished products out; state in an :class:`OrderStore`, plant via HTTP."""

    def __init__(self, store: OrderStore, twin: TwinPlant, agents: OrderAgents, *,
                 http: httpx.AsyncClient | None = None, config: MesConfig | None = None,
                 auth: httpx.Auth | None = None) -> None:
        self.store = store
        self.twin = twin
        self.agents = agents
        self.config = config or MesConfig()
        self.plant = PlantClient(twin, http, timeout_s=self.config.call_timeout_s, auth=auth)
        self.mirror = PlantMirror(self.plant)
        self.locks = ModuleLocks()
        self.gate = AdmissionGate()
        self._tasks: dict[int, asyncio.Task[None]] = {}
        self._planning: asyncio.Lock | None = None
        self._claims = 0  # how many orders were given workpieces (optimistic planning)
        self._finished: asyncio.Condition | None = None
        self.listeners: list[Callable[[dict[str, Any]], None]] = []
        self._started = False

    # --- lifecycle ----------------------------------------------------------------------

    async def start(self) -> list[int]:
        """Resume every unfinished order from the database; returns their ids."""
        self._planning = asyncio.Lock()
        self.mirror = PlantMirror(self.plant)  # its lock belongs to this event loop
        self._finished = asyncio.Condition()
        self._started = True
        resumed: list[int] = []
        for order in self.store.orders(ACTIVE_STATES):
            if order["state"] == "running":
                steps = self.store.steps(order["id"])
                route, first = self._route_now(order["id"])
                pos = _next_step(steps)
                started = pos < len(steps) and steps[pos]["state"] == "running"
                visit, held = route.held_on_resume(pos - first, started)
                if first and pos == first and not started:  # a recovery's piece rests here
                    visit, held = 0, [route.visits[0]]
                self.locks.adopt(order["id"], route, visit, held)
                self.store.add_event(order["id"], "mes", "resume",
                                     f"Order {order['id']} resumed at step {pos + 1} after a "
                                     "restart of the MES.")
            resumed.append(order["id"])
        for order_id in resumed:
            self._spawn(order_id)
        return resumed

    async def close(self) -> None:
        """Stop the running order tasks (their records stay as they are, for a resume)."""
        tasks = list(self._tasks.values())
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        await self.plant.aclose()

    def _spawn(self, order_id: int, run: Coroutine[Any, Any, None] | None = None) -> None:
        task = asyncio.create_task(run or self._run_order(order_id), name=f"order-{order_id}")
        self._tasks[order_id] = task

        def forget(_: asyncio.Task[None]) -> None:
            self._tasks.pop(order_id, None)

        task.add_done_callback(forget)

    # --- public operations ----------------------------------------------------------------

    async def submit(self, task: str | None, workpiece: str | None = None,
                     order: Order | None = None, *, requested_by: str | None = None,
                     approval: Literal["auto", "manual"] | None = None) -> dict[str, Any]:
        """Accept an order (words, or an order as data checked against the twin at once:
        :class:`~flexprod.errors.OrderError` and nothing stored); it is planned and carried
        out in the background. ``requested_by`` (who asked) goes into the audit trail.
        ``approval="manual"``: it waits, planned, for :meth:`approve` (with the MES's gate
        on "manual", every order does; a request cannot lift it)."""
        task, data = self._order_input(task, order)
        manual = "manual" in (self.config.approval, approval)
        order_id = self.store.create_order(task, workpiece=workpiece, order=data,
                                           requested_by=requested_by, needs_approval=manual)
        self._spawn(order_id)
        return self.store.order(order_id)

    def _order_input(self, task: str | None, order: Order | None
                     ) -> tuple[str, dict[str, Any] | None]:
        """The task text and the order as data, an order checked against the twin at once
        (:class:`~flexprod.errors.OrderError`: nothing is stored or planned)."""
        if not self._started:
            raise MesError("the MES is not started")
        data = None
        if order is not None:
            order = check_order(order, self.twin.description)
            data = order.model_dump(mode="json")
            task = task or order.task or order_text(self.twin.description, order)
        if task is None or not task.strip():
            raise MesError("an order needs a task text or an order")
        return task.strip(), data

    async def preview(self, task: str | None, workpiece: str | None = None,
                      order: Order | None = None) -> list[ProcessPlan]:
        """What the manager would plan for this order now, verified against the twin and
        the live plant, without storing or claiming anything: the plan someone (a person, an
        MCP host) looks at before submitting. A refusal is a plan with outcome ``refused``."""
        task, data = self._order_input(task, order)
        row = {"task": task, "order": data, "kind": "order"}
        try:
            planned = await self._manager_plans(row, workpiece)
        except PlanRefused as exc:
            return [ProcessPlan(outcome="refused", task=task, reason=exc.reason,
                                violations=exc.violations,
                                kind="stock" if isinstance(exc, _NotAvailable) else None)]
        except AgentError as exc:
            raise MesError(f"the manager agent failed: {exc}") from exc
        first = planned.plans[0]
        if first.outcome == "refused" and first.kind == "stock" and planned.claimed:
            first = first.model_copy(update={"reason": f"{first.reason}; {self._holders()}"})
        return [first, *planned.plans[1:]]

    async def _manager_plans(self, order: dict[str, Any], requested: str | None,
                             order_id: int | None = None) -> _Planned:
        """The manager's plans for ``order`` (``order_id``: if stored) on the live plant as
        other orders leave it: their pieces are no stock, and a held or failed order's stay
        where they are, blocking their modules (running orders' pieces will move on).
        :class:`PlanRefused` as the manager refuses, or if ``requested`` is not free."""
        live = await self.mirror.state()
        claimed = self.store.claimed_workpieces(exclude_order=order_id)
        if requested is not None and (requested in claimed or requested not in live.workpieces):
            why = "another order works on it" if requested in claimed else "it is not in the plant"
            raise _NotAvailable(f"workpiece {requested} is not available ({why})")
        held = self.store.claimed_workpieces(exclude_order=order_id, states=STUCK)
        view = planning_view(live, claimed - held, requested)
        down = modules_down(await self.mirror.bodies(sync=False), StepFailure(""))
        plans = await self._agent(self._plan_order, order, view, held, down,
                                  long=len(order["task"]) > _LONG_TASK_CHARS)
        if requested is not None and plans and plans[0].outcome == "refused" \
                and plans[0].kind == "stock":
            clash = _requested_clash(live, requested, plans[0])
            if clash is not None:
                plans[0] = plans[0].model_copy(update={"reason": clash})
        return _Planned(plans, live, claimed, held)

    def _holders(self) -> str:
        """Which orders hold which workpieces (a stock refusal may be only for now)."""
        rows = [o for o in self.store.orders(ACTIVE_STATES + STUCK) if o["workpiece"]]
        held = ", ".join(f"{o['workpiece']} by order {o['parent_id'] or o['id']} "
                         f"({o['state']})" for o in rows[:10])
        more = f" and {len(rows) - 10} more" if len(rows) > 10 else ""
        return f"other orders hold workpieces: {held}{more}"

    async def approve(self, order_id: int, *, by: str | None = None) -> dict[str, Any]:
        """Let an order that awaits approval run (MesError if it needs none or has ended)."""
        order = self.store.order(order_id)
        if order["state"] in TERMINAL_STATES:
            raise MesError(f"order {order_id} is already {order['state']}")
        if order["approval"] == "approved":
            raise MesError(f"order {order_id} is already approved")
        self.store.approve(order_id, by)
        self._emit(order_id, "mes", "approved", f"Order {order_id} approved{_by(by)}.")
        await self._notify_finished()
        return self.store.order(order_id)

    async def wait(self, order_id: int, timeout_s: float | None = None) -> dict[str, Any]:
        """Until the order is in a terminal state; returns its detail."""
        cond = self._finished
        if cond is None:
            raise MesError("the MES is not started")

        def finished() -> bool:
            return self.store.order(order_id)["state"] in TERMINAL_STATES

        async with cond:
            await asyncio.wait_for(cond.wait_for(finished), timeout_s)
        return self.detail(order_id)

    def detail(self, order_id: int) -> dict[str, Any]:
        """The order's record with its jobs, the workpieces it made and its ``summary``."""
        detail = self.store.detail(order_id)
        jobs = [self.store.detail(j["id"]) for j in self.store.jobs(order_id)]
        if jobs:
            detail["job_details"] = jobs
        detail["summary"] = order_summary(detail, self.twin.description)
        detail.pop("job_details", None)
        detail["jobs"] = [{k: v for k, v in j.items() if k in ("id", "state", "reason",
                                                                "workpiece", "task")}
                          for j in jobs]
        detail["workpieces"] = [p["id"] for p in detail["summary"]["products"]]
        detail["kind"] = detail.get("refusal_kind")
        detail["understood"] = None
        if detail.get("order"):
            with contextlib.suppress(ValueError):
                detail["understood"] = order_text(self.twin.description,
                                                  Order.model_validate(detail["order"]))
        return detail

    async def cancel(self, order_id: int, *, by: str | None = None) -> dict[str, Any]:
        """Cancel an order (and its jobs): at once if it has not started, else after its
        current step. ``by``: who asked (the audit trail)."""
        order = self.store.order(order_id)
        if order["state"] == "held":  # its workpiece goes back to storage first
            return await self.recover(order_id, finish=False, by=by)
        if order["state"] in TERMINAL_STATES:
            raise MesError(f"order {order_id} is already {order['state']}")
        self.store.request_cancel(order_id)
        for job in self.store.jobs(order_id):
            if job["state"] not in TERMINAL_STATES:
                self.store.request_cancel(job["id"])
        await self._notify_finished()  # an order that waits sees the request at once
        self.store.add_event(order_id, "mes", "cancel", f"Cancellation of order {order_id} "
                             f"requested{_by(by)}.")
        return self.store.order(order_id)

    async def recover(self, order_id: int, *, finish: bool = True, by: str | None = None
                      ) -> dict[str, Any]:
        """Run a recovery plan for a held order, from the live state: finish the order if
        the plant can now (``finish``), else bring its workpiece back to storage (and, for a
        cancel, end the order ``cancelled``). Returns the order (it runs in the background)."""
        order = self.store.order(order_id)
        if order["state"] != "held":
            raise MesError(f"order {order_id} is {order['state']}; only a held order can be "
                           "recovered")
        if order["kind"] == "task" and self.store.jobs(order_id):
            raise MesError(f"order {order_id} has jobs; recover each held job")
        if not finish:
            self.store.request_cancel(order_id)
        self.store.set_state(order_id, "running", "recovery requested")
        self._emit(order_id, "mes", "recover", f"Recovery of order {order_id} requested"
                   + _by(by) + ("." if finish else " with its cancellation."))
        self._spawn(order_id, self._run_recovery(order_id, finish))
        return self.store.order(order_id)

    async def _run_recovery(self, order_id: int, finish: bool) -> None:
        """Plan the recovery from the live state, then run it like any running order."""
        steps = self.store.steps(order_id)
        last = max((s["idx"] for s in steps if s["state"] != "pending"), default=-1)
        failure = StepFailure("recovery requested", "refused")
        action = "rework" if finish else "return_to_storage"
        wp = await self._stored_piece(order_id, last) if not finish else None
        if wp is not None:
            where = await self._snapshot(order_id)
            self._finish(order_id, "cancelled", f"cancelled; {wp} is in storage ({where})")
            await self.locks.leave(order_id)
            await self._notify_finished()
            return
        route = None
        try:
            route = await self._recover(order_id, last, _Held(failure.text, failure),
                                        actions=[action, "return_to_storage"])
        except FlexprodError as exc:
            await self._fail(order_id, str(exc))
        if route is None:  # held again (with its alert), or failed
            await self.locks.leave(order_id)
            await self._notify_finished()
            return
        await self._run_order(order_id)

    async def _stored_piece(self, order_id: int, idx: int) -> str | None:
        """The workpiece of the order's step ``idx`` if it rests in storage (a cancel of a
        held order then has nothing to bring back); None if not, or if the plant cannot be
        read (the recovery then says so)."""
        wp = self._step_workpiece(order_id, max(idx, 0))
        try:
            stored = wp is not None and already_stored(self.twin, await self.mirror.state(), wp)
        except FlexprodError:
            return None
        return wp if stored else None

    async def run_skill(self, module: str, skill: str, params: dict[str, Any], *,
                        requested_by: str | None = None) -> dict[str, Any]:
        """A skill service call: the operator agent of ``module`` plans and executes one skill.

        Recorded as an order of kind ``skill`` with one step, run alone (exclusively), since
        a single skill does not say where its workpiece comes from or goes next.
        """
        mod = self.twin.description.module(module)
        if mod is None:
            raise MesError(f"the twin has no module {module!r}")
        if mod.skill(skill) is None:
            raise MesError(f"module {module} has no skill {skill!r} "
                           f"(skills: {', '.join(s.id for s in mod.skills)})")
        step = SkillStep(skill=skill, module=module, params=params,
                         explanation=f"skill service call {skill} on {module}")
        state = await self.mirror.state()  # before the order exists: it may fail
        wp = workpiece_of(self.twin.description, state, step)
        order_id = self.store.create_order(f"skill {skill} on {module}", kind="skill",
                                           requested_by=requested_by)
        row = step.model_dump(mode="json")
        plan = {"outcome": "planned", "task": f"skill {skill} on {module}", "steps": [row],
                "backend": "skill service"}
        self.store.set_plan(order_id, plan, [row], wp)
        self._spawn(order_id)
        return await self.wait(order_id)

    # --- one order ------------------------------------------------------------------------

    def _emit(self, order_id: int | None, source: str, kind: str, message: str,
              data: Any = None, plant_time_s: float | None = None) -> None:
        self.store.add_event(order_id, source, kind, message, data, plant_time_s)
        for fn in self.listeners:
            with contextlib.suppress(Exception):
                fn({"order": order_id, "source": source, "kind": kind, "message": message})

    async def _notify_finished(self) -> None:
        if self._finished is not None:
            async with self._finished:
                self._finished.notify_all()

    @staticmethod
    def _step_models(rows: list[dict[str, Any]]) -> list[SkillStep]:
        return [SkillStep(skill=r["skill"], module=r["module"], params=r.get("params") or {},
                          explanation=r.get("explanation") or "") for r in rows]

    @property
    def _uses_model(self) -> bool:
        """Agents that do not say are taken for a model (in a thread, shown everything)."""
        return bool(getattr(self.agents, "uses_model", True))

    async def _agent(self, fn: Callable[..., Any], *args: Any, long: bool = False) -> Any:
        """Run an agent so that it never holds up another order: a model (which waits on
        its server) in a thread of its own, as is built-in work on a ``long`` task; the
        built-in search of a step, a few milliseconds of Python, right here (a thread would
        only add the hand-over of the interpreter lock to every step)."""
        if not self._uses_model and not long:
            return fn(*args)
        return await asyncio.to_thread(fn, *args)

    async def _run_order(self, order_id: int) -> None:
        try:
            order = self.store.order(order_id)
            if order["state"] in ("received", "waiting"):
                if order["cancel_requested"]:
                    self._finish(order_id, "cancelled", "cancelled before it was planned")
                    return
                if order["kind"] == "skill":  # its plan is written at once; the MES died
                    self._finish(order_id, "failed", "the skill service call was interrupted "
                                 "before its step was stored")
                    return
                while (planned := await self._plan(order_id)) == "wait":
                    await self._until_an_order_ends(order_id)
                    if self.store.order(order_id)["cancel_requested"]:
                        self._finish(order_id, "cancelled", "cancelled while it waited")
                        return
                if planned != "run":
                    return
            if not await self._approved(order_id):
                return
            if self.store.jobs(order_id):
                await self._follow_jobs(order_id)
                return
            route, _ = self._route_now(order_id)
            if order["kind"] == "skill" and not route.exclusive:
                route = dataclasses.replace(route, exclusive="a lone skill service call")
            async with self._admission(route, order_id):
                await self._execute(order_id, route)
        except asyncio.CancelledError:
            raise
        except FlexprodError as exc:
            await self._fail(order_id, str(exc))
        except Exception as exc:  # a bug must not kill the MES; the order says what happened
            log.exception("order %s failed", order_id)
            await self._fail(order_id, f"internal error: {exc!r}")
        finally:
            if not asyncio.current_task().cancelling():  # type: ignore[union-attr]
                await self.locks.leave(order_id)
                await self._notify_finished()

    async def _approved(self, order_id: int) -> bool:
        """Whether a planned order may run: at once if it needs no approval; else it waits
        (``awaiting_approval``, its plan visible) until it is approved or discarded. A job
        waits for the approval of its order."""
        order = self.store.order(order_id)
        gate = self.store.order(order["parent_id"]) if order["parent_id"] else order
        if gate["approval"] != "required":
            return True
        if order["state"] != "awaiting_approval" and not order["parent_id"]:
            self.store.set_state(order_id, "awaiting_approval")
            self._emit(order_id, "mes", "awaiting_approval",
                       f"Order {order_id} is planned and awaits approval.")
        cond = self._finished
        assert cond is not None

        def decided() -> bool:
            row = self.store.order(gate["id"])
            return row["approval"] != "required" or bool(row["cancel_requested"]) \
                or bool(self.store.order(order_id)["cancel_requested"])

        async with cond:
            await cond.wait_for(decided)
        if self.store.order(order_id)["cancel_requested"] or \
                self.store.order(gate["id"])["cancel_requested"]:
            self._finish(order_id, "cancelled", "discarded before it ran")
            return False
        if not order["parent_id"]:
            self.store.set_state(order_id, "running" if self.store.jobs(order_id)
                                 else "planned")
        return True

    @contextlib.asynccontextmanager
    async def _admission(self, route: Route, order_id: int) -> AsyncIterator[None]:
        if route.exclusive:
            self._emit(order_id, "mes", "info", f"Order {order_id} runs alone: "
                       f"{route.exclusive}.")
            async with self.gate.exclusive():
                yield
        else:
            async with self.gate.shared():
                yield

    async def _fail(self, order_id: int, reason: str) -> None:
        """The order failed: say where its workpiece is (it stays claimed, like a held
        order's, so that no later order takes it for stock)."""
        where = None
        with contextlib.suppress(FlexprodError):
            where = await self._snapshot(order_id)
        self._finish(order_id, "failed", reason + (f"; the workpiece is at {where}"
                                                   if where else ""))

    def _finish(self, order_id: int, state: str, reason: str | None) -> None:
        self.store.set_state(order_id, state, reason)  # type: ignore[arg-type]
        what = "Job" if self.store.order(order_id)["kind"] == "job" else "Order"
        text = f"{what} {order_id} {state}" + (f": {reason}" if reason else ".")
        self._emit(order_id, "mes", state, text if text.endswith(".") else text + ".")

    async def _until_an_order_ends(self, order_id: int) -> None:
        """Wait until some other order finishes (it may give its stock back)."""
        cond = self._finished
        assert cond is not None
        ended = {o["id"] for o in self.store.orders(TERMINAL_STATES)}

        def changed() -> bool:
            return bool({o["id"] for o in self.store.orders(TERMINAL_STATES)} - ended) or \
                bool(self.store.order(order_id)["cancel_requested"])

        async with cond:
            await cond.wait_for(changed)

    def _plan_order(self, order: dict[str, Any], view: PlantState,
                    exclude: set[str] | None = None,
                    avoid: frozenset[str] = frozenset()) -> list[ProcessPlan]:
        """The manager's plans for every workpiece of the order, never from a piece in
        ``exclude``, around the modules in ``avoid`` (down) where the plant allows (agents
        without ``plan_order`` plan one workpiece from the task)."""
        data = order.get("order")
        given = None
        if data and order["kind"] == "job":  # a job planned again after a restart
            given = Order(products=[ProductOrder.model_validate(data)], task=order["task"])
        elif data:
            given = Order.model_validate(data)
        plan_order = getattr(self.agents, "plan_order", None)
        if plan_order is None:
            return [self.agents.plan_task(order["task"], self.twin, view)]
        extra: dict[str, Any] = {"exclude": exclude} if exclude else {}
        if avoid:
            extra["avoid"] = avoid
        return list(plan_order(order["task"], self.twin, view, given, **extra))

    def _blocked_by_held(self, plans: list[ProcessPlan], live: PlantState,
                         held: set[str]) -> str | None:
        """A module the plans need whose working place holds a held order's workpiece."""
        for plan in plans:
            for step in plan.steps:
                mod = self.twin.description.module(step.module)
                holder = live.places.get(step.module, {}).get(mod.working_place) if mod else None
                if holder in held:
                    owner = next((o for o in self.store.orders(STUCK)
                                  if o["workpiece"] == holder), None)
                    what = f"{owner['state']} order {owner['id']}" if owner else "an order"
                    return f"{step.module} holds {holder} of {what}; recover that workpiece"
        return None

    async def _plan(self, order_id: int) -> str:
        """The manager agent plans the order: ``run``, ``wait`` (for stock other orders
        hold) or ``stop`` (refused or failed; the order is finished).

        The agent works outside the planning lock, so that a slow model (or a long task)
        never holds up the planning of other orders; its plan is adopted under the lock
        if no other order claimed workpieces meanwhile, else it plans again. After
        :data:`_OPTIMISTIC_PLANS` such rounds it plans holding the lock, as one at a time.
        """
        assert self._planning is not None
        order = self.store.order(order_id)
        for _ in range(_OPTIMISTIC_PLANS):
            claims = self._claims
            outcome = await self._plan_once(order_id, order, claims)
            if outcome is not None:
                return outcome
        async with self._planning:
            outcome = await self._plan_once(order_id, order, None)
        assert outcome is not None
        return outcome

    async def _plan_once(self, order_id: int, order: dict[str, Any],
                         claims: int | None) -> str | None:
        """One round of :meth:`_plan`; None when another order claimed workpieces while the
        agent planned (``claims``: the claim count it started from; None: the lock is held)."""
        assert self._planning is not None
        try:
            planned = await self._manager_plans(order, order["requested_workpiece"], order_id)
        except PlanRefused as exc:
            self._finish(order_id, "refused", exc.reason)
            return "stop"
        except AgentError as exc:
            self._finish(order_id, "failed", f"the manager agent failed: {exc}")
            return "stop"
        plans, live, held = planned.plans, planned.live, planned.held
        first = plans[0]
        if first.outcome != "planned" or not first.steps:
            self.store.set_plan_only(order_id, first.model_dump(mode="json"))
            self.store.set_order(order_id, _dump(first.order), first.kind)
            if first.kind == "stock" and await self._stock_is_held(order, live, order_id):
                return self._wait(order_id, first.reason or "")
            self._finish(order_id, "refused", first.reason or "the task cannot be done")
            return "stop"
        async with contextlib.nullcontext() if claims is None else self._planning:
            if claims is not None and claims != self._claims:
                return None  # its workpiece may be another order's now: plan again
            self.store.set_order(order_id, _dump(first.order))
            blocked = self._blocked_by_held(plans, live, held)
            if blocked is not None:
                return self._wait(order_id, blocked, what="a module")
            if len(plans) == 1:
                self._store_plan(order_id, first, live)
            else:
                self._make_jobs(order_id, order, plans, live)
            self._claims += 1
        return "run"

    async def _stock_is_held(self, order: dict[str, Any], live: PlantState,
                             order_id: int) -> bool:
        """Whether the order could be planned if running orders gave their pieces back (from
        the piece it names, if it names one)."""
        held = self.store.claimed_workpieces(exclude_order=order_id, states=STUCK)
        view = planning_view(live, set(), order["requested_workpiece"])
        plans = await self._agent(self._plan_order, order, view, held,
                                  long=len(order["task"]) > _LONG_TASK_CHARS)
        return bool(plans) and plans[0].outcome == "planned"

    def _wait(self, order_id: int, why: str, what: str = "stock") -> str:
        reason = f"waiting for {what} that other orders hold ({why})"
        if self.store.order(order_id)["state"] != "waiting":
            self.store.set_state(order_id, "waiting", reason)
            self._emit(order_id, "mes", "waiting", f"Order {order_id} waits: {reason}.")
        return "wait"

    def _store_plan(self, order_id: int, plan: ProcessPlan, live: PlantState) -> None:
        steps = [s.model_dump(mode="json") for s in plan.steps]
        self.store.set_plan(order_id, plan.model_dump(mode="json"), steps, plan.workpiece)
        chain = " – ".join(f"({s.skill})" for s in plan.steps)
        self._emit(order_id, "manager", "plan",
                   f"Manager agent ({plan.backend}) planned {len(plan.steps)} steps for "
                   f"{plan.workpiece}: {chain}", {"rounds": plan.rounds})
        if plan.workpiece:
            where = live.location(plan.workpiece)
            if where is not None:
                self.store.record_location(plan.workpiece, where.module, where.place,
                                           order_id=order_id)

    def _make_jobs(self, order_id: int, order: dict[str, Any], plans: list[ProcessPlan],
                   live: PlantState) -> None:
        """One job per workpiece; they run side by side like orders (the locks keep them
        apart) and the order follows them."""
        head = plans[0]
        self.store.set_plan_only(order_id, head.model_dump(mode="json")
                                 | {"steps": [], "workpieces": [p.workpiece for p in plans]})
        # an order awaiting approval has not started (its start time is its approval's)
        waits = self.store.order(order_id)["approval"] == "required"
        self.store.set_state(order_id, "planned" if waits else "running")
        self._emit(order_id, "manager", "plan",
                   f"Manager agent ({head.backend}) planned {len(plans)} workpieces: "
                   + ", ".join(str(p.workpiece) for p in plans), {"rounds": head.rounds})
        for n, plan in enumerate(plans, start=1):
            job = self.store.create_order(f"{order['task']} (workpiece {n} of {len(plans)})",
                                          kind="job", parent=order_id,
                                          order=_dump(plan.product))
            self._store_plan(job, plan, live)
            self._spawn(job)

    async def _follow_jobs(self, order_id: int) -> None:
        """Until every job has ended; the order ends as its worst job did."""
        cond = self._finished
        assert cond is not None

        def ended() -> bool:
            return all(j["state"] in TERMINAL_STATES for j in self.store.jobs(order_id))

        async with cond:
            await cond.wait_for(ended)
        jobs = self.store.jobs(order_id)
        for state in ("failed", "held", "cancelled", "refused"):
            bad = [j for j in jobs if j["state"] == state]
            if bad:
                why = "; ".join(f"job {j['id']} ({j['workpiece']}): {j['reason']}" for j in bad)
                self._finish(order_id, "held" if state == "refused" else state, why)
                return
        self._finish(order_id, "done", None)

    async def _execute(self, order_id: int, route: Route) -> None:
        if self.store.order(order_id)["state"] != "running":
            self.store.set_state(order_id, "running")
        while True:
            order, steps = self.store.order(order_id), self.store.steps(order_id)
            first, pos = _segment_start(order), _next_step(steps)
            if pos >= len(steps):
                break
            # a workpiece on its way back to storage is brought back even if cancelled
            returning = bool((_segments(order) or [{}])[-1].get("returns"))
            for i in range(pos, len(steps)):
                if self.store.order(order_id)["cancel_requested"] and not returning:
                    await self._stop(order_id, i, "cancelled", f"cancelled by request before "
                                     f"step {i + 1}")
                    return
                held = await self._step_in_route(order_id, route, i - first, steps[i])
                if held is not None:
                    new_route = await self._recover(order_id, i, held)
                    if new_route is None:
                        return
                    route = new_route
                    break
        segments = _segments(self.store.order(order_id))
        if segments and segments[-1].get("returns") and \
                self.store.order(order_id)["cancel_requested"]:
            where = await self._snapshot(order_id)
            self._finish(order_id, "cancelled", f"cancelled; {segments[-1].get('workpiece')} "
                         f"was brought back to storage ({where})")
            return
        if segments and segments[-1].get("returns"):  # the first failure is the cause
            await self._alert(order_id, segments[0].get("cause", "unknown"),
                              f"{segments[0].get('failure', 'a step failed')}; "
                              f"{segments[-1].get('workpiece')} was brought back to storage")
            return
        missing, seen = await self._product_missing(order_id)
        if missing is not None:
            where = await self._snapshot(order_id)
            self._finish(order_id, "held", f"the product was not observed as ordered: "
                         f"{missing}" + (f"; the workpiece is at {where}" if where else ""))
            return
        await self._snapshot(order_id, seen)
        self._finish(order_id, "done", None)

    async def _step_in_route(self, order_id: int, route: Route, j: int, row: dict[str, Any]
                             ) -> _Held | None:
        """Take the modules step ``j`` of the route needs, run it, give back what it left."""
        entered, mover = route.enter[j], route.mover[j]
        if entered is not None:
            await self.locks.enter(order_id, route, entered)
        if mover is not None:
            await self.locks.take(order_id, mover)
        try:
            await self._run_step(order_id, row)
        except _Held as held:
            return held
        await self.locks.release(order_id, [mover, route.leave[j]])
        if mover is not None and entered is None:  # shipped: it left the area
            await self.locks.moved(order_id, route, len(route.visits))
        return None

    # --- recovery ---------------------------------------------------------------------------

    def _route_now(self, order_id: int) -> tuple[Route, int]:
        """The route of the segment the order runs now, and the index of its first step."""
        order = self.store.order(order_id)
        steps = self._step_models(self.store.steps(order_id))
        segs = _segments(order)
        if not segs:
            return route_of(steps, self.twin.description), 0
        first = int(segs[-1]["from_step"])
        return route_of(steps[first:], self.twin.description, segs[-1].get("start")), first

    def _step_workpiece(self, order_id: int, idx: int) -> str | None:
        """The workpiece step ``idx`` is about (a recovery may change it: scrap)."""
        order = self.store.order(order_id)
        wp = order["workpiece"]
        for seg in _segments(order):
            for first, piece in [(seg["from_step"], seg.get("workpiece"))] + [
                    (seg["from_step"] + k, p) for k, p in seg.get("parts", [])]:
                if first <= idx and piece:
                    wp = piece
        return wp

    async def _recover(self, order_id: int, idx: int, held: _Held,
                       actions: list[str] | None = None) -> Route | None:
        """Choose a recovery for the failed step ``idx`` from the live state and the twin's
        policies (or ``actions``), store it as a new segment and return its route; else
        hold the order."""
        failure = held.failure
        order = self.store.order(order_id)
        self.store.supersede(order_id, idx)
        if actions is None:
            self.store.set_step(order_id, idx, "failed", reason=str(held))
        wp = self._step_workpiece(order_id, idx)
        try:
            live = await self.mirror.state()
            bodies = await self.mirror.bodies(sync=False)
        except FlexprodError as exc:
            await self._alert(order_id, failure.cause, f"{held}; the plant could not be read "
                              f"for a recovery: {exc}")
            return None
        if wp is None or order["kind"] == "skill":
            await self._alert(order_id, failure.cause, str(held))
            return None
        done = self._step_models([s for s in self.store.steps(order_id)
                                  if s["state"] == "done"])
        history = _segments(order)
        assert self._planning is not None
        async with self._planning:
            claimed = self.store.claimed_workpieces(exclude_order=order_id)
            found, why = choose_recovery(
                self.twin, live, failure, product=self._product_order(order), workpiece=wp,
                done=done, history=history, down=modules_down(bodies, failure),
                claimed=claimed, returning=bool(history and history[-1].get("returns")),
                actions=actions)
            if found is None:
                await self._alert(order_id, failure.cause, f"{held}; no recovery: {why}")
                return None
            route = self._store_recovery(order_id, idx, found, failure, live)
        if found.action == "wait_retry":
            n = sum(1 for seg in history if seg.get("action") == "wait_retry")
            await asyncio.sleep(self.twin.description.recovery.backoff.delay(
                n, failure.retry_after_s))
        if not await self.locks.reroute(order_id, route, self.config.call_timeout_s):
            await self._alert(order_id, failure.cause, f"{held}; the recovery plan could not "
                              "be admitted (other orders block its modules)")
            return None
        return route

    def _store_recovery(self, order_id: int, idx: int, found: Recovery, failure: StepFailure,
                        live: PlantState) -> Route:
        ref = live.location(found.workpiece)
        start = ref.module if ref is not None and ref.module else None
        mod = self.twin.description.module(start) if start else None
        if mod is not None and ref is not None and ref.place != mod.working_place:
            start = None  # in a storage slot: the plan retrieves it first
        rows = [s.model_dump(mode="json") for s in found.steps]
        self.store.add_segment(order_id, idx, rows, {
            "action": found.action, "cause": failure.cause, "failure": failure.text,
            "workpiece": found.workpiece, "start": start, "returns": found.returns,
            "parts": found.parts}, found.product)
        chain = " – ".join(f"({s.skill})" for s in found.steps)
        self._emit(order_id, "mes", "recovery",
                   f"Recovery of order {order_id} ({failure.cause}): {found.action}, "
                   f"{found.note}: {chain}.",
                   {"action": found.action, "cause": failure.cause, "steps": rows,
                    "workpiece": found.workpiece})
        return route_of(found.steps, self.twin.description, start)

    def _product_order(self, order: dict[str, Any]) -> ProductOrder | None:
        data = order.get("order")
        if not data:
            return None
        if order["kind"] == "job":
            return ProductOrder.model_validate(data)
        products = Order.model_validate(data).products
        return products[0] if len(products) == 1 else None

    async def _alert(self, order_id: int, cause: str, reason: str) -> None:
        """Hold the order and raise an alert naming the cause and where every workpiece it
        touched is now."""
        order = self.store.order(order_id)
        pieces = [p for p in dict.fromkeys(
            [order["workpiece"], *[seg.get("workpiece") for seg in _segments(order)]]) if p]
        places: dict[str, str] = {}
        with contextlib.suppress(FlexprodError):
            live = await self.mirror.state()
            for wp in pieces:
                ref = live.location(wp)
                places[wp] = "an unknown place" if ref is None else (
                    ref.place if ref.module is None else f"{ref.module}/{ref.place}")
        await self._snapshot(order_id)
        where = "; ".join(f"{wp} is at {place}" for wp, place in places.items())
        self._emit(order_id, "mes", "alert", f"Order {order_id} needs attention ({cause}): "
                   f"{reason}" + (f"; {where}" if where else "") + ".",
                   {"cause": cause, "workpieces": places})
        self.store.cancel_pending_steps(order_id)  # a restart must not run them
        self._finish(order_id, "held", reason + (f"; {where}" if where else ""))

    async def _stop(self, order_id: int, idx: int, state: str, reason: str) -> None:
        """End the order at step ``idx`` as held/cancelled, noting where the workpiece is."""
        self.store.supersede(order_id, idx)  # calls planned but never to be sent
        where = await self._snapshot(order_id)
        if where:
            reason += f"; the workpiece is at {where}"
        self.store.set_step(order_id, idx, "failed" if state == "held" else "cancelled",
                            reason=reason)
        self._finish(order_id, state, reason)

    def _remember_product(self, order_id: int, state: PlantState) -> None:
        """Store the order's workpiece as the live state shows it.

        Done at every step's planning too, so that a product that has left the production
        area (where no status service shows it) is still known by its last seen features.
        """
        wp = self.store.workpiece(order_id)
        ref = state.location(wp) if wp is not None else None
        if wp is None or ref is None or wp not in state.workpieces:
            return
        product = state.workpieces[wp].to_dict()
        product["location"] = {"module": ref.module, "place": ref.place}
        self.store.set_product(order_id, product)

    async def _snapshot(self, order_id: int, seen: PlantState | None = None) -> str | None:
        """Read the order's workpiece from the live plant (or what was just ``seen`` of it);
        store it; return its place."""
        wp = self.store.workpiece(order_id)
        if wp is None:
            return None
        try:
            state = seen if seen is not None else await self.mirror.state()
        except ExecutionError:
            last = self.store.location(wp)
            return None if last is None else _place_text(last["module"], last["place"])
        ref = state.location(wp)
        data = state.workpieces.get(wp)
        if ref is None:  # not in any module: it left the production area (or is lost)
            last = self.store.location(wp)
            module, place = (last["module"], last["place"]) if last else (None, "unknown")
        else:
            module, place = ref.module, ref.place
        self.store.record_location(wp, module, place, order_id=order_id)
        if data is not None:
            self._remember_product(order_id, state)
        elif module is None:
            old = self.store.order(order_id).get("product") or {"id": wp}
            old["location"] = {"module": None, "place": place}
            self.store.set_product(order_id, old)
        return _place_text(module, place)

    # --- one step ---------------------------------------------------------------------------

    async def _run_step(self, order_id: int, row: dict[str, Any]) -> None:
        """Carry out one skill step (resuming its calls if it had begun); raise _Held."""
        idx = row["idx"]
        step = self._step_models([row])[0]
        calls = self.store.calls(order_id, idx)
        round_ = max((c["round"] for c in calls), default=0)
        if round_ == 0:
            round_ = 1
            self._emit(order_id, "mes", "step_start", f"Step {idx + 1} ({step.skill} on "
                       f"{step.module}) starts: {step.explanation or step.skill}.")
            await self._operator_plan(order_id, idx, step, round_)
        elif row["state"] != "running":
            self.store.set_step(order_id, idx, "running")
        while True:
            failure = await self._run_round(order_id, idx, round_)
            if failure is None:
                failure = await self._effect_missing(order_id, idx, step, round_)
            if failure is None:
                with self.store.batch("end a step"):
                    self.store.set_step(order_id, idx, "done", rounds=round_)
                    self._emit(order_id, "mes", "step",
                               f"Step {idx + 1} ({step.skill} on {step.module}) done.")
                return
            if round_ > self.config.replans or failure.cause in NO_REPLAN:
                raise _Held(f"step {idx + 1} ({step.skill} on {step.module}) failed: "
                            f"{failure.text}", failure)
            self.store.supersede(order_id, idx)
            round_ += 1
            self._emit(order_id, "mes", "replan", f"Step {idx + 1}: {failure.text}; the "
                       f"operator agent of {step.module} re-plans from the live state.")
            try:
                await self._operator_plan(order_id, idx, step, round_)
            except _Held as held:  # the cause is still the call's failure
                raise _Held(f"{held}; after {failure.text}", failure) from held

    def _call_events(self, order_id: int, idx: int | None = None,
                     round_: int | None = None) -> list[dict[str, Any]]:
        """The plant events the order's answered calls carried (of one step and round)."""
        return [ev for c in self.store.calls(order_id, idx) if c["state"] == "done"
                and (round_ is None or c["round"] == round_)
                for ev in ((c.get("result") or {}).get("events") or []) if isinstance(ev, dict)]

    async def _effect_missing(self, order_id: int, idx: int, step: SkillStep,
                              round_: int) -> StepFailure | None:
        """Observe the modules the step touched; the missing effect, or ``None``."""
        wp = self._step_workpiece(order_id, idx)
        if wp is None:
            return None
        seen = await self._observed(observed_modules(self.twin.description, step))
        problems = effect_problems(self.twin.description, step, wp, seen,
                                   self._call_events(order_id, idx, round_))
        if not problems:
            return None
        text = "effect_missing: " + "; ".join(problems)
        self._emit(order_id, "mes", "effect_missing", f"Step {idx + 1} ({step.skill} on "
                   f"{step.module}): the calls were answered, but {'; '.join(problems)}.")
        return StepFailure(text, "effect_missing", step.module)

    async def _observed(self, modules: list[str]) -> PlantState:
        """The state of ``modules`` after a step: the status the calls' answers carried
        (taken inside the plant at each call's end) where it is still current, read where a
        call moved a workpiece from or to the module (see :mod:`flexprod.mes.mirror`; the
        order holds these modules, so nobody else changed them)."""
        return state_from_statuses(await self.mirror.bodies(modules, sync=False))

    async def _product_missing(self, order_id: int) -> tuple[str | None, PlantState | None]:
        """Observe the product at the end against the order's product line; what differs,
        and the state seen (the modules the last step touched)."""
        order = self.store.order(order_id)
        data, wp = order.get("order"), order["workpiece"]
        if not data or wp is None:
            return None, None
        product = ProductOrder.model_validate(data) if order["kind"] == "job" else \
            Order.model_validate(data).products[0]
        steps = self.store.steps(order_id)
        if not steps:
            return None, None
        last = self._step_models(steps[-1:])[0]
        seen = await self._observed(observed_modules(self.twin.description, last))
        problems = product_problems(self.twin.description, product, wp, seen,
                                    self._call_events(order_id))
        return "; ".join(problems) or None, seen

    async def _operator_plan(self, order_id: int, idx: int, step: SkillStep,
                             round_: int) -> None:
        model = self._uses_model
        # the built-in operator plans on the modules the step touches (the order holds
        # them); a model is shown the whole plant and the module's recent events
        state = await (self.mirror.state() if model else self._touched_state(
            order_id, idx, step, replan=round_ > 1))
        self._remember_product(order_id, state)
        if round_ > 1 and self._made_before(order_id, idx, step, round_, state):
            await self._plan_release(order_id, idx, step, round_, state)
            return
        try:
            calls, state = await self._release_first(step, state)
            events: list[str] = []
            if model:
                try:  # context for a model, not a condition of the step
                    events = await self.plant.recent_events(step.module)
                except ExecutionError as exc:
                    log.warning("order %s: %s", order_id, exc)
            try:
                plan: OperatorPlan = await self._agent(self.agents.plan_skill, step,
                                                       self.twin, state, events)
            except AgentError:
                if model:
                    raise
                calls, state = await self._release_first(step, await self.mirror.state())
                plan = await self._agent(self.agents.plan_skill, step, self.twin, state, events)
        except AgentError as exc:
            why = str(exc)
            if isinstance(exc, PlanRefused) and exc.violations:
                why += " (" + "; ".join(exc.violations) + ")"
            raise _Held(f"step {idx + 1} ({step.skill} on {step.module}): the operator agent "
                        f"found no plan: {why}") from exc
        for call in plan.calls:
            expected = self.twin.url(step.module, call.action)
            if call.url != expected or call.url not in self.twin.allowed_urls:
                raise _Held(f"step {idx + 1}: the operator planned {call.url!r}, which is not "
                            f"the twin's URL of {step.module}.{call.action}")
            calls.append({"module": step.module, "functionality": call.action,
                          "url": call.url, "params": call.params,
                          "description": call.description})
        names = ", ".join(c["functionality"] for c in calls) or "nothing to do"
        plural = "" if len(calls) == 1 else "s"
        self._store_calls(order_id, idx, step, round_, calls, plan.backend,
                          f"Operator agent of {step.module} planned {step.skill} as "
                          f"{len(calls)} call{plural}: {names}.")

    def _store_calls(self, order_id: int, idx: int, step: SkillStep, round_: int,
                     calls: list[dict[str, Any]], backend: str, message: str) -> None:
        """A round's calls, the step running and the plan's event, in one commit."""
        with self.store.batch("store an operator plan"):
            self.store.add_calls(order_id, idx, round_, calls)
            self.store.set_step(order_id, idx, "running", rounds=round_)
            self._emit(order_id, f"operator:{step.module}", "plan", message,
                       {"round": round_, "backend": backend})

    def _made_before(self, order_id: int, idx: int, step: SkillStep, round_: int,
                     state: PlantState) -> bool:
        """Whether this step's earlier rounds already made its effect (:func:`made_before`)."""
        wp = self._step_workpiece(order_id, idx)
        earlier = [e for r in range(1, round_) for e in self._call_events(order_id, idx, r)]
        return wp is not None and made_before(self.twin.description, step, wp, state, earlier)

    async def _plan_release(self, order_id: int, idx: int, step: SkillStep, round_: int,
                            state: PlantState) -> None:
        """Finish a step whose effect an earlier round made: only the calls after which the
        module may hand the workpiece over (a call failed after the work was done, e.g.
        because someone drove the machine from outside the MES)."""
        found = release_calls(self.twin, state, step.module)
        calls: list[dict[str, Any]] = [
            {"module": step.module, "functionality": c.action, "url": c.url,
             "params": c.params, "description": c.description} for c in found]
        names = ", ".join(c.action for c in found) or "nothing to do"
        self._store_calls(order_id, idx, step, round_, calls, "release",
                          f"{step.skill} on {step.module} is already made (round "
                          f"{round_ - 1}); only the release is left: {names}.")

    async def _touched_state(self, order_id: int, idx: int, step: SkillStep, *,
                             replan: bool = False) -> PlantState:
        """The live state of the modules the step touches. A station step after the first
        of its segment works on a module the order has held since it last observed it, so
        the mirror is current; a transport takes the robot (others may have used it) and a
        first step enters its module: the plant's events are read first. A ``replan`` (a
        call failed) always reads them: the module may have been driven from outside the
        MES (a person at the machine, another client), and nothing may be done twice."""
        mod = self.twin.description.module(step.module)
        held = idx > _segment_start(self.store.order(order_id)) and mod is not None and \
            not is_mover(mod)
        sync: bool | Literal["quiet"] = True if replan else False if held else "quiet"
        return await self.mirror.state(touched_modules(self.twin.description, step),
                                       sync=sync)

    async def _release_first(self, step: SkillStep, state: PlantState
                             ) -> tuple[list[dict[str, Any]], PlantState]:
        """A transport from a module that stopped mid-process (a recovery) first makes the
        module ready to hand its workpiece over, with its own functionalities that still
        work: the calls, and the state they lead to (what the robot's operator plans on)."""
        src = step.params.get("from")
        mod = self.twin.description.module(str(src)) if src else None
        if mod is None or mod.handover is None or step.module == mod.id \
                or handover_ready(self.twin.description, state, mod.id):
            return [], state
        status = await self.plant.status(mod.id)
        broken = frozenset(str(u.get("functionality")) for u in status.get("unavailable") or []
                           if isinstance(u, dict) and u.get("functionality"))
        found = release_calls(self.twin, state, mod.id, broken)
        after = state
        for call in found:
            after = apply_call(self.twin.description, after, mod.id, call.action,
                               call.params).state
        return [{"module": mod.id, "functionality": c.action, "url": c.url,
                 "params": c.params, "description": c.description} for c in found], after

    async def _run_round(self, order_id: int, idx: int, round_: int) -> StepFailure | None:
        """Send this round's calls in order; the failure that stops the round, or None."""
        rows = [c for c in self.store.calls(order_id, idx)
                if c["round"] == round_ and c["state"] != "superseded"]
        latest: dict[int, dict[str, Any]] = {}
        for c in rows:
            latest[c["idx"]] = c  # rows come ordered by (idx, attempt)
        for call_idx in sorted(latest):
            call = latest[call_idx]
            if call["state"] == "done":
                continue
            failure = await self._send_with_retry(order_id, call)
            if failure is not None:
                return failure
        return None

    async def _send_with_retry(self, order_id: int, call: dict[str, Any]
                               ) -> StepFailure | None:
        """Send a call until it is done, with the twin's bounded backoff: a retryable
        answer gets a new attempt (a new key), no answer is resent with the same key."""
        backoff = self.twin.description.recovery.backoff
        retries = max(self.config.retries, backoff.tries) - (int(call["attempt"]) - 1)
        resends = 0
        while True:
            if call["state"] == "failed":
                outcome = CallOutcome(False, call["http_status"], call.get("result"),
                                      call.get("error_type"), bool(call.get("retryable")),
                                      _error_message(call.get("result")))
            else:
                if call["state"] == "sent":
                    self._emit(order_id, "mes", "resend",
                               f"Call {call['functionality']} was sent but has no result: "
                               f"sending it again with the same key {call['idempotency_key']}.")
                outcome = await self._send(order_id, call)
                if outcome.ok:
                    return None
                if not outcome.answered and resends < max(self.config.retries, backoff.tries):
                    await asyncio.sleep(backoff.delay(resends))  # the plant may be restarting
                    resends += 1  # the outcome is unknown: the same key is safe
                    call = self.store.call(call["id"])
                    continue
                self.store.record_result(call["id"], ok=False, http_status=outcome.http_status,
                                         result=outcome.body, error_type=outcome.error_type,
                                         retryable=outcome.retryable)
            failure = _failure(call, outcome)
            self._emit(order_id, "mes", "call_failed", failure.text,
                       {"call": call["id"], "retryable": outcome.retryable,
                        "cause": failure.cause})
            if outcome.answered and outcome.retryable and retries > 0:
                n = max(self.config.retries, backoff.tries) - retries
                await asyncio.sleep(backoff.delay(n, failure.retry_after_s))
                retries -= 1
                call = self.store.call(self.store.new_attempt(call["id"]))
                self._emit(order_id, "mes", "retry", f"Retrying {call['functionality']} "
                           f"(attempt {call['attempt']}).")
                continue
            return failure

    async def _send(self, order_id: int, call: dict[str, Any]) -> CallOutcome:
        """Write-ahead, send, record: the result is committed before the next call."""
        if call["state"] != "sent":
            self.store.mark_sent(call["id"])
        outcome = await self.plant.call(call["url"], call.get("params") or {},
                                        call["idempotency_key"])
        if outcome.ok and isinstance(outcome.body, dict) \
                and isinstance(outcome.body.get("status"), dict):
            self.mirror.note_answer(outcome.body)
        else:  # an "ok" that shows nothing, or a fault (a defect changes the workpiece)
            self.mirror.forget([call["module"]])
        if outcome.ok:
            with self.store.batch("record a call's answer"):
                self.store.record_result(call["id"], ok=True, http_status=outcome.http_status,
                                         result=outcome.body)
                self._record_call_effects(order_id, call, outcome.body)
        return outcome

    def _record_call_effects(self, order_id: int, call: dict[str, Any], body: Any) -> None:
        if not isinstance(body, dict):
            return
        wp = self.store.workpiece(order_id)
        for ev in body.get("events", []) or []:
            module = ev.get("module") or "plant"
            self._emit(order_id, module, "plant",
                       f"[{module}] [{clock_text(ev.get('time_s'))}] {ev.get('message', '')}",
                       {"seq": ev.get("seq"), "functionality": ev.get("functionality"),
                        "call": call["id"], "replayed": bool(body.get("replayed"))},
                       ev.get("time_s"))
            moved_to = (ev.get("data") or {}).get("moved_to")
            if wp is not None and moved_to and ev.get("workpiece") == wp:
                module_id, _, place = str(moved_to).partition("/")
                if module_id == "outside" and not place:
                    self.store.record_location(wp, None, "outside", order_id=order_id,
                                               call_id=call["id"],
                                               plant_time_s=ev.get("time_s"))
                else:
                    self.store.record_location(wp, module_id, place, order_id=order_id,
                                               call_id=call["id"],
                                               plant_time_s=ev.get("time_s"))


def _segments(order: dict[str, Any]) -> list[dict[str, Any]]:
    """The recovery segments of an order's plan (oldest first)."""
    plan = order.get("plan") or {}
    return list(plan.get("segments") or [])


def _segment_start(order: dict[str, Any]) -> int:
    """The first step of the segment the order runs now (0 without a recovery)."""
    segs = _segments(order)
    return int(segs[-1]["from_step"]) if segs else 0


def _next_step(steps: list[dict[str, Any]]) -> int:
    """The first step still to do (failed steps were recovered by a later segment)."""
    return next((s["idx"] for s in steps if s["state"] in ("pending", "running")), len(steps))


def _dump(model: Any) -> dict[str, Any] | None:
    return None if model is None else dict(model.model_dump(mode="json"))


def _place_text(module: str | None, place: str | None) -> str:
    if module is None:
        return place or "an unknown place"
    return f"{module}/{place}"


def _failure(call: dict[str, Any], outcome: CallOutcome) -> StepFailure:
    """A failed call as the recovery sees it (the plant's ``error.cause`` if it gave one)."""
    err = (outcome.body or {}).get("error") if isinstance(outcome.body, dict) else None
    err = err if isinstance(err, dict) else {}
    after = err.get("retry_after_s")
    text = (f"{call['module']}.{call['functionality']} failed "
            f"({outcome.http_status or 'no answer'} {outcome.error_type}): {outcome.message}")
    return StepFailure(text, cause_of(outcome.error_type, err.get("cause"), outcome.http_status),
                       call["module"], call["functionality"], outcome.retryable,
                       float(after) if isinstance(after, (int, float)) else None)


def _error_message(body: Any) -> str:
    if isinstance(body, dict):
        err = body.get("error")
        if isinstance(err, dict):
            return str(err.get("message", ""))
    return ""
