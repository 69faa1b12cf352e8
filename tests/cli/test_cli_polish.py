"""The command line's rough edges (issue 14, item 4): usage errors exit 64, --version,
python -m flexprod and shell completion, a reason said once, long tasks cut, one plan table,
the serve and demo banners, twin export by extension, every problem of a plant file, skills
that add nothing, square brackets kept, the MES's databases ignored by git."""

from __future__ import annotations

import copy
import fnmatch
import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from flexprod import __version__
from flexprod.cli import app
from flexprod.cli.common import TASK_ECHO
from flexprod.model.description import reference_plant_path
from flexprod.stack import Stack, free_port

runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]
WIDE = {"COLUMNS": "250"}
NICE = "and make it look nice "
#: more of a long task than an echo may show
TOO_LONG = NICE * (TASK_ECHO // len(NICE) + 1)


def _out(res: Any) -> str:
    """stdout and stderr together, on one line (rich wraps long lines)."""
    return " ".join((res.output + (getattr(res, "stderr", "") or "")).split())


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    return dict(yaml.safe_load(reference_plant_path().read_text(encoding="utf-8")))


# --- usage errors: 64, apart from a refusal's 2 ------------------------------------------


@pytest.mark.parametrize("args", [
    ["--bogus"],                                   # an unknown option of the root
    ["plan", "drill a hole", "--bogus"],           # ... of a command
    ["frobnicate"],                                # an unknown command
    ["order", "abc"],                              # ... of a group
    ["prompt", "operator"],                        # a missing argument
    ["bench", "--samples", "0"],                   # a value out of its range
    ["orders", "--mes"],                           # an option without its value
])
def test_click_usage_errors_exit_64(args: list[str]) -> None:
    res = runner.invoke(app, args)
    assert res.exit_code == 64, _out(res)
    assert "Traceback" not in _out(res)


@pytest.mark.parametrize(("args", "said"), [
    (["serve", "--approve", "sometimes"], "--approve must be auto or manual"),
    (["serve", "--aas", "http://a:1", "--registry", "http://r:1"], "not both"),
    (["plan", "drill a hole in a steel sheet", "--aas", "http://a:1", "--registry",
      "http://r:1"], "not both"),
    (["order", "schema", "--aas", "http://a:1", "--registry", "http://r:1"], "not both"),
    (["demo", "--time-scale", "warp"], "time scale must be"),
    (["plant", "serve", "--time-scale", "warp"], "time scale must be"),
    (["plan", "drill a hole in a steel sheet", "--mode", "dream"], "unknown mode 'dream'"),
    (["plan", "drill a hole in a steel sheet", "--hint", "oracle"], "unknown hint 'oracle'"),
    (["bench", "--mode", "dream"], "unknown mode 'dream'"),
    (["prompt", "operator", "robotino_7", "T1", "-p", "fast"], "--param needs NAME=VALUE"),
    (["plant", "serve", "--peer", "cnc_1=http://h:1"], "needs --module"),
    (["twin", "export", "--format", "pdf", "plant.json"], "unknown format 'pdf'"),
])
def test_our_own_usage_errors_exit_64_with_one_line(args: list[str], said: str) -> None:
    res = runner.invoke(app, args)
    assert res.exit_code == 64, _out(res)
    assert f"error: {said}" in _out(res) or said in _out(res)
    assert "services on loopback" not in _out(res) and "serving" not in _out(res)


def test_a_refusal_is_still_2_and_bad_input_still_1() -> None:
    assert runner.invoke(app, ["plan", "polish a wooden board"]).exit_code == 2
    assert runner.invoke(app, ["plan", " "]).exit_code == 1
    assert runner.invoke(app, ["plant", "check", "/nonexistent.yaml"]).exit_code == 1


# --- --version, python -m flexprod, completion ------------------------------------------


def test_version_as_an_option_a_command_and_python_dash_m() -> None:
    assert runner.invoke(app, ["--version"]).output.strip() == __version__
    assert runner.invoke(app, ["version"]).output.strip() == __version__
    proc = subprocess.run([sys.executable, "-m", "flexprod", "--version"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == __version__
    usage = subprocess.run([sys.executable, "-m", "flexprod", "plan", "--bogus", "x"],
                           capture_output=True, text=True, timeout=60)
    assert usage.returncode == 64  # the same app, the same codes


def test_shell_completion_is_on(monkeypatch: pytest.MonkeyPatch) -> None:
    helped = _out(runner.invoke(app, ["--help"], env=WIDE))
    assert "--install-completion" in helped and "--show-completion" in helped
    # the shell named, not detected from the parent process (not a shell under every runner)
    monkeypatch.setenv("_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION", "1")
    script = runner.invoke(app, ["--show-completion", "bash"])
    assert script.exit_code == 0 and "_FLEXPROD_COMPLETE=complete_bash" in script.output
    flexprod = Path(sys.executable).with_name("flexprod")
    words = subprocess.run([str(flexprod)], capture_output=True, text=True, timeout=60,
                           env=os.environ | {"_FLEXPROD_COMPLETE": "complete_bash",
                                             "COMP_WORDS": "flexprod order sch",
                                             "COMP_CWORD": "2"})
    assert words.returncode == 0 and words.stdout.split() == ["schema"]


# --- a reason said once, a long task cut ------------------------------------------------


def test_a_refused_demo_says_the_reason_once() -> None:
    res = runner.invoke(app, ["demo", "polish a wooden board", "--time-scale", "instant"],
                        env=WIDE)
    assert res.exit_code == 2
    out = _out(res)
    assert out.count("polishing (M3) is not possible for wood") == 1, out
    assert "Outcome: refused — polishing (M3) is not possible for wood" in out


def test_run_says_a_refusal_once_and_cuts_a_long_task() -> None:
    long_task = "drill a hole into a steel sheet " + NICE * 230
    refused = "blorp " * 850
    assert len(long_task) > 5000 and len(refused) > 5000
    with Stack(time_scale="instant") as stack:
        assert stack.urls is not None
        done = runner.invoke(app, ["run", long_task, "--mes", stack.urls.mes_url], env=WIDE)
        no = runner.invoke(app, ["run", refused, "--mes", stack.urls.mes_url], env=WIDE)
    assert done.exit_code == 0, _out(done)
    assert no.exit_code == 2, _out(no)
    for res in (done, no):
        out = _out(res)
        assert TOO_LONG not in out and "blorp " * (TASK_ECHO // 6 + 1) not in out
        assert "…" in out
    assert len(no.output) < 2000
    assert _out(no).count("the task asks for nothing this plant can do") == 1


def test_plan_and_demo_do_not_echo_a_long_task_in_full() -> None:
    task = "drill a hole into a steel sheet " + NICE * 230
    for args in (["plan", task], ["demo", task, "--time-scale", "instant"]):
        res = runner.invoke(app, args, env=WIDE)
        assert res.exit_code == 0, _out(res)
        assert TOO_LONG not in _out(res), args[0]


# --- one plan table -----------------------------------------------------------------------


def _rows(output: str) -> list[list[str]]:
    """The rows of the plan table: # | skill | module | params | explanation."""
    rows = []
    for line in output.splitlines():
        cells = [c.strip() for c in line.strip().strip("│").split("│")]
        if len(cells) == 5 and cells[0].isdigit():
            rows.append(cells)
    return rows


def test_plan_shows_the_parameters_as_demo_does() -> None:
    task = "drill an 8 mm hole in a steel sheet and coat it red"
    planned = runner.invoke(app, ["plan", task], env={"COLUMNS": "300"})
    demo = runner.invoke(app, ["demo", task, "--time-scale", "instant"],
                         env={"COLUMNS": "300"})
    assert planned.exit_code == 0 and demo.exit_code == 0
    rows = _rows(planned.output)
    assert rows and rows == _rows(demo.output.split("▶")[0])
    params = {r[1]: r[3] for r in rows}
    assert params["M1"] == "diameter_mm=8" and params["P1"] == "color=red"


# --- the banners of serve and demo --keep-running -----------------------------------------


def _read_until(proc: subprocess.Popen[str], marker: str, timeout: float = 60) -> str:
    assert proc.stdout is not None
    seen = ""
    deadline = time.monotonic() + timeout
    while marker not in seen:
        assert time.monotonic() < deadline and proc.poll() is None, seen
        seen += proc.stdout.readline()
    return seen


@pytest.fixture
def stopped() -> Iterator[list[subprocess.Popen[str]]]:
    procs: list[subprocess.Popen[str]] = []
    yield procs
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _start(args: list[str], procs: list[subprocess.Popen[str]],
           env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-m", "flexprod", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            env=os.environ | WIDE | (env or {}))
    procs.append(proc)
    return proc


def test_serve_banner_names_backend_time_scale_and_the_console_login(
        tmp_path: Path, stopped: list[subprocess.Popen[str]]) -> None:
    mes_port = free_port()
    proc = _start(["serve", "--db", str(tmp_path / "mes.db"), "--control-port",
                   str(free_port()), "--aas-port", str(free_port()), "--mes-port",
                   str(mes_port)], stopped)
    banner = _read_until(proc, "Ctrl-C")
    mes = f"http://127.0.0.1:{mes_port}"
    assert re.search(r"^backend +planner$", banner, re.MULTILINE), banner
    assert "time scale realtime (the default" in banner
    # the console's address, never the token (a banner ends up in logs) ...
    assert re.search(rf"^console +{re.escape(mes)}/console/ +\(flexprod console", banner,
                     re.MULTILINE), banner
    token = subprocess.run([sys.executable, "-m", "flexprod", "token", mes],
                           capture_output=True, text=True, timeout=60).stdout.strip()
    assert len(token) >= 20 and token not in banner
    # ... which `flexprod console` puts in the sign-in link, on the user's own request
    link = subprocess.run([sys.executable, "-m", "flexprod", "console", "--mes", mes,
                           "--no-open"], capture_output=True, text=True, timeout=60,
                          env=os.environ | WIDE)
    assert link.returncode == 0, link.stdout + link.stderr
    assert f"console    {mes}/console/login#{token}" in link.stdout
    proc.send_signal(signal.SIGTERM)  # right after the banner: a clean stop
    assert proc.wait(timeout=20) == 0


def test_serve_with_the_users_own_token_prints_the_console_without_it(
        tmp_path: Path, stopped: list[subprocess.Popen[str]]) -> None:
    mes_port = free_port()
    proc = _start(["serve", "--db", str(tmp_path / "mes.db"), "--time-scale", "instant",
                   "--control-port", str(free_port()), "--aas-port", str(free_port()),
                   "--mes-port", str(mes_port)], stopped,
                  env={"FLEXPROD_TOKEN": "a-token-of-my-own-0123456789"})
    banner = _read_until(proc, "Ctrl-C")
    assert re.search(r"^time scale instant$", banner, re.MULTILINE), banner
    assert f"console    http://127.0.0.1:{mes_port}/console/\n" in banner
    assert "a-token-of-my-own" not in banner


def test_demo_keep_running_prints_the_console(
        stopped: list[subprocess.Popen[str]]) -> None:
    proc = _start(["demo", "--time-scale", "instant", "--keep-running"], stopped)
    shown = _read_until(proc, "services keep running")
    mes = re.search(r"MES +(http://\S+)", shown)
    assert mes, shown
    assert re.search(rf"^console +{re.escape(mes.group(1))}/console/ ", shown,
                     re.MULTILINE), shown
    assert "/console/login#" not in shown
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=20) == 0  # the order was done


# --- twin export by extension -------------------------------------------------------------


def test_twin_export_takes_the_format_from_the_extension(tmp_path: Path) -> None:
    for name in ("plant.json", "plant.xml", "plant.AASX"):
        res = runner.invoke(app, ["twin", "export", str(tmp_path / name)])
        assert res.exit_code == 0, _out(res)
    assert json.loads((tmp_path / "plant.json").read_text())["assetAdministrationShells"]
    assert (tmp_path / "plant.xml").read_text().startswith("<?xml")
    assert zipfile.is_zipfile(tmp_path / "plant.AASX")
    unknown = runner.invoke(app, ["twin", "export", str(tmp_path / "plant.txt")])
    assert unknown.exit_code == 64
    assert "cannot tell the format of 'plant.txt'" in _out(unknown)
    assert not (tmp_path / "plant.txt").exists()
    named = runner.invoke(app, ["twin", "export", str(tmp_path / "plant.txt"), "--format",
                                "json"])
    assert named.exit_code == 0 and json.loads((tmp_path / "plant.txt").read_text())


# --- plant check: every problem, and skills that add nothing ------------------------------


def _write(data: dict[str, Any], path: Path) -> Path:
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def test_plant_check_lists_every_problem(raw: dict[str, Any], tmp_path: Path) -> None:
    data = copy.deepcopy(raw)
    t1 = data["modules"][2]["skills"][0]
    t1["realised_bye"] = t1.pop("realised_by")
    data["modules"][2]["wheels"] = 3
    data["modules"][3]["state"][0]["initial"] = "ajar"  # found later: its schema holds
    path = _write(data, tmp_path / "typo.yaml")
    res = runner.invoke(app, ["plant", "check", str(path)], env={"COLUMNS": "300"})
    assert res.exit_code == 1
    lines = [line for line in res.output.splitlines() if line.startswith("error:")]
    assert lines == [
        f"error: {path}: modules[2] (robotino_7).skills[0] (T1): unknown key 'realised_bye'",
        f"error: {path}: modules[2] (robotino_7): unknown key 'wheels'",
        f"error: {path}: modules[2] (robotino_7).skills[0] (T1).realised_by: Field required",
    ], res.output
    assert "more problem" not in res.output and f"3 problems in {path}" in res.output


def test_plant_check_lists_every_dangling_reference(raw: dict[str, Any],
                                                    tmp_path: Path) -> None:
    """A file whose form is right: each reference to nothing is listed, not the first."""
    data = copy.deepcopy(raw)
    data["modules"][1]["skills"][0]["realised_by"] = ["check_raw_materal"]
    data["stock"][0]["material"] = "gold"
    data["stock"][1]["location"]["module"] = "storage_9"  # and the pieces after it still count
    data["stock"][2]["shape"] = "disc"
    path = _write(data, tmp_path / "refs.yaml")
    res = runner.invoke(app, ["plant", "check", str(path)], env={"COLUMNS": "300"})
    assert res.exit_code == 1
    lines = [line for line in res.output.splitlines() if line.startswith("error:")]
    assert [line.split(": ")[2].split(" ")[0] for line in lines] == [
        "modules[1]", "stock[0]", "stock[1]", "stock[2]"], res.output
    assert "no functionality 'check_raw_materal'" in lines[0]
    assert "unknown material 'gold'" in lines[1] and "unknown module 'storage_9'" in lines[2]
    assert "unknown shape 'disc'" in lines[3] and f"4 problems in {path}" in res.output


def test_a_skill_that_adds_nothing_fails_plant_check(raw: dict[str, Any],
                                                      tmp_path: Path) -> None:
    data = copy.deepcopy(raw)
    data["modules"][3]["skills"][0]["realised_by"] = ["clamp", "unclamp"]  # M1: no drill
    data["modules"][4]["skills"][0]["adds_features"] = []  # P1: a process adding nothing
    data["modules"][2]["skills"][0]["realised_by"] = ["move_dock", "undock"]  # T1: no move
    cnc = data["modules"][3]["components"][0]["functionalities"]
    cnc.append({"name": "idle", "description": "do nothing", "duration_s": 1})
    data["modules"][3]["skills"][1]["realised_by"] = ["idle"]  # M2: no effect at all
    path = _write(data, tmp_path / "nothing.yaml")
    res = runner.invoke(app, ["plant", "check", str(path)], env={"COLUMNS": "400"})
    assert res.exit_code == 1
    out = res.output
    assert ("modules[3] (cnc_1).skills[0] (M1): the skill says it adds the feature "
            "'drilled', but none of its functionalities (clamp, unclamp) has the effect "
            "add_feature('drilled')") in out
    assert ("modules[4] (painting_1).skills[0] (P1): the skill adds nothing: a process skill "
            "names the features it adds") in out
    assert "modules[2] (robotino_7).skills[0] (T1): the skill moves nothing" in out
    assert ("modules[3] (cnc_1).skills[1] (M2): the skill adds nothing: none of its "
            "functionalities (idle) has an effect") in out
    assert "4 problems in" in out


@pytest.mark.parametrize("path", sorted(reference_plant_path().parent.glob("*.yaml")),
                         ids=lambda p: p.name)
def test_the_shipped_plants_still_pass_plant_check(path: Path) -> None:
    res = runner.invoke(app, ["plant", "check", str(path)])
    assert res.exit_code == 0, _out(res)


# --- square brackets are text, not markup -------------------------------------------------


def test_square_brackets_in_the_bench_summary_are_kept(tmp_path: Path) -> None:
    suite = tmp_path / "suite.yaml"
    suite.write_text("- id: hole[red]\n  task: drill a hole into a steel sheet\n"
                     "  expect: {outcome: refused}\n  tags: ['[bold]mine']\n", encoding="utf-8")
    res = runner.invoke(app, ["bench", "--suite", str(suite)], env={"COLUMNS": "200"})
    assert res.exit_code == 0, _out(res)
    out = _out(res)
    assert "hole[red]: expected a refusal" in out
    assert "[yellow]" not in out and "[/]" not in out
    assert "[bold]mine" in out


def test_the_llamacpp_install_hint_keeps_its_brackets(tmp_path: Path) -> None:
    model = tmp_path / "model.gguf"
    model.write_bytes(b"GGUF")
    try:
        import llama_cpp  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("llama-cpp-python is installed: there is no install hint to print")
    for args in (["plan", "drill a hole in a steel sheet", "--agent", f"llamacpp:{model}"],
                 ["demo", "--agent", f"llamacpp:{model}", "--time-scale", "instant"]):
        res = runner.invoke(app, args, env={"COLUMNS": "300"})
        assert res.exit_code == 1, _out(res)
        assert "pip install 'flexprod[llamacpp]'" in _out(res), args[0]


# --- git ignores the MES's databases ------------------------------------------------------


def test_gitignore_covers_the_mes_and_plant_databases() -> None:
    patterns = [line.strip() for line in (REPO / ".gitignore").read_text().splitlines()
                if line.strip() and not line.startswith("#")]
    for name in ("flexprod-mes.db", "flexprod-mes.db-wal", "flexprod-mes.db-shm",
                 "flexprod-mes.plant.db", "flexprod-mes.plant.db-wal", "mine.plant.db"):
        assert any(fnmatch.fnmatch(name, p) for p in patterns), name


def test_console_without_a_running_mes_says_so() -> None:
    done = subprocess.run([sys.executable, "-m", "flexprod", "console", "--mes",
                           f"http://127.0.0.1:{free_port()}", "--no-open"],
                          capture_output=True, text=True, timeout=60, env=os.environ | WIDE)
    assert done.returncode == 1 and "no MES answers at" in done.stdout + done.stderr
