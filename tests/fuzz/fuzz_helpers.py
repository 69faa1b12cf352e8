"""Shared pieces of the schema fuzz tests: example budgets, settings, response checks.

The apps are fuzzed in process (schemathesis' ASGI transport) from their own OpenAPI
description; nothing here knows the reference plant.
"""

from __future__ import annotations

import json
import os
from typing import Any

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_schema_conformance,
    status_code_conformance,
    unsupported_method,
)

__all__ = ["EXAMPLES", "SLOW_EXAMPLES", "body_json", "fuzz_settings", "spec_checks"]

#: examples per operation in the default run (keeps both apps well under 30 s together)
EXAMPLES = int(os.environ.get("FLEXPROD_FUZZ_EXAMPLES", "6"))
#: examples per operation in the slow run (``pytest -m slow tests/fuzz``)
SLOW_EXAMPLES = 80


def fuzz_settings(examples: int) -> settings:
    """Hypothesis settings for one schemathesis operation: bounded, no deadline, no database
    (replayed shrunk examples from earlier runs would make the budget unpredictable)."""
    return settings(max_examples=examples, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck), derandomize=True)


def spec_checks() -> list[Any]:
    """What every response must satisfy: declared status, content type and schema."""
    return [status_code_conformance, content_type_conformance, response_schema_conformance,
            unsupported_method, negative_data_rejection]


def body_json(response: schemathesis.Response) -> Any:
    """The response body as JSON (an AssertionError names it when it is not)."""
    try:
        return json.loads(response.content or b"null")
    except ValueError as exc:
        raise AssertionError(f"{response.status_code}: the body is not JSON: "
                             f"{response.content[:200]!r}") from exc
