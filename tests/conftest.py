"""Settings every test shares."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_runtime_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Generated tokens go to a folder of the test run, never the user's own runtime folder;
    the user's FLEXPROD_TOKEN must not reach the services the tests start."""
    folder = tmp_path_factory.mktemp("runtime")
    mp = pytest.MonkeyPatch()
    mp.setenv("FLEXPROD_RUNTIME_DIR", str(folder))
    mp.delenv("FLEXPROD_TOKEN", raising=False)
    mp.delenv("FLEXPROD_TOKENS_FILE", raising=False)
    yield folder
    mp.undo()


@pytest.fixture(autouse=True, scope="module")
def _forget_finished_apps() -> Iterator[None]:
    """FastAPI keeps up to 4096 endpoints in caches of its own (``fastapi.dependencies.models``),
    and through their closures every app, twin and plant a test made: late in the suite the
    process held 4.8 million objects, each full collection took seconds and timings flaked.
    A server makes its app once; a test module makes dozens."""
    yield
    import fastapi.dependencies.models as models

    for value in vars(models).values():
        if callable(getattr(value, "cache_clear", None)):
            value.cache_clear()
