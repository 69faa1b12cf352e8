"""MES throughput on the whole stack in instant mode (plant, AAS server, MES; HTTP included).

Reports the wall time per order (orders sent one after another) and the orders per minute
for 100 orders sent in concurrent batches. The reference stock holds 12 raw workpieces, so the
plant's stock is reset between batches (``POST /admin/reset``); the MES's SQLite file keeps
every order.

    python benchmarks/mes_throughput.py [--orders 100] [--batch 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import httpx

from flexprod.stack import Stack

TASKS = [
    "produce a steel sheet with a hole",
    "produce a steel nameplate and there should be a painted logo",
    "produce a polished aluminium sheet",
    "produce an aluminium sheet with a hole",
    "engrave a logo into a wooden sheet",
    "produce a coated wooden sheet",
    "produce a plastic sheet with a hole",
    "produce a plastic nameplate with a painted logo",
    "drill a hole into a wooden sheet",
    "engrave a logo into a steel sheet",
]
TERMINAL = ("done", "failed", "refused", "held", "cancelled")


def _wait(client: httpx.Client, ids: list[int], poll_s: float = 0.02) -> list[dict[str, Any]]:
    pending = set(ids)
    while pending:
        for row in client.get("/orders").json():
            if row["id"] in pending and row["state"] in TERMINAL:
                pending.discard(row["id"])
        if pending:
            time.sleep(poll_s)
    return [client.get(f"/orders/{i}").json()["summary"] for i in ids]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orders", type=int, default=100)
    ap.add_argument("--batch", type=int, default=10, help="concurrent orders per stock reset")
    ap.add_argument("--sequential", type=int, default=10, help="orders for the per-order time")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--db", default=None, help="keep the MES's SQLite file here")
    args = ap.parse_args()
    with Stack(time_scale="instant", db=args.db) as stack:
        assert stack.urls is not None
        mes = httpx.Client(base_url=stack.urls.mes_url, timeout=60)
        plant = httpx.Client(base_url=stack.urls.control_url, timeout=60)

        # 1. one order at a time: wall time per order
        per_order: list[float] = []
        for i in range(args.sequential):
            plant.post("/admin/reset")  # every order starts from the fresh stock
            t0 = time.perf_counter()
            oid = mes.post("/orders", json={"task": TASKS[i % len(TASKS)]}).json()["id"]
            (summary,) = _wait(mes, [oid], poll_s=0.002)
            per_order.append(time.perf_counter() - t0)
            assert summary["outcome"] == "done", summary

        # 2. N orders in concurrent batches: orders per minute, simulated makespan per batch
        outcomes: dict[str, int] = {}
        problems: list[str] = []
        makespans: list[float] = []
        calls = 0
        t0 = time.perf_counter()
        for start in range(0, args.orders, args.batch):
            plant.post("/admin/reset")
            n = min(args.batch, args.orders - start)
            ids = [mes.post("/orders", json={"task": TASKS[(start + k) % len(TASKS)]}).json()
                   ["id"] for k in range(n)]
            for s in _wait(mes, ids):
                outcomes[s["outcome"]] = outcomes.get(s["outcome"], 0) + 1
                if s["outcome"] != "done":
                    problems.append(f"order {s['order']}: {s['outcome']}: {s['reason']}")
                calls += s["calls"]
            makespans.append(plant.get("/state").json()["makespan_s"])
        wall = time.perf_counter() - t0

    result = {
        "mode": "instant, whole stack over loopback HTTP, planner agents",
        "sequential_orders": args.sequential,
        "wall_s_per_order": {"mean": round(statistics.mean(per_order), 4),
                             "median": round(statistics.median(per_order), 4),
                             "max": round(max(per_order), 4)},
        "orders": args.orders, "batch": args.batch, "outcomes": outcomes,
        "not_done": problems,
        "functionality_calls": calls,
        "wall_s": round(wall, 2),
        "orders_per_minute": round(args.orders / wall * 60, 1),
        "simulated_makespan_s_per_batch": round(statistics.mean(makespans), 1),
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:32s} {value}")


if __name__ == "__main__":
    main()
