"""The whole system on loopback: plant control services, AAS server, MES.

This is the interface layer, so it may import every layer. It wires them the way a real
installation is wired: the AAS server is built with the control services' URL, the MES reads
the plant back from the AAS server through the twin client (so it works only from the twin)
and talks to the plant only at the URLs the twin holds. Each service runs under uvicorn in a
background thread on a free port (or a given one), behind the guard of
:mod:`flexprod.security`: with no tokens configured, a token is generated for this start
(``stack.token``) and published for the user's clients; the services reach each other with an
in-process token of their own.

    with Stack(time_scale="100") as stack:
        print(stack.urls.mes_url)

With ``protocol="opcua"`` the control app also serves the modules over OPC UA (in its own
event loop: the simulator's locks belong to it) and the twin is built with the OPC UA
addresses, so every functionality, status and events address the MES holds is
``opc.tcp://``: a plant whose modules speak only OPC UA (the disturbance service of the
simulator stays REST).
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import httpx
import uvicorn
from fastapi import FastAPI

from flexprod.errors import FlexprodError, MesError
from flexprod.mes.agents import OrderAgents, make_agents
from flexprod.mes.api import create_mes_app
from flexprod.mes.executor import Mes, MesConfig
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.model.description import FunctionalitySpec, PlantDescription
from flexprod.plant.clock import TimeScale
from flexprod.plant.journal import PlantJournal
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.security.client import BearerAuth
from flexprod.security.hosts import ControlHosts
from flexprod.security.startup import ServiceAccess, server_config, service_access
from flexprod.twin.builder import build_twin
from flexprod.twin.client import TwinClient
from flexprod.twin.interfaces import OpcUaAddress
from flexprod.twin.server import TwinStore, create_aas_app
from flexprod.twin.view import TwinPlant

__all__ = ["ServerThread", "Stack", "StackUrls", "build_mes", "call_timeout_for", "free_port",
           "read_twin"]


Protocol = Literal["rest", "opcua"]


@dataclass(frozen=True)
class StackUrls:
    control_url: str
    aas_url: str
    mes_url: str
    db_path: str
    opcua_url: str = ""  # the OPC UA endpoint, with protocol "opcua"

    def as_dict(self) -> dict[str, str]:
        urls = {"control": self.control_url, "aas": self.aas_url, "mes": self.mes_url,
                "database": self.db_path}
        return urls | ({"opcua": self.opcua_url} if self.opcua_url else {})


def free_port(host: str = "127.0.0.1") -> int:
    """A port that is free right now (for a service started in another process)."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


class ServerThread:
    """A uvicorn server for ``app`` on ``host:port`` (0: a free port) in a daemon thread."""

    def __init__(self, app: FastAPI, host: str = "127.0.0.1", port: int = 0,
                 name: str = "server") -> None:
        self.name = name
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        # uvicorn does not set TCP_NODELAY on sockets it is handed; without it every answer
        # waits ~40 ms for a delayed ACK (Nagle), accepted sockets inherit it on Linux
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise MesError(f"cannot listen on {host}:{port} for the {name}: {exc}") from exc
        self.host = host
        self.port = int(self._sock.getsockname()[1])
        self.server = uvicorn.Server(server_config(app, lifespan="on"))
        self._thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self._sock]},
                                        daemon=True, name=f"flexprod-{name}")

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self, timeout_s: float = 20.0) -> ServerThread:
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not self.server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise MesError(f"the {self.name} did not start on {self.url}")
            time.sleep(0.01)
        return self

    def stop(self, timeout_s: float = 10.0) -> None:
        self.server.should_exit = True
        self._thread.join(timeout_s)
        with contextlib.suppress(OSError):
            self._sock.close()


def _longest_duration(func: FunctionalitySpec) -> float:
    """The nominal duration, or the largest a duration parameter allows."""
    par = next((p for p in func.parameters if p.name == func.duration_param), None)
    if par is None or par.maximum is None:
        return func.duration_s
    return max(func.duration_s, float(par.maximum))


def call_timeout_for(desc: PlantDescription, time_scale: str | float | None) -> float:
    """A call timeout that fits the slowest functionality at this time scale."""
    speed = TimeScale.parse(time_scale).speed
    longest = max((_longest_duration(f) for m in desc.modules for f in m.functionalities),
                  default=0.0)
    if speed is None:
        return 30.0
    return max(30.0, 3.0 * (longest + 60.0) / speed)


def read_twin(aas_url: str, *, auth: httpx.Auth | None = None,
              control_hosts: ControlHosts | None = None, registry: bool = False) -> TwinPlant:
    """The plant as an AAS server (or, with ``registry``, an AAS Registry) describes it: what
    the MES works from. A twin whose URLs leave ``control_hosts`` (default: the host of that
    URL) is refused."""
    with TwinClient(aas_url, auth=auth, control_hosts=control_hosts,
                    registry=registry) as client:
        return client.plant()


