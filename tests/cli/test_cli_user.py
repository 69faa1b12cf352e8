"""What a user trips over on the command line: clear one-line errors and the right exit codes."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
from fastapi import FastAPI
from typer.testing import CliRunner

from flexprod.cli import app
from flexprod.cli.common import short
from flexprod.model.description import reference_plant_path
from flexprod.stack import ServerThread
from testkit import authed

runner = CliRunner()


def _out(res: object) -> str:
    """stdout and stderr together, in one line (rich wraps long messages)."""
    text = res.output + (getattr(res, "stderr", "") or "")  # type: ignore[attr-defined]
    return " ".join(text.split())


@pytest.mark.parametrize("command", [["plan", ""], ["plan", "   "], ["run", "", "--mes",
                                     "http://127.0.0.1:9"], ["demo", " "],
                                     ["prompt", "manager", ""]])
def test_an_empty_task_is_bad_input_not_a_refusal(command: list[str]) -> None:
    res = runner.invoke(app, command)
    assert res.exit_code == 1
    assert "the task is empty" in _out(res)
    assert "services on loopback" not in _out(res)  # demo stops before starting anything
    assert res.exception is None or isinstance(res.exception, SystemExit)


@pytest.mark.parametrize("command", [["plan", "", "--json"], ["demo", " ", "--json"],
                                     ["plan", "a steel sheet", "--plant", "/no/such.yaml",
                                      "--json"]])
def test_with_json_an_error_is_json_on_stdout_too(command: list[str]) -> None:
    """A researcher's scripts got an empty stdout (the error only on stderr) under --json."""
    import json

    res = CliRunner().invoke(app, command)
    assert res.exit_code == 1
    answer = json.loads(res.stdout)
    assert answer["outcome"] == "error" and answer["exit_code"] == 1
    assert answer["reason"] and res.stderr.startswith("error: ")  # people still read it


@pytest.mark.parametrize("command", [["plan"], ["run", "--mes", "http://127.0.0.1:9"]])
def test_no_task_at_all_is_a_usage_error(command: list[str]) -> None:
    """A new user found ``flexprod plan`` with nothing exit 1, where the README says a missing
    argument is a usage error (64)."""
    res = runner.invoke(app, command, input="")
    assert res.exit_code == 64, _out(res)
    assert "give a task in words" in _out(res) and "--order FILE" in _out(res)


def test_a_long_task_does_not_flood_the_plan_title() -> None:
    task = "produce a steel sheet with a hole " * 300
    res = runner.invoke(app, ["plan", task], env={"COLUMNS": "200"})
    assert res.exit_code == 0, _out(res)
    assert len(res.output) < len(task)
    assert "…" in res.output


def test_short_keeps_short_text_and_cuts_long_text() -> None:
    assert short("drill  a\nhole") == "drill a hole"
    cut = short("x" * 500, 40)
    assert len(cut) == 40 and cut.endswith("…")


def test_markup_in_a_task_is_printed_as_typed() -> None:
    res = runner.invoke(app, ["plan", "drill a hole [/] into [bold]steel"],
                        env={"COLUMNS": "200"})
    assert res.exit_code == 0, _out(res)
    assert "[/] into [bold]steel" in res.output


def test_a_misspelt_key_is_named_before_the_missing_one(tmp_path: Path) -> None:
    text = reference_plant_path().read_text(encoding="utf-8")
    typo = "        realised_by: [move_dock, load, undock, unload]"
    assert typo in text
    bad = tmp_path / "typo.yaml"
    bad.write_text(text.replace(typo, typo.replace("realised_by", "realised_bye")),
                   encoding="utf-8")
    res = runner.invoke(app, ["plant", "check", str(bad)])
    assert res.exit_code == 1
    out = _out(res)
    assert "typo.yaml" in out and "(robotino_7).skills[0] (T1)" in out
    assert "unknown key 'realised_bye'" in out and "more problem" not in out
    assert "(robotino_7).skills[0] (T1).realised_by: Field required" in out
    assert "Traceback" not in out


def _busy_port() -> socket.socket:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    return sock


