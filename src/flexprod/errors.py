"""The one error tree of flexprod.

Every error we raise derives from :class:`FlexprodError`; third-party errors are translated
into these at the adapter that meets them (``raise OurError(...) from exc``). HTTP status codes
are assigned in one place per REST edge, from this tree, never from built-in exceptions.

    FlexprodError
    ├── DescriptionError          a plant description file is invalid (names file and path)
    ├── ExpressionError           a precondition/effect expression cannot be parsed or evaluated
    ├── OrderError                an order (JSON) does not fit the plant (carries the refusal kind)
    ├── PlantError                the (simulated) plant refused a call
    │   ├── UnknownModuleError            404
    │   ├── UnknownFunctionalityError     404
    │   ├── ParameterError                422 (names the parameter and the allowed values)
    │   ├── PreconditionError             409 (the reason and the current state)
    │   ├── FaultError                    injected fault: the call failed (may be retried)
    │   └── InvariantError                a workpiece was lost or duplicated (a bug)
    ├── TwinError
    │   ├── TwinNotFoundError             404 in the AAS API
    │   ├── TwinRequestError              400 in the AAS API (bad id, bad cursor, bad path)
    │   └── TwinConnectionError           an AAS server could not be reached or answered badly
    ├── AgentError
    │   ├── BackendError                  an LLM backend failed (network, auth, bad answer)
    │   ├── ParseError                    an agent's answer could not be parsed
    │   └── PlanRefused                   the task cannot be done (carries the reason)
    ├── MesError
    │   ├── OrderNotFoundError            404 in the MES API
    │   └── ExecutionError                a call failed during execution
    ├── SuiteError                        a benchmark suite file is invalid
    └── SecurityError                     tokens or host allowlists are misconfigured, or a
                                          twin points a call outside the plant's control hosts
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "PLANT_ERROR_STATUS",
    "AgentError",
    "BackendError",
    "DescriptionError",
    "ExecutionError",
    "ExpressionError",
    "FaultError",
    "FlexprodError",
    "InvariantError",
    "MesError",
    "OrderError",
    "OrderNotFoundError",
    "ParameterError",
    "ParseError",
    "PlanRefused",
    "PlantError",
    "PreconditionError",
    "SecurityError",
    "SuiteError",
    "TwinConnectionError",
    "TwinError",
    "TwinNotFoundError",
    "TwinRequestError",
    "UnknownFunctionalityError",
    "UnknownModuleError",
]


class FlexprodError(Exception):
    """Root of every error flexprod raises on purpose."""


class DescriptionError(FlexprodError):
    """A plant description is invalid; the message names the file and the path inside it."""

    def __init__(self, message: str, *, file: str | None = None, path: str | None = None):
        self.file = file
        self.path = path
        where = ""
        if file:
            where += f"{file}: "
        if path:
            where += f"{path}: "
        super().__init__(f"{where}{message}")


class ExpressionError(FlexprodError):
    """A precondition or effect expression is malformed or refers to something unknown."""


class OrderError(FlexprodError):
    """An order asks for something this plant cannot honour; ``kind`` says what sort of thing
    (``material``, ``operation``, ``stock``, ``parameter``, ``language``, ``nothing``,
    ``rules``), the message names the detail and what the plant offers."""

    def __init__(self, message: str, *, kind: str = "parameter"):
        self.kind = kind
        super().__init__(message)


class PlantError(FlexprodError):
    """The plant refused a functionality call; nothing changed."""

    def __init__(self, message: str, *, state: dict[str, Any] | None = None):
        self.state = state
        super().__init__(message)


class UnknownModuleError(PlantError):
    """No module with that id."""


class UnknownFunctionalityError(PlantError):
    """The module has no functionality with that name."""


class ParameterError(PlantError):
    """A parameter is missing, unknown, of the wrong type or out of range.

    ``problem`` says which, for protocols that mark the argument at fault (OPC UA's
    per-argument status codes): ``missing``, ``unknown``, ``type``, ``range``, ``value`` (not
    one of the allowed), ``count`` (too many arguments); None when no one argument is at fault.
    """

    def __init__(
        self,
        message: str,
        *,
        parameter: str | None = None,
        allowed: Any = None,
        state: dict[str, Any] | None = None,
        problem: str | None = None,
    ):
        self.parameter = parameter
        self.allowed = allowed
        self.problem = problem
        super().__init__(message, state=state)


class PreconditionError(PlantError):
    """A precondition of the functionality does not hold in the current state."""


class FaultError(PlantError):
    """A disturbance made the call fail; ``retryable`` says whether trying again may work,
    ``cause`` what happened (the recovery policies of the twin are keyed by it) and
    ``retry_after_s`` when the module will be back (wall seconds), if it knows."""

    def __init__(
        self, message: str, *, retryable: bool = True, state: dict[str, Any] | None = None,
        cause: str = "fault", retry_after_s: float | None = None,
        details: dict[str, Any] | None = None,
    ):
        self.retryable = retryable
        self.cause = cause
        self.retry_after_s = retry_after_s
        self.details = details or {}
        super().__init__(message, state=state)


class InvariantError(PlantError):
    """A workpiece is in no place or in two: a bug in the simulator, never the caller's fault."""


class TwinError(FlexprodError):
    """Something went wrong with the digital twin."""


class TwinNotFoundError(TwinError):
    """No shell, submodel, element or concept description with that id or path."""


class TwinRequestError(TwinError):
    """A request to the AAS API was malformed (bad base64url id, bad cursor, bad idShort path)."""


class TwinConnectionError(TwinError):
    """An AAS server could not be reached or gave an answer we cannot read."""


class AgentError(FlexprodError):
    """An agent could not do its job."""


class BackendError(AgentError):
    """An LLM backend failed: unreachable, refused, timed out, or answered nothing usable."""


class ParseError(AgentError):
    """An agent's answer could not be parsed into steps."""


class PlanRefused(AgentError):
    """The task cannot be done on this plant; ``reason`` says why, ``violations`` lists details."""

    def __init__(self, reason: str, *, violations: list[str] | None = None):
        self.reason = reason
        self.violations = violations or []
        super().__init__(reason)


class MesError(FlexprodError):
    """The MES could not accept or carry out an order."""


class OrderNotFoundError(MesError):
    """No order with that id."""


class ExecutionError(MesError):
    """A functionality call failed while an order ran."""


class SuiteError(FlexprodError):
    """A benchmark suite file is invalid; the message names the case id and the key at fault."""


class SecurityError(FlexprodError):
    """A security setting is unusable (a tokens file readable by others, an unknown role) or a
    twin would send a call outside the plant's control hosts; the message names what and where."""


#: a plant's error class -> (HTTP status, error type); the first matching class (in order)
#: wins. The REST control services answer with it, and the MES's OPC UA client gives an
#: answered refusal the same status, so that the executor decides alike for both protocols.
PLANT_ERROR_STATUS: list[tuple[type[FlexprodError], int, str]] = [
    (UnknownModuleError, 404, "unknown_module"),
    (UnknownFunctionalityError, 404, "unknown_functionality"),
    (ParameterError, 422, "parameter"),
    (PreconditionError, 409, "precondition"),
    (FaultError, 503, "fault"),
    (InvariantError, 500, "invariant"),
    (DescriptionError, 422, "description"),
    (PlantError, 400, "plant"),
    (FlexprodError, 500, "internal"),
]
