"""IDTA's aas-test-engines against our server: every positive and negative check passes.

Slow and opt-in (``pytest -m slow``); needs aas-test-engines in its own environment
(``FLEXPROD_ATE``, default ``aas_test_engines`` on PATH or /work/venv-ate).
"""

from __future__ import annotations

import json
import subprocess
from typing import Any

import pytest

from flexprod.twin.builder import TwinEnvironment
from flexprod.twin.conformance import judge
from flexprod.twin.server import TwinStore, create_aas_app

from .conftest import LiveServer
from .test_export import _ate

SUITES = ["AssetAdministrationShellRepositoryServiceSpecification",
          "SubmodelRepositoryServiceSpecification"]


@pytest.mark.slow
@pytest.mark.parametrize("suite", SUITES)
def test_aas_test_engines_suite_passes(env: TwinEnvironment, suite: str) -> None:
    ate = _ate()
    if ate is None:
        pytest.skip("aas_test_engines not installed (set FLEXPROD_ATE)")
    with LiveServer(create_aas_app(TwinStore(env))) as server:
        run = subprocess.run([ate, "check_server", server.url, suite, "--output", "json"],
                             capture_output=True, text=True, timeout=600)
    verdict = judge(json.loads(run.stdout))
    print(f"{suite}: {verdict.summary()}")
    assert verdict.ok, verdict.failures[:10]
    assert verdict.negative[0] == verdict.negative[1] > 0
    # every positive check passes but those the spec contradicts
    assert verdict.positive[0] + len(verdict.known) == verdict.positive[1]


def _node(message: str, level: int = 0, *children: dict[str, Any]) -> dict[str, Any]:
    return {"m": message, "l": level, "s": list(children)}


def test_judge_accepts_only_failures_known_to_be_wrong() -> None:
    summary = _node("Summary:", 0, _node("Negative tests passed: 3 / 3"),
                    _node("Positive tests passed: 1 / 2"))
    known = _node("Checking GetSubmodelElementByPath-ValueOnly", 2, _node("Positive Tests", 2,
                  _node("test_no_params", 2, _node("Checking Property", 2,
                                                   _node("Expected JSON, got <class 'str'>", 2)),
                        _node("Checking Range", 0, _node("No such element present", 1)))))
    report = _node("Checking compliance", 2, known, summary)
    verdict = judge(report)
    assert verdict.ok and len(verdict.known) == 1 and verdict.negative == (3, 3)
    other = _node("Checking GetAllSubmodels", 2, _node("Got unexpected status code 400", 2))
    verdict = judge(_node("Checking compliance", 2, known, other, summary))
    assert not verdict.ok and verdict.failures[0][-1] == "Got unexpected status code 400"
    assert not judge(_node("Checking compliance", 3, _node("Failed to reach", 3))).ok


def test_the_waiver_matches_its_full_message_only() -> None:
    """A new message under the waived check (a number where a string was) is a failure."""
    summary = _node("Summary:", 0, _node("Negative tests passed: 3 / 3"),
                    _node("Positive tests passed: 1 / 2"))
    for message in ("Expected JSON, got <class 'int'>", "Expected JSON, got <class 'str'> !",
                    "Expected JSON"):
        leaf = _node("Checking GetSubmodelElementByPath-ValueOnly", 2, _node(
            "Checking Property", 2, _node(message, 2)))
        verdict = judge(_node("Checking compliance", 2, leaf, summary))
        assert not verdict.ok and verdict.failures[0][-1] == message


@pytest.mark.slow
def test_ci_conformance_script_serves_with_the_cli_and_counts() -> None:
    import os
    import shutil
    import sys
    from pathlib import Path

    ate = _ate()
    flexprod = shutil.which("flexprod") or str(Path(sys.executable).parent / "flexprod")
    if ate is None or not Path(flexprod).exists():
        pytest.skip("aas_test_engines or the flexprod command not installed")
    script = Path(__file__).resolve().parents[2] / ".ci" / "conformance"
    run = subprocess.run([str(script)], capture_output=True, text=True, timeout=900,
                         env={**os.environ, "FLEXPROD_ATE": ate, "FLEXPROD": flexprod})
    assert run.returncode == 0, run.stdout + run.stderr
    lines = [line for line in run.stdout.splitlines()
             if line.startswith(("PASS", "FAIL", "SKIP"))]
    assert lines and all(not line.startswith("FAIL") for line in lines), run.stdout
    suites = [line for line in lines if "RepositoryServiceSpecification" in line]
    assert len(suites) == 2 and all(line.startswith("PASS") for line in suites)
    assert all("negative" in line and "positive" in line for line in suites)
    assert any(line.startswith("PASS aas-core3.0") and " 0 violations" in line for line in lines)
    assert any(line.startswith("PASS aas-test-engines check_file") for line in lines)