@pytest.mark.parametrize("command", [["plant", "serve"], ["twin", "serve"]])
def test_a_port_in_use_is_one_clear_line_and_exit_1(command: list[str]) -> None:
    with _busy_port() as busy:
        port = str(busy.getsockname()[1])
        res = runner.invoke(app, [*command, "--port", port])
    assert res.exit_code == 1
    out = _out(res)
    assert f"cannot listen on 127.0.0.1:{port}" in out and "the port is in use" in out
    assert "serving" not in out  # no banner for a server that never ran


def test_a_port_out_of_range_is_refused() -> None:
    res = runner.invoke(app, ["plant", "serve", "--port", "70000"])
    assert res.exit_code == 1
    assert "a port is 0..65535" in _out(res)


def test_export_into_a_missing_folder_is_a_message(tmp_path: Path) -> None:
    out = tmp_path / "nope" / "plant.aasx"
    res = runner.invoke(app, ["twin", "export", "--format", "aasx", str(out)])
    assert res.exit_code == 1
    assert "does not exist" in _out(res)
    assert not out.exists()


def test_run_against_something_that_is_not_an_mes_says_so() -> None:
    server = ServerThread(FastAPI(), name="not an MES").start()
    try:
        res = runner.invoke(app, ["run", "drill a hole into steel", "--mes", server.url])
    finally:
        server.stop()
    assert res.exit_code == 1
    out = _out(res)
    assert f"the MES at {server.url} did not take the order: HTTP 404" in out
    assert "is this the URL of a flexprod MES" in out


def test_run_with_the_mes_unreachable_is_exit_1() -> None:
    with _busy_port() as sock:
        url = f"http://127.0.0.1:{sock.getsockname()[1]}"
    res = runner.invoke(app, ["run", "drill a hole into steel", "--mes", url])
    assert res.exit_code == 1
    assert f"cannot reach the MES at {url}" in _out(res)


def test_a_refused_demo_shows_the_reason_without_a_call_count() -> None:
    res = runner.invoke(app, ["demo", "polish a wooden board", "--time-scale", "instant"],
                        env={"COLUMNS": "300"})
    assert res.exit_code == 2
    out = _out(res)
    assert "Outcome: refused — polishing (M3) is not possible for wood" in out
    assert "functionality calls" not in out


def test_twin_serve_says_where_it_serves_and_stops_on_sigterm() -> None:
    import signal
    import subprocess
    import sys
    import time

    import httpx

    with _busy_port() as sock:
        port = sock.getsockname()[1]
    flexprod = Path(sys.executable).with_name("flexprod")
    proc = subprocess.Popen([str(flexprod), "twin", "serve", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={"COLUMNS": "300", "PATH": str(flexprod.parent),
                                 "FLEXPROD_RUNTIME_DIR": os.environ["FLEXPROD_RUNTIME_DIR"]})
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                resp = authed.get(f"http://127.0.0.1:{port}/shells", timeout=2)
                break
            except httpx.HTTPError:
                assert proc.poll() is None and time.monotonic() < deadline
                time.sleep(0.1)
        assert resp.status_code == 200 and resp.json()["result"]
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # uvicorn re-raises the signal after its graceful shutdown: "terminated by SIGTERM"
    assert proc.returncode in (0, -signal.SIGTERM)
    assert "Traceback" not in out
    assert f"on http://127.0.0.1:{port} (control services: http://127.0.0.1:5010)" in out


def test_an_unknown_skill_parameter_is_named_with_the_known_ones() -> None:
    res = runner.invoke(app, ["prompt", "operator", "robotino_7", "T1", "-p", "foo=bar"])
    assert res.exit_code == 1
    assert "skill T1 of robotino_7 has no parameter 'foo' (parameters: from, to)" in _out(res)
    res = runner.invoke(app, ["prompt", "operator", "robotino_7", "T1", "-p", "to=cnc_1"])
    assert res.exit_code == 0
    assert "to the CNC machine module" in res.output


def test_a_plant_for_the_disturbance_benchmark_is_a_usage_error() -> None:
    """`bench --disturbances --plant FILE` ran the shipped suite on the reference plants and
    reported its numbers, exit 0: the cases name their plants."""
    res = runner.invoke(app, ["bench", "--disturbances", "--plant",
                              str(reference_plant_path())])
    assert res.exit_code == 64
    assert "each case names the plant" in _out(res)
