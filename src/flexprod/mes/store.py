"""The MES's memory: orders, steps, functionality calls, events and workpiece locations in SQLite.

One file, WAL mode (readers never block the writer; a process killed with ``kill -9`` loses
nothing that was committed), foreign keys on, and schema migrations counted in
``PRAGMA user_version`` from an ordered list of scripts (:data:`MIGRATIONS`). Nothing the MES
knows lives only in memory: the executor writes a call as ``sent`` *before* it goes out and
its result right after, so a restarted MES can tell exactly what happened (write-ahead).

Every ``sqlite3`` error (and an ``OSError`` of the database's file) is translated into
:class:`~flexprod.errors.MesError` here, at the adapter, and nowhere else.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal, cast

from flexprod.errors import MesError, OrderNotFoundError
from flexprod.security.files import create_private

__all__ = [
    "ACTIVE_STATES",
    "CALL_STATES",
    "MIGRATIONS",
    "ORDER_STATES",
    "STEP_STATES",
    "TERMINAL_STATES",
    "OrderState",
    "OrderStore",
]

OrderState = Literal["received", "waiting", "planned", "awaiting_approval", "running", "done",
                     "failed", "refused", "held", "cancelled"]
#: received → (waiting for stock other orders hold →) planned → (awaiting_approval, if the
#: order needs it →) running → done | failed | refused | held | cancelled
ORDER_STATES: tuple[str, ...] = ("received", "waiting", "planned", "awaiting_approval",
                                 "running", "done", "failed", "refused", "held", "cancelled")
ACTIVE_STATES: tuple[str, ...] = ("received", "waiting", "planned", "awaiting_approval",
                                  "running")
TERMINAL_STATES: tuple[str, ...] = ("done", "failed", "refused", "held", "cancelled")
STEP_STATES: tuple[str, ...] = ("pending", "running", "done", "failed", "cancelled")
#: planned (written, not sent) → sent (write-ahead) → done | failed; superseded by a re-plan
CALL_STATES: tuple[str, ...] = ("planned", "sent", "done", "failed", "superseded")


def _in(values: tuple[str, ...]) -> str:
    return "(" + ", ".join(f"'{v}'" for v in values) + ")"


#: the schema, one script per version; never edit a released script, append a new one
MIGRATIONS: list[str] = [
    # 1: the tables
    f"""
    CREATE TABLE meta (
        key   TEXT PRIMARY KEY,
        value TEXT NOT NULL
    );
    CREATE TABLE orders (
        id                  INTEGER PRIMARY KEY AUTOINCREMENT,
        kind                TEXT NOT NULL DEFAULT 'task' CHECK (kind IN ('task', 'skill')),
        task                TEXT NOT NULL,
        state               TEXT NOT NULL CHECK (state IN {_in(ORDER_STATES)}),
        reason              TEXT,
        requested_workpiece TEXT,
        workpiece           TEXT,
        plan_json           TEXT,
        cancel_requested    INTEGER NOT NULL DEFAULT 0,
        created_at          REAL NOT NULL,
        updated_at          REAL NOT NULL,
        started_at          REAL,
        finished_at         REAL
    );
    CREATE TABLE steps (
        order_id    INTEGER NOT NULL REFERENCES orders(id) ON DELETE CASCADE,
        idx         INTEGER NOT NULL,
        skill       TEXT NOT NULL,
        module      TEXT NOT NULL,
        params_json TEXT NOT NULL,
        explanation TEXT NOT NULL DEFAULT '',
        state       TEXT NOT NULL CHECK (state IN {_in(STEP_STATES)}),
        rounds      INTEGER NOT NULL DEFAULT 0,
        reason      TEXT,
        started_at  REAL,
        finished_at REAL,
        PRIMARY KEY (order_id, idx)
    );
    CREATE TABLE calls (
        id              INTEGER PRIMARY KEY AUTOINCREMENT,
        order_id        INTEGER NOT NULL,
        step_idx        INTEGER NOT NULL,
        idx             INTEGER NOT NULL,
        round           INTEGER NOT NULL,
        attempt         INTEGER NOT NULL DEFAULT 1,
        module          TEXT NOT NULL,
        functionality   TEXT NOT NULL,
        url             TEXT NOT NULL,
        params_json     TEXT NOT NULL,
        description     TEXT NOT NULL DEFAULT '',
        idempotency_key TEXT NOT NULL UNIQUE,
        state           TEXT NOT NULL CHECK (state IN {_in(CALL_STATES)}),
        http_status     INTEGER,
        result_json     TEXT,
        error_type      TEXT,
        retryable       INTEGER,
        planned_at      REAL NOT NULL,
        sent_at         REAL,
        finished_at     REAL,
        started_s       REAL,
        finished_s      REAL,
        FOREIGN KEY (order_id, step_idx) REFERENCES steps(order_id, idx) ON DELETE CASCADE,
        UNIQUE (order_id, step_idx, idx, attempt)
    );
    CREATE TABLE events (
        id           INTEGER PRIMARY KEY AUTOINCREMENT,
        order_id     INTEGER REFERENCES orders(id) ON DELETE CASCADE,
        time         REAL NOT NULL,
        plant_time_s REAL,
        source       TEXT NOT NULL,
        kind         TEXT NOT NULL,
        message      TEXT NOT NULL,
        data_json    TEXT
    );
    CREATE TABLE workpiece_locations (
        id           INTEGER PRIMARY KEY AUTOINCREMENT,
        workpiece    TEXT NOT NULL,
        order_id     INTEGER REFERENCES orders(id) ON DELETE SET NULL,
        call_id      INTEGER REFERENCES calls(id) ON DELETE SET NULL,
        module       TEXT,
        place        TEXT,
        time         REAL NOT NULL,
        plant_time_s REAL
    );
    """,
    # 2: the indexes the executor and the API read by
    """
    CREATE INDEX orders_by_state ON orders(state);
    CREATE INDEX calls_by_step ON calls(order_id, step_idx, idx, attempt);
    CREATE INDEX events_by_order ON events(order_id, id);
    CREATE INDEX locations_by_workpiece ON workpiece_locations(workpiece, id);
    """,
    # 3: what the workpiece looked like when the order ended (material, features, checks)
    """
    ALTER TABLE orders ADD COLUMN workpiece_json TEXT;
    """,
    # 4: orders as data (the understood order), jobs (one per workpiece of an order with
    # several), the state 'waiting' and the refusal kind. SQLite cannot change a CHECK
    # constraint in place: the table is rebuilt (foreign keys are off during migrations).
    f"""
    CREATE TABLE orders_v4 (
        id                  INTEGER PRIMARY KEY AUTOINCREMENT,
        kind                TEXT NOT NULL DEFAULT 'task' CHECK (kind IN ('task', 'skill', 'job')),
        task                TEXT NOT NULL,
        state               TEXT NOT NULL CHECK (state IN {_in(ORDER_STATES)}),
        reason              TEXT,
        requested_workpiece TEXT,
        workpiece           TEXT,
        plan_json           TEXT,
        cancel_requested    INTEGER NOT NULL DEFAULT 0,
        created_at          REAL NOT NULL,
        updated_at          REAL NOT NULL,
        started_at          REAL,
        finished_at         REAL,
        workpiece_json      TEXT,
        order_json          TEXT,
        parent_id           INTEGER REFERENCES orders(id) ON DELETE CASCADE,
        refusal_kind        TEXT
    );
    INSERT INTO orders_v4 (id, kind, task, state, reason, requested_workpiece, workpiece,
        plan_json, cancel_requested, created_at, updated_at, started_at, finished_at,
        workpiece_json)
    SELECT id, kind, task, state, reason, requested_workpiece, workpiece, plan_json,
        cancel_requested, created_at, updated_at, started_at, finished_at, workpiece_json
    FROM orders;
    DROP TABLE orders;
    ALTER TABLE orders_v4 RENAME TO orders;
    CREATE INDEX orders_by_state ON orders(state);
    CREATE INDEX orders_by_parent ON orders(parent_id);
    """,
    # 5: the audit trail: which token (name and role) asked for the order
    """
    ALTER TABLE orders ADD COLUMN requested_by TEXT;
    """,
    # 6: the approval gate: an order that needs approval waits, planned, in the state
    # 'awaiting_approval' (approval: NULL not needed, 'required', 'approved'; approved_by);
    # the CHECK constraint changes, so the table is rebuilt as in 4
    f"""
    CREATE TABLE orders_v6 (
        id                  INTEGER PRIMARY KEY AUTOINCREMENT,
        kind                TEXT NOT NULL DEFAULT 'task' CHECK (kind IN ('task', 'skill', 'job')),
        task                TEXT NOT NULL,
        state               TEXT NOT NULL CHECK (state IN {_in(ORDER_STATES)}),
        reason              TEXT,
        requested_workpiece TEXT,
        workpiece           TEXT,
        plan_json           TEXT,
        cancel_requested    INTEGER NOT NULL DEFAULT 0,
        created_at          REAL NOT NULL,
        updated_at          REAL NOT NULL,
        started_at          REAL,
        finished_at         REAL,
        workpiece_json      TEXT,
        order_json          TEXT,
        parent_id           INTEGER REFERENCES orders(id) ON DELETE CASCADE,
        refusal_kind        TEXT,
        requested_by        TEXT,
        approval            TEXT CHECK (approval IN ('required', 'approved')),
        approved_by         TEXT
    );
    INSERT INTO orders_v6 (id, kind, task, state, reason, requested_workpiece, workpiece,
        plan_json, cancel_requested, created_at, updated_at, started_at, finished_at,
        workpiece_json, order_json, parent_id, refusal_kind, requested_by)
    SELECT id, kind, task, state, reason, requested_workpiece, workpiece, plan_json,
        cancel_requested, created_at, updated_at, started_at, finished_at, workpiece_json,
        order_json, parent_id, refusal_kind, requested_by
    FROM orders;
    DROP TABLE orders;
    ALTER TABLE orders_v6 RENAME TO orders;
    CREATE INDEX orders_by_state ON orders(state);
    CREATE INDEX orders_by_parent ON orders(parent_id);
    """,
]

_JSON_COLUMNS = {"plan_json": "plan", "params_json": "params", "result_json": "result",
                 "data_json": "data", "workpiece_json": "product", "order_json": "order"}


def _row(row: sqlite3.Row | None) -> dict[str, Any] | None:
    """A row as a dict, JSON columns decoded under their short names."""
    if row is None:
        return None
    out: dict[str, Any] = {}
    for key in row.keys():  # noqa: SIM118 - sqlite3.Row is not a mapping
        value = row[key]
        if key in _JSON_COLUMNS:
            out[_JSON_COLUMNS[key]] = json.loads(value) if value is not None else None
        elif key in ("cancel_requested", "retryable") and value is not None:
            out[key] = bool(value)
        else:
            out[key] = value
    return out


def _rows(rows: list[sqlite3.Row]) -> list[dict[str, Any]]:
    return [r for r in (_row(x) for x in rows) if r is not None]


def _insert_steps(db: sqlite3.Connection, order_id: int, first: int,
                  steps: list[dict[str, Any]]) -> None:
    """Plan steps as ``pending`` rows from index ``first`` on (inside a transaction)."""
    db.executemany(
        "INSERT INTO steps (order_id, idx, skill, module, params_json, explanation, state) "
        "VALUES (?, ?, ?, ?, ?, ?, 'pending')",
        [(order_id, idx, step["skill"], step["module"], _dumps(step.get("params") or {}),
          step.get("explanation", "")) for idx, step in enumerate(steps, start=first)])


def _dumps(value: Any) -> str | None:
    return None if value is None else json.dumps(value, sort_keys=True, default=str)


class OrderStore:
    """The SQLite adapter of the MES (thread-safe: one connection behind a lock)."""

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        self._lock = threading.RLock()
        self._depth = 0  # nesting of _tx (a batch holds one transaction)
        with self._translate("open"):
            if self.path != ":memory:":
                Path(self.path).parent.mkdir(parents=True, exist_ok=True)
                create_private(self.path)
            self._conn = sqlite3.connect(self.path, check_same_thread=False,
                                         isolation_level=None, timeout=10.0)
            self._conn.row_factory = sqlite3.Row
            self._conn.execute("PRAGMA journal_mode=WAL")
            # NORMAL is durable against a killed process in WAL mode (not against power loss)
            self._conn.execute("PRAGMA synchronous=NORMAL")
            self._migrate()  # with foreign keys off: a migration may rebuild a table
            self._conn.execute("PRAGMA foreign_keys=ON")
            self.instance_id = self._instance_id()

    # --- adapter plumbing ---------------------------------------------------------------

    @contextlib.contextmanager
    def _translate(self, what: str) -> Iterator[None]:
        try:
            yield
        except (sqlite3.Error, OSError) as exc:  # OSError: the file's folder (open)
            raise MesError(f"MES database {self.path}: {what} failed: {exc}") from exc

    @contextlib.contextmanager
    def _tx(self, what: str) -> Iterator[sqlite3.Connection]:
        """One write transaction (BEGIN IMMEDIATE … COMMIT, rolled back on any error); inside
        :meth:`batch` it is part of the batch's transaction."""
        with self._lock, self._translate(what):
            if self._depth:
                self._depth += 1
                try:
                    yield self._conn
                finally:
                    self._depth -= 1
                return
            self._conn.execute("BEGIN IMMEDIATE")
            self._depth = 1
            try:
                yield self._conn
            except BaseException:
                self._conn.execute("ROLLBACK")
                raise
            finally:
                self._depth = 0
            self._conn.execute("COMMIT")

    @contextlib.contextmanager
    def batch(self, what: str = "a batch of writes") -> Iterator[None]:
        """Several writes in one transaction: all of them or none (a call's answer, its
        events and the workpiece's new place are committed together)."""
        with self._tx(what):
            yield

    def _query(self, sql: str, args: tuple[Any, ...] = ()) -> list[sqlite3.Row]:
        with self._lock, self._translate("a query"):
            return self._conn.execute(sql, args).fetchall()

    def _migrate(self) -> None:
        version = self._conn.execute("PRAGMA user_version").fetchone()[0]
        if version > len(MIGRATIONS):
            raise MesError(f"MES database {self.path} has schema version {version}, newer than "
                           f"this flexprod knows ({len(MIGRATIONS)})")
        for number, script in enumerate(MIGRATIONS[version:], start=version + 1):
            # one transaction per migration, the version bump inside it
            try:
                self._conn.executescript(f"BEGIN;\n{script}\nPRAGMA user_version = {number};\n"
                                         "COMMIT;")
            except sqlite3.Error:
                if self._conn.in_transaction:
                    self._conn.execute("ROLLBACK")
                raise

    def _instance_id(self) -> str:
        row = self._conn.execute("SELECT value FROM meta WHERE key = 'instance'").fetchone()
        if row is not None:
            return str(row[0])
        value = uuid.uuid4().hex[:12]
        self._conn.execute("INSERT INTO meta (key, value) VALUES ('instance', ?)", (value,))
        return value

    @property
    def schema_version(self) -> int:
        return int(self._query("PRAGMA user_version")[0][0])

    @property
    def journal_mode(self) -> str:
        return str(self._query("PRAGMA journal_mode")[0][0])

    def close(self) -> None:
        with self._lock, self._translate("close"):
            self._conn.close()

    # --- orders -------------------------------------------------------------------------

    def create_order(self, task: str, *, workpiece: str | None = None,
                     kind: Literal["task", "skill", "job"] = "task",
                     order: dict[str, Any] | None = None, parent: int | None = None,
                     requested_by: str | None = None, needs_approval: bool = False) -> int:
        """A new order (or a job of order ``parent``) in state ``received``; returns its id.

        ``requested_by``: the token (name and role) that asked, for the audit trail;
        ``needs_approval``: once planned, it waits for :meth:`approve`.
        """
        now = time.time()
        with self._tx("create an order") as db:
            cur = db.execute(
                "INSERT INTO orders (kind, task, state, requested_workpiece, created_at, "
                "updated_at, order_json, parent_id, requested_by, approval) "
                "VALUES (?, ?, 'received', ?, ?, ?, ?, ?, ?, ?)",
                (kind, task, workpiece, now, now, _dumps(order), parent, requested_by,
                 "required" if needs_approval else None))
            order_id = int(cur.lastrowid or 0)
            what = f"Job {order_id} of order {parent}" if parent else f"Order {order_id}"
            by = f" from {requested_by}" if requested_by else ""
            db.execute("INSERT INTO events (order_id, time, source, kind, message) "
                       "VALUES (?, ?, 'mes', 'order', ?)",
                       (order_id, now, f"{what} received{by}: {task!r}."))
        return order_id

    def set_order(self, order_id: int, order: dict[str, Any] | None,
                  refusal_kind: str | None = None) -> None:
        """The order as understood (and, for a refusal, its kind)."""
        with self._tx("store the understood order") as db:
            db.execute("UPDATE orders SET order_json = COALESCE(?, order_json), refusal_kind = "
                       "COALESCE(?, refusal_kind), updated_at = ? WHERE id = ?",
                       (_dumps(order), refusal_kind, time.time(), order_id))

    def jobs(self, order_id: int) -> list[dict[str, Any]]:
        """The jobs of an order (one per workpiece when it makes several)."""
        return _rows(self._query("SELECT * FROM orders WHERE parent_id = ? ORDER BY id",
                                 (order_id,)))

    def order(self, order_id: int) -> dict[str, Any]:
        """The order row (plan decoded); :class:`OrderNotFoundError` if there is none."""
        found = _row(next(iter(self._query("SELECT * FROM orders WHERE id = ?", (order_id,))),
                          None))
        if found is None:
            raise OrderNotFoundError(f"no order {order_id}")
        return found

    def workpiece(self, order_id: int) -> str | None:
        """The order's workpiece alone: it is read at each call's answer, and the whole row
        would decode the order's plan each time."""
        found = next(iter(self._query("SELECT workpiece FROM orders WHERE id = ?",
                                      (order_id,))), None)
        if found is None:
            raise OrderNotFoundError(f"no order {order_id}")
        return cast("str | None", found[0])

    def orders(self, states: tuple[str, ...] | None = None, *,
               jobs: bool = True) -> list[dict[str, Any]]:
        """Orders (in ``states``); without ``jobs`` the jobs of orders are left out."""
        where = "" if jobs else " AND parent_id IS NULL"
        if states:
            marks = ", ".join("?" for _ in states)
            return _rows(self._query(f"SELECT * FROM orders WHERE state IN ({marks}){where} "
                                     "ORDER BY id", tuple(states)))
        return _rows(self._query(f"SELECT * FROM orders WHERE 1{where} ORDER BY id"))

    def detail(self, order_id: int) -> dict[str, Any]:
        """The order with its steps, calls, events and workpiece locations."""
        out = self.order(order_id)
        out["steps"] = self.steps(order_id)
        out["calls"] = self.calls(order_id)
        out["events"] = self.events(order_id)
        out["locations"] = _rows(self._query(
            "SELECT * FROM workpiece_locations WHERE order_id = ? ORDER BY id", (order_id,)))
        return out

    def set_plan(self, order_id: int, plan: dict[str, Any], steps: list[dict[str, Any]],
                 workpiece: str | None) -> None:
        """Store a verified plan and its steps; the order becomes ``planned``."""
        now = time.time()
        with self._tx("store a plan") as db:
            db.execute("DELETE FROM steps WHERE order_id = ?", (order_id,))
            _insert_steps(db, order_id, 0, steps)
            db.execute("UPDATE orders SET plan_json = ?, workpiece = ?, state = 'planned', "
                       "updated_at = ? WHERE id = ?", (_dumps(plan), workpiece, now, order_id))

    def add_segment(self, order_id: int, after_idx: int, steps: list[dict[str, Any]],
                    segment: dict[str, Any], workpiece: str | None) -> None:
        """A recovery: the steps after ``after_idx`` (never started) give way to ``steps``;
        the plan records the segment (where it starts, why, for which workpiece) and the
        order's product piece becomes ``workpiece``. One transaction: a crash keeps the old
        plan or the new one, never half of each."""
        now = time.time()
        with self._tx("store a recovery plan") as db:
            row = db.execute("SELECT plan_json FROM orders WHERE id = ?", (order_id,)).fetchone()
            if row is None:
                raise OrderNotFoundError(f"no order {order_id}")
            plan = json.loads(row[0]) if row[0] else {}
            plan.setdefault("segments", []).append({**segment, "from_step": after_idx + 1})
            db.execute("DELETE FROM steps WHERE order_id = ? AND idx > ? AND state = 'pending'",
                       (order_id, after_idx))
            _insert_steps(db, order_id, after_idx + 1, steps)
            db.execute("UPDATE orders SET plan_json = ?, workpiece = COALESCE(?, workpiece), "
                       "updated_at = ? WHERE id = ?", (_dumps(plan), workpiece, now, order_id))

    def cancel_pending_steps(self, order_id: int) -> int:
        """Steps of a plan that will not run (the order is held): never resumed later."""
        with self._tx("cancel pending steps") as db:
            cur = db.execute("UPDATE steps SET state = 'cancelled', finished_at = ? WHERE "
                             "order_id = ? AND state = 'pending'", (time.time(), order_id))
            return int(cur.rowcount)

    def set_plan_only(self, order_id: int, plan: dict[str, Any]) -> None:
        """Keep the agent's answer of a refused order (its reason and violations)."""
        with self._tx("store a refused plan") as db:
            db.execute("UPDATE orders SET plan_json = ?, updated_at = ? WHERE id = ?",
                       (_dumps(plan), time.time(), order_id))

    def set_state(self, order_id: int, state: OrderState, reason: str | None = None) -> None:
        if state not in ORDER_STATES:
            raise MesError(f"unknown order state {state!r}")
        now = time.time()
        with self._tx("change an order's state") as db:
            fields = "state = ?, updated_at = ?"
            args: list[Any] = [state, now]
            if reason is not None:
                fields += ", reason = ?"
                args.append(reason)
            if state == "running":
                fields += ", started_at = COALESCE(started_at, ?)"
                args.append(now)
            if state in TERMINAL_STATES:
                fields += ", finished_at = ?"
                args.append(now)
            cur = db.execute(f"UPDATE orders SET {fields} WHERE id = ?", (*args, order_id))
            if cur.rowcount == 0:
                raise OrderNotFoundError(f"no order {order_id}")

    def set_product(self, order_id: int, product: dict[str, Any]) -> None:
        """The workpiece as it ended the order (id, material, shape, features, checks, place)."""
        with self._tx("store the product") as db:
            db.execute("UPDATE orders SET workpiece_json = ?, updated_at = ? WHERE id = ?",
                       (_dumps(product), time.time(), order_id))

    def approve(self, order_id: int, by: str | None = None) -> None:
        """Record the approval an order waits for (MesError if it needs none)."""
        order = self.order(order_id)
        if order["approval"] is None:
            raise MesError(f"order {order_id} needs no approval")
        with self._tx("approve an order") as db:
            db.execute("UPDATE orders SET approval = 'approved', approved_by = ?, updated_at = ? "
                       "WHERE id = ?", (by, time.time(), order_id))

    def request_cancel(self, order_id: int) -> None:
        self.order(order_id)
        with self._tx("cancel an order") as db:
            db.execute("UPDATE orders SET cancel_requested = 1, updated_at = ? WHERE id = ?",
                       (time.time(), order_id))

    def claimed_workpieces(self, *, exclude_order: int | None = None,
                           states: tuple[str, ...] = (*ACTIVE_STATES, "held", "failed")
                           ) -> set[str]:
        """Workpieces that an unfinished, held or failed order works on: not free for new
        orders (a failed order's piece may be anywhere in the plant)."""
        marks = ", ".join("?" for _ in states)
        rows = self._query(
            f"SELECT workpiece FROM orders WHERE workpiece IS NOT NULL AND state IN ({marks}) "
            "AND id != ?", (*states, exclude_order or -1))
        return {str(r[0]) for r in rows}

    # --- steps --------------------------------------------------------------------------

    def steps(self, order_id: int) -> list[dict[str, Any]]:
        return _rows(self._query("SELECT * FROM steps WHERE order_id = ? ORDER BY idx",
                                 (order_id,)))

    def set_step(self, order_id: int, idx: int, state: str, *, reason: str | None = None,
                 rounds: int | None = None) -> None:
        if state not in STEP_STATES:
            raise MesError(f"unknown step state {state!r}")
        now = time.time()
        with self._tx("change a step's state") as db:
            fields, args = "state = ?", list[Any]([state])
            if state == "running":
                fields += ", started_at = COALESCE(started_at, ?)"
                args.append(now)
            if state in ("done", "failed", "cancelled"):
                fields += ", finished_at = ?"
                args.append(now)
            if reason is not None:
                fields += ", reason = ?"
                args.append(reason)
            if rounds is not None:
                fields += ", rounds = ?"
                args.append(rounds)
            db.execute(f"UPDATE steps SET {fields} WHERE order_id = ? AND idx = ?",
                       (*args, order_id, idx))

    # --- calls --------------------------------------------------------------------------

    def idempotency_key(self, order_id: int, step_idx: int, idx: int, attempt: int) -> str:
        """Derived from (MES instance, order, step, call index, attempt): stable on resume."""
        return f"mes-{self.instance_id}-o{order_id}-s{step_idx}-c{idx}-a{attempt}"

    def add_calls(self, order_id: int, step_idx: int, round_: int,
                  calls: list[dict[str, Any]]) -> list[int]:
        """Write a verified operator plan's calls as ``planned``; returns their row ids."""
        now = time.time()
        ids: list[int] = []
        with self._tx("store planned calls") as db:
            row = db.execute("SELECT COALESCE(MAX(idx), -1) FROM calls WHERE order_id = ? AND "
                             "step_idx = ?", (order_id, step_idx)).fetchone()
            nxt = int(row[0]) + 1
            for offset, call in enumerate(calls):
                ids.append(self._insert_call(db, order_id, step_idx, nxt + offset, round_, 1,
                                             call, now))
        return ids

    def _insert_call(self, db: sqlite3.Connection, order_id: int, step_idx: int, idx: int,
                     round_: int, attempt: int, call: dict[str, Any], now: float) -> int:
        """One call row in state ``planned``, with its idempotency key (inside a _tx)."""
        cur = db.execute(
            "INSERT INTO calls (order_id, step_idx, idx, round, attempt, module, functionality, "
            "url, params_json, description, idempotency_key, state, planned_at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 'planned', ?)",
            (order_id, step_idx, idx, round_, attempt, call["module"], call["functionality"],
             call["url"], _dumps(call.get("params") or {}), call.get("description", ""),
             self.idempotency_key(order_id, step_idx, idx, attempt), now))
        return int(cur.lastrowid or 0)

    def call(self, call_id: int) -> dict[str, Any]:
        found = _row(next(iter(self._query("SELECT * FROM calls WHERE id = ?", (call_id,))),
                          None))
        if found is None:
            raise MesError(f"no call {call_id}")
        return found

    def calls(self, order_id: int, step_idx: int | None = None) -> list[dict[str, Any]]:
        if step_idx is None:
            return _rows(self._query("SELECT * FROM calls WHERE order_id = ? ORDER BY "
                                     "step_idx, idx, attempt", (order_id,)))
        return _rows(self._query("SELECT * FROM calls WHERE order_id = ? AND step_idx = ? "
                                 "ORDER BY idx, attempt", (order_id, step_idx)))

    def mark_sent(self, call_id: int) -> None:
        """Write-ahead: the call is about to go out (with its idempotency key)."""
        with self._tx("mark a call sent") as db:
            db.execute("UPDATE calls SET state = 'sent', sent_at = ? WHERE id = ?",
                       (time.time(), call_id))

    def record_result(self, call_id: int, *, ok: bool, http_status: int | None,
                      result: Any, error_type: str | None = None,
                      retryable: bool | None = None) -> None:
        """The call's answer (or the transport error), committed before anything else runs."""
        started = finished = None
        if ok and isinstance(result, dict):
            started, finished = result.get("started_s"), result.get("finished_s")
        with self._tx("record a call result") as db:
            db.execute(
                "UPDATE calls SET state = ?, http_status = ?, result_json = ?, error_type = ?, "
                "retryable = ?, finished_at = ?, started_s = ?, finished_s = ? WHERE id = ?",
                ("done" if ok else "failed", http_status, _dumps(result), error_type,
                 None if retryable is None else int(retryable), time.time(), started, finished,
                 call_id))

    def new_attempt(self, call_id: int) -> int:
        """A retry of a failed call: the same call with the next attempt (and a new key)."""
        old = self.call(call_id)
        with self._tx("store a retry") as db:
            return self._insert_call(db, old["order_id"], old["step_idx"], old["idx"],
                                     old["round"], int(old["attempt"]) + 1, old, time.time())

    def supersede(self, order_id: int, step_idx: int) -> int:
        """Planned calls of a step that a re-plan replaces; returns how many."""
        with self._tx("supersede planned calls") as db:
            cur = db.execute("UPDATE calls SET state = 'superseded' WHERE order_id = ? AND "
                             "step_idx = ? AND state = 'planned'", (order_id, step_idx))
            return int(cur.rowcount)

    def stats(self) -> dict[str, Any]:
        """Orders per state, calls sent, and the plant time the recorded calls span."""
        states = {str(r[0]): int(r[1]) for r in self._query(
            "SELECT state, COUNT(*) FROM orders GROUP BY state")}
        row = self._query("SELECT COUNT(*), MIN(started_s), MAX(finished_s) FROM calls "
                          "WHERE state IN ('done', 'failed', 'sent')")[0]
        span = 0.0 if row[1] is None or row[2] is None else round(row[2] - row[1], 3)
        return {"orders": states, "calls": int(row[0]), "makespan_s": span}

    # --- events and locations -----------------------------------------------------------

    def add_event(self, order_id: int | None, source: str, kind: str, message: str,
                  data: Any = None, plant_time_s: float | None = None) -> None:
        with self._tx("add an event") as db:
            db.execute("INSERT INTO events (order_id, time, plant_time_s, source, kind, message,"
                       " data_json) VALUES (?, ?, ?, ?, ?, ?, ?)",
                       (order_id, time.time(), plant_time_s, source, kind, message,
                        _dumps(data)))

    def events(self, order_id: int | None = None, since: int = 0) -> list[dict[str, Any]]:
        """Events after ``since``; an order's include those of its jobs."""
        if order_id is None:
            return _rows(self._query("SELECT * FROM events WHERE id > ? ORDER BY id", (since,)))
        return _rows(self._query(
            "SELECT * FROM events WHERE (order_id = ? OR order_id IN (SELECT id FROM orders "
            "WHERE parent_id = ?)) AND id > ? ORDER BY id", (order_id, order_id, since)))

    def record_location(self, workpiece: str, module: str | None, place: str | None, *,
                        order_id: int | None = None, call_id: int | None = None,
                        plant_time_s: float | None = None) -> bool:
        """Note where a workpiece is now, if that differs from the last record."""
        last = self.location(workpiece)
        if last is not None and (last["module"], last["place"]) == (module, place):
            return False
        with self._tx("record a location") as db:
            db.execute("INSERT INTO workpiece_locations (workpiece, order_id, call_id, module, "
                       "place, time, plant_time_s) VALUES (?, ?, ?, ?, ?, ?, ?)",
                       (workpiece, order_id, call_id, module, place, time.time(),
                        plant_time_s))
        return True

    def location(self, workpiece: str) -> dict[str, Any] | None:
        """The last known place of a workpiece (module ``None`` with place ``outside``)."""
        return _row(next(iter(self._query(
            "SELECT * FROM workpiece_locations WHERE workpiece = ? ORDER BY id DESC LIMIT 1",
            (workpiece,))), None))

    def locations(self, workpiece: str) -> list[dict[str, Any]]:
        return _rows(self._query("SELECT * FROM workpiece_locations WHERE workpiece = ? "
                                 "ORDER BY id", (workpiece,)))
