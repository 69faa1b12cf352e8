"""MES speed on the whole stack in instant mode (plant, AAS server, MES; loopback HTTP).

The plant's control services, the AAS server and the MES run in processes of their own, as
they are deployed (``--one-process``: all in this process, in threads, as ``flexprod demo``
runs them).

Measures, in one run:

1. **per-order wall time**, one order after another on one stock, on the reference plant
   and on a generated 50-module plant (the loop must not grow with the plant);
2. the **raw loopback HTTP time** of the functionality calls those orders made, replayed
   straight to the plant on a fresh stock with the same HTTP client, each with an idempotency
   key as the MES must send it: the floor the MES's per-order time is compared with;
3. **orders per minute at 1, 5 and 10 concurrent orders** (the stock is reset between
   batches: the reference stock holds 12 raw workpieces).

The client waits for an order with one long-poll request (``GET /orders/{id}?wait_s=``), so
the figures measure the MES, not the benchmark's own polling.

    python benchmarks/mes_throughput.py [--orders 30] [--sequential 10] [--one-process]
                                        [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import yaml

from flexprod.model import load_description
from flexprod.model.generate import generate_plant
from flexprod.security.client import BearerAuth
from flexprod.stack import Stack, free_port


@dataclass
class Services:
    control_url: str
    mes_url: str
    modules: int


def _wait_up(url: str, procs: list[subprocess.Popen[bytes]]) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        for proc in procs:
            if proc.poll() is not None:
                raise RuntimeError(proc.stderr.read().decode() if proc.stderr else "died")
        with contextlib.suppress(httpx.HTTPError):
            if httpx.get(url, timeout=1, auth=BearerAuth()).status_code == 200:
                return
        time.sleep(0.05)
    raise RuntimeError(f"{url} did not come up")


@contextlib.contextmanager
def _processes(plant: Path | None, tmp: Path) -> Iterator[Services]:
    """Plant, AAS server and MES, each in its own process (``flexprod`` commands)."""
    cli = [sys.executable, "-c", "from flexprod.cli import main; main()"]
    where = ["--plant", str(plant)] if plant else []
    ports = [free_port() for _ in range(3)]
    control, aas, mes = (f"http://127.0.0.1:{p}" for p in ports)
    env = {**os.environ, "FLEXPROD_AGENT": "planner"}
    procs: list[subprocess.Popen[bytes]] = []

    def start(*args: str) -> None:
        procs.append(subprocess.Popen([*cli, *args], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.PIPE, env=env))
    try:
        start("plant", "serve", "--port", str(ports[0]), "--time-scale", "instant", *where)
        _wait_up(control + "/", procs)
        start("twin", "serve", "--port", str(ports[1]), "--control-url", control, *where)
        _wait_up(aas + "/description", procs)
        start("serve", "--aas", aas, "--mes-port", str(ports[2]), "--db",
              str(tmp / f"mes-{ports[2]}.db"))
        _wait_up(mes + "/", procs)
        yield Services(control, mes, len(load_description(plant).modules))
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(10)


@contextlib.contextmanager
def _one_process(plant: Path | None) -> Iterator[Services]:
    with Stack(plant=plant, time_scale="instant") as stack:
        assert stack.urls is not None
        yield Services(stack.urls.control_url, stack.urls.mes_url,
                       len(stack.description.modules))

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


async def _order(mes: httpx.AsyncClient, task: str) -> dict[str, Any]:
    oid = (await mes.post("/orders", json={"task": task})).json()["id"]
    detail = (await mes.get(f"/orders/{oid}", params={"wait_s": 120})).json()
    if detail["state"] != "done":
        raise RuntimeError(f"order {oid}: {detail['state']}: {detail['reason']}")
    return dict(detail)


async def _sequential(stack: Services, n: int, rounds: int) -> tuple[list[float], list[float],
                                                                  int]:
    """Per-order wall times of ``n`` orders one after another on one stock (it holds 3 raw
    pieces per material), and per round the raw HTTP time per order of all their calls
    replayed in the same order on the same fresh stock; ``rounds`` times."""
    walls, raws, calls = [], [], 0
    async with httpx.AsyncClient(base_url=stack.mes_url, timeout=120, auth=BearerAuth()) as mes, \
            httpx.AsyncClient(base_url=stack.control_url, timeout=120, auth=BearerAuth()) as plant:
        await plant.post("/admin/reset", json={})
        await _order(mes, TASKS[0])  # warm up (imports, connections, the mirror)
        for _ in range(rounds):
            done: list[dict[str, Any]] = []
            await plant.post("/admin/reset", json={})
            for i in range(n):
                t0 = time.perf_counter()
                detail = await _order(mes, TASKS[i % len(TASKS)])
                walls.append(time.perf_counter() - t0)
                done += [c for c in detail["calls"] if c["state"] == "done"]
            await plant.post("/admin/reset", json={})
            t0 = time.perf_counter()
            for c in done:  # the same calls straight to the plant, as they must be made
                # (with an idempotency key, which the plant stores with its answer): the floor
                r = await plant.post(c["url"], json=c["params"],
                                     headers={"Idempotency-Key": f"raw-{uuid.uuid4()}"})
                r.raise_for_status()
            raws.append((time.perf_counter() - t0) / n)
            calls += len(done)
    return walls, raws, calls


async def _concurrent(stack: Services, orders: int, concurrency: int) -> dict[str, Any]:
    async with httpx.AsyncClient(base_url=stack.mes_url, timeout=120, auth=BearerAuth()) as mes, \
            httpx.AsyncClient(base_url=stack.control_url, timeout=120, auth=BearerAuth()) as plant:
        wall = 0.0
        for start in range(0, orders, concurrency):
            await plant.post("/admin/reset", json={})  # untimed: a fresh stock for the batch
            n = min(concurrency, orders - start)
            t0 = time.perf_counter()
            await asyncio.gather(*(_order(mes, TASKS[(start + k) % len(TASKS)])
                                   for k in range(n)))
            wall += time.perf_counter() - t0
    return {"concurrency": concurrency, "orders": orders, "wall_s": round(wall, 2),
            "orders_per_minute": round(orders / wall * 60, 1)}


def _stats(values: list[float]) -> dict[str, float]:
    return {"mean_ms": round(1000 * statistics.mean(values), 1),
            "median_ms": round(1000 * statistics.median(values), 1)}


def _generated(tmp: Path) -> Path:
    path = tmp / "plant50.yaml"
    path.write_text(yaml.safe_dump(generate_plant().model_dump(mode="json")))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orders", type=int, default=30, help="orders per concurrency level")
    ap.add_argument("--sequential", type=int, default=10,
                    help="orders for the per-order time (at most 12: one stock)")
    ap.add_argument("--rounds", type=int, default=3, help="series of --sequential orders")
    ap.add_argument("--one-process", action="store_true",
                    help="run the services in threads of this process")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    result: dict[str, Any] = {
        "mode": "instant, loopback HTTP, planner agents, " + (
            "one process" if args.one_process else "plant, AAS server and MES in a process "
                                                    "each")}
    with tempfile.TemporaryDirectory() as tmp:
        for name, plant in (("reference", None), ("generated_50", _generated(Path(tmp)))):
            services = _one_process(plant) if args.one_process else \
                _processes(plant, Path(tmp))
            with services as stack:
                walls, raws, calls = asyncio.run(_sequential(stack, args.sequential,
                                                             args.rounds))
                entry: dict[str, Any] = {
                    "modules": stack.modules,
                    "per_order": _stats(walls), "raw_http_of_its_calls": _stats(raws),
                    "calls_per_order": round(calls / len(walls), 1),
                    "ratio_to_raw": round(statistics.median(walls) / statistics.median(raws),
                                          2)}
                if name == "reference":
                    entry["throughput"] = [asyncio.run(_concurrent(stack, args.orders, c))
                                           for c in (1, 5, 10)]
                result[name] = entry
    ref, big = result["reference"]["per_order"], result["generated_50"]["per_order"]
    result["generated_50_vs_reference"] = round(big["median_ms"] / ref["median_ms"], 2)
    if args.json:
        print(json.dumps(result, indent=2))
        return
    for key, value in result.items():
        print(f"{key:28s} {value}")


if __name__ == "__main__":
    main()