def build_mes(twin: TwinPlant, db: str | Path, *, agents: OrderAgents | None = None,
              agent: str | None = None, config: MesConfig | None = None,
              auth: httpx.Auth | None = None, mode: str | None = None,
              hint: str | None = None) -> Mes:
    """An MES over the twin, with its SQLite file and the agents of a backend spec (a model
    working in ``mode``, with an optional ``hint``)."""
    return Mes(OrderStore(db), twin, agents or make_agents(agent, mode=mode, hint=hint),
               config=config, auth=auth)


class Stack:
    """Plant control services + AAS server + MES, started together, stopped together."""

    def __init__(self, *, plant: str | Path | None = None, time_scale: str | float = "instant",
                 agent: str | None = None, db: str | Path | None = None,
                 host: str = "127.0.0.1", control_port: int = 0, aas_port: int = 0,
                 mes_port: int = 0, with_mes: bool = True,
                 plant_state: str | Path | None = None,
                 access: ServiceAccess | None = None, aas_anonymous_read: bool = False,
                 mode: str | None = None, hint: str | None = None,
                 approval: Literal["auto", "manual"] = "auto", protocol: Protocol = "rest",
                 opcua_port: int = 0) -> None:
        if protocol not in ("rest", "opcua"):
            raise MesError(f"protocol {protocol!r}: expected rest or opcua")
        self.protocol: Protocol = protocol
        self.opcua_port = opcua_port
        self.description = load_description(plant)
        self.approval = approval  # manual: every order waits for its approval
        self.time_scale = time_scale
        self.agent = agent
        self.mode, self.hint = mode, hint
        self.host = host
        self._ports = (control_port, aas_port, mes_port)
        self.with_mes = with_mes
        self.access = access or service_access(bind_host=host, internal=True)
        if self.access.internal is None:
            raise MesError("the stack's services need an internal token (internal=True)")
        self._internal = BearerAuth(self.access.internal)
        self._aas_anonymous_read = aas_anonymous_read
        self._tmp: Any = None
        if db is None:
            import tempfile

            self._tmp = tempfile.TemporaryDirectory(prefix="flexprod-")
            db = Path(self._tmp.name) / "mes.db"
        self.db_path = str(db)
        # the plant's own state file: with it a killed stack goes on where it was
        self.journal = PlantJournal(plant_state) if plant_state is not None else None
        self.plant = SimulatedPlant(self.description, time_scale=time_scale,
                                    journal=self.journal)
        self.twin: TwinPlant | None = None
        self.mes: Mes | None = None
        self._servers: list[ServerThread] = []
        self.urls: StackUrls | None = None

    @property
    def token(self) -> str | None:
        """The token made for this start (None when the user gave tokens)."""
        return self.access.generated

    def start(self) -> StackUrls:
        access = self.access.access
        try:
            control_app = create_control_app(self.plant, access=access)
            opcua: OpcUaAddress | None = None
            if self.protocol == "opcua":  # started and stopped by the control app's lifespan
                from flexprod.plant.opcua import serve_opcua  # asyncua: only when asked

                server = serve_opcua(control_app, self.plant, host=self.host,
                                     port=self.opcua_port or free_port(self.host),
                                     access=access)
                opcua = OpcUaAddress(server.endpoint, server.namespace_uri)
            control = ServerThread(control_app, self.host, self._ports[0],
                                   "plant control services").start()
            self._servers.append(control)
            env = build_twin(self.description, control.url, opcua=opcua)
            aas_app = create_aas_app(TwinStore(env), control_auth=self._internal,
                                     access=self.access.for_aas(self._aas_anonymous_read))
            aas = ServerThread(aas_app, self.host, self._ports[1], "AAS server").start()
            self._servers.append(aas)
            mes_url = ""
            if self.with_mes:
                # the plant it started is the only one the MES may reach
                hosts = ControlHosts.of_urls([control.url, *([opcua.endpoint] if opcua else [])])
                self.twin = read_twin(aas.url, auth=self._internal, control_hosts=hosts)
                config = MesConfig(call_timeout_s=call_timeout_for(self.description,
                                                                   self.time_scale),
                                   approval=self.approval)
                self.mes = build_mes(self.twin, self.db_path, agent=self.agent, config=config,
                                     auth=self._internal, mode=self.mode, hint=self.hint)
                mes = ServerThread(create_mes_app(self.mes, access=access), self.host,
                                   self._ports[2], "MES").start()
                self._servers.append(mes)
                mes_url = mes.url
            self.access.publish("flexprod", [u for u in (mes_url, aas.url, control.url,
                                                         opcua.endpoint if opcua else "") if u])
        except (FlexprodError, OSError):
            self.stop()
            raise
        if not self.plant.restored:
            self.plant.reset()  # plant time starts now, not when the process started
        self.urls = StackUrls(control.url, aas.url, mes_url, self.db_path,
                              opcua.endpoint if opcua else "")
        return self.urls

    def stop(self) -> None:
        for server in reversed(self._servers):
            server.stop()
        self._servers.clear()
        self.access.close()
        if self.mes is not None:
            with contextlib.suppress(FlexprodError):
                self.mes.store.close()
        if self.journal is not None:
            self.journal.close()
            self.journal = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> Stack:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
