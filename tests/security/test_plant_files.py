"""Hostile plant files: each is refused at once with one clear line, in bounded memory.

The attacks (found by attacking ``flexprod plant check`` and ``flexprod demo --plant``): a
"billion laughs" of nested YAML aliases, an alias inside its own anchor, 100 000 nested
``not`` in a condition, a 50 MB stock list. Both commands must report them the same way
(``error: FILE: …``, exit 1) and never start a service. Legit files, modest anchors included,
still load.
"""

from __future__ import annotations

import contextlib
import copy
import gc
import json
import os
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from flexprod.bench.suite import load_suite
from flexprod.cli import app
from flexprod.errors import DescriptionError, SuiteError
from flexprod.model import yaml_limits
from flexprod.model.description import load_description, reference_plant_path
from flexprod.model.expressions import MAX_EXPRESSION_DEPTH, parse_condition
from flexprod.model.generate import generate_plant
from flexprod.model.yaml_limits import (
    MAX_ALIASES,
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    YamlLimitError,
    safe_load_limited,
)

runner = CliRunner()

#: what "fast" means for a refusal (the attacks ran for minutes, or for ever), in seconds of
#: the refusing thread's CPU, without the cyclic collector (see :func:`_fast`)
FAST_S = 2.0
#: what "bounded memory" means for a refusal (the attacks took gigabytes)
BOUNDED_BYTES = 64 * 1024 * 1024


@contextlib.contextmanager
def _fast(limit_s: float = FAST_S) -> Iterator[None]:
    """The block costs its thread less than ``limit_s`` of CPU. Not wall time, and not the
    collector's: late in the suite the test process holds millions of objects, and one full
    collection, or a busy CI machine, once made a 0.2 s refusal take 3.4 s."""
    gc.disable()
    t0 = time.thread_time()
    try:
        yield
    finally:
        spent = time.thread_time() - t0
        gc.enable()
    assert spent < limit_s, f"took {spent:.2f} s of CPU"


def _out(res: Any) -> str:
    """stdout and stderr together, in one line (rich wraps long messages)."""
    text = res.output + (getattr(res, "stderr", "") or "")
    return " ".join(text.split())


@pytest.fixture(params=["libyaml", "python"])
def parser(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Both parsers the limited loader may run on (libyaml when installed, PyYAML's own)."""
    if request.param == "python":
        monkeypatch.setattr(yaml_limits, "_Loader", yaml_limits._PyLoader)
    elif not getattr(yaml, "__with_libyaml__", False):
        pytest.skip("libyaml is not installed")
    return str(request.param)


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    return yaml.safe_load(reference_plant_path().read_text(encoding="utf-8"))


def _with_note(raw: dict[str, Any], initial_yaml: str, tmp_path: Path) -> Path:
    """The reference plant with a ``str`` state variable whose initial value is given as YAML
    text (the place where the attacks put their payload: ``initial`` takes any value)."""
    data = copy.deepcopy(raw)
    data["modules"][2]["state"].append({"name": "note", "type": "str", "initial": "PAYLOAD"})
    text = yaml.safe_dump(data, sort_keys=False).replace("initial: PAYLOAD",
                                                         f"initial: {initial_yaml}")
    path = tmp_path / "plant.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _laughs(levels: int = 9, width: int = 10) -> str:
    """``[&a ["x", …], &b [*a, …], …]``: width**levels strings once expanded."""
    parts = ["&a [" + ", ".join(['"x"'] * width) + "]"]
    names = "abcdefghijklmnopqrstuvwxyz"
    for prev, cur in zip(names[: levels - 1], names[1:levels], strict=True):
        parts.append(f"&{cur} [" + ", ".join([f"*{prev}"] * width) + "]")
    return "[" + ", ".join(parts) + "]"


def _refused_fast(path: Path, *expected: str) -> str:
    """load_description refuses ``path`` with a DescriptionError naming the file and every
    ``expected`` text, well under FAST_S and BOUNDED_BYTES; returns the message."""
    tracemalloc.start()
    try:
        with _fast(), pytest.raises(DescriptionError) as exc:
            load_description(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    message = str(exc.value)
    assert message.startswith(f"{path}: "), message
    for text in expected:
        assert text in message, message
    assert peak < BOUNDED_BYTES, f"peak {peak / 2**20:.0f} MiB"
    assert len(message) < 400, "the message is one line, not the payload"
    return message


def _check_and_demo_refuse(path: Path, expected: str) -> None:
    """``plant check`` and ``demo --plant`` print the same one line and exit 1."""
    check = runner.invoke(app, ["plant", "check", str(path)])
    assert check.exit_code == 1, _out(check)
    assert f"error: {path}: " in _out(check) and expected in _out(check)
    assert check.exception is None or isinstance(check.exception, SystemExit)
    demo = runner.invoke(app, ["demo", "--plant", str(path), "--time-scale", "instant"])
    assert demo.exit_code == 1, _out(demo)
    assert f"error: {path}: " in _out(demo) and expected in _out(demo)
    assert "services on loopback" not in _out(demo)
    assert demo.exception is None or isinstance(demo.exception, SystemExit)


# --- the attacks -------------------------------------------------------------------------


def test_billion_laughs_in_initial_is_refused(raw: dict[str, Any], tmp_path: Path) -> None:
    path = _with_note(raw, _laughs(), tmp_path)
    _refused_fast(path, "refused: line ", "MAX_NODES")
    _check_and_demo_refuse(path, "MAX_NODES")


def test_many_aliases_are_refused(raw: dict[str, Any], tmp_path: Path) -> None:
    """Wide rather than deep: each alias is cheap, their number is the limit."""
    path = _with_note(raw, "[&s one, " + ", ".join(["*s"] * (MAX_ALIASES + 1)) + "]",
                      tmp_path)
    message = _refused_fast(path, "MAX_ALIASES", f"more than {MAX_ALIASES} YAML aliases")
    assert "line " in message and "column " in message
    _check_and_demo_refuse(path, "MAX_ALIASES")


@pytest.mark.parametrize("payload", ["&r [*r]", "&r {loop: *r}", "&r [[[*r]]]"])
def test_a_recursive_alias_is_refused(raw: dict[str, Any], tmp_path: Path,
                                      payload: str) -> None:
    path = _with_note(raw, payload, tmp_path)
    _refused_fast(path, "recursive YAML alias", "*r")
    _check_and_demo_refuse(path, "recursive YAML alias")


def test_deep_nesting_is_refused(raw: dict[str, Any], tmp_path: Path) -> None:
    path = _with_note(raw, "[" * 100_000 + "]" * 100_000, tmp_path)
    _refused_fast(path, "MAX_DEPTH", f"deeper than {MAX_DEPTH} levels")
    _check_and_demo_refuse(path, "MAX_DEPTH")


@pytest.mark.parametrize(("text", "limit", "line"), [
    ("s: &s [1]\n" + "".join(f"k{i}: *s\n" for i in range(MAX_ALIASES + 1)), "MAX_ALIASES",
     MAX_ALIASES + 2),
    ("a: &r [1, [2, *r]]\n", "recursive alias", 1),
    ("a:\n" + "".join("  " * i + "- \n" for i in range(1, 80)) + "  " * 80 + "x\n",
     "MAX_DEPTH", MAX_DEPTH + 1),
    ("[" * 100_000 + "]" * 100_000, "MAX_DEPTH", 1),
    ("a: &a [" + ", ".join(["x"] * 10_000) + "]\n"
     + "".join(f"b{i}: *a\n" for i in range(MAX_NODES // 10_000)), "MAX_NODES", None),
])
def test_each_limit_on_both_parsers(parser: str, text: str, limit: str,
                                    line: int | None) -> None:
    with _fast(), pytest.raises(YamlLimitError) as exc:
        safe_load_limited(text)
    assert exc.value.limit == limit, str(exc.value)
    if line is not None:
        assert exc.value.line == line, str(exc.value)
    assert str(exc.value).startswith(f"line {exc.value.line}, column ")


def test_deep_nesting_through_aliases_is_refused() -> None:
    """Each anchor within the limit, the document as written out beyond it."""
    text = "a: &a " + "[" * 40 + "]" * 40 + "\nb: " + "[" * 40 + "*a" + "]" * 40 + "\n"
    with pytest.raises(YamlLimitError, match="MAX_DEPTH") as exc:
        safe_load_limited(text)
    assert exc.value.line == 2


def test_100000_nested_not_in_a_condition_is_refused(raw: dict[str, Any],
                                                     tmp_path: Path) -> None:
    data = copy.deepcopy(raw)
    func = data["modules"][2]["components"][0]["functionalities"][0]
    func.setdefault("preconditions", []).append({"expr": "not " * 100_000 + "docked"})
    path = tmp_path / "plant.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    _refused_fast(path, "modules[2] (robotino_7)", "preconditions", "MAX_EXPRESSION")
    _check_and_demo_refuse(path, "MAX_EXPRESSION")


@pytest.mark.parametrize("source", [
    "not " * (MAX_EXPRESSION_DEPTH + 1) + "x",  # short, but deep
    "-" * 3_000 + "x",  # deep enough for Python's own parser to give up
    "not " * 5_000 + "x",  # long: RecursionError in ast.parse before the fix
    "not " * 100_000 + "x",  # MemoryError in ast.parse before the fix
    "[" * 150 + "x" + "]" * 150,
])
def test_deep_expressions_are_expression_errors(source: str) -> None:
    from flexprod.errors import ExpressionError

    with _fast(), pytest.raises(ExpressionError, match="MAX_EXPRESSION_(DEPTH|CHARS)") as exc:
        parse_condition(source)
    assert len(str(exc.value)) < 300


def test_a_deep_effect_is_an_expression_error() -> None:
    from flexprod.errors import ExpressionError
    from flexprod.model.expressions import parse_effect

    with pytest.raises(ExpressionError, match="MAX_EXPRESSION_DEPTH"):
        parse_effect("docked = " + "not " * 40 + "docked")


def test_a_50_mb_stock_list_is_refused_by_its_size(raw: dict[str, Any],
                                                   tmp_path: Path) -> None:
    data = copy.deepcopy(raw)
    data.pop("stock", None)
    path = tmp_path / "plant.yaml"
    line = "  - {id: wp_%07d, material: steel, location: {module: storage_1, place: A1}}\n"
    with path.open("w", encoding="utf-8") as fh:
        fh.write(yaml.safe_dump(data, sort_keys=False))
        fh.write("stock:\n")
        i = 0
        while fh.tell() < 50 * 1024 * 1024:
            fh.write("".join(line % (i + k) for k in range(1000)))
            i += 1000
    _refused_fast(path, "MAX_FILE_BYTES", "larger than 2 MiB")
    _check_and_demo_refuse(path, "MAX_FILE_BYTES")


@pytest.mark.slow  # a timing over big files: ~11 s on 2 cores
def test_a_big_stock_within_the_limits_loads_in_linear_time(raw: dict[str, Any],
                                                            tmp_path: Path) -> None:
    """6000 workpieces on 6000 places: each place was looked up in a list (7 s for 8000)."""
    def seconds(n: int) -> float:  # the best of two: other work on the machine only adds
        data = copy.deepcopy(raw)
        storage = next(m for m in data["modules"] if m["id"] == "storage_1")
        storage["places"] = storage["places"] + [{"name": f"X{i}"} for i in range(n)]
        data["stock"] = data["stock"] + [
            {"id": f"wp_{i}", "material": "steel", "location": {"module": "storage_1",
                                                               "place": f"X{i}"}}
            for i in range(n)]
        path = tmp_path / f"plant{n}.yaml"
        path.write_text(json.dumps(data, indent=1), encoding="utf-8")  # YAML too, written fast
        best = float("inf")
        for _ in range(2):
            with _no_gc():
                t0 = time.perf_counter()
                assert len(load_description(path).stock) == len(raw["stock"]) + n
                best = min(best, time.perf_counter() - t0)
        return best

    small, big = seconds(750), seconds(6000)
    # 8× the workpieces: about 8× the time when linear, 64× when quadratic (room for a busy
    # machine between the two)
    assert big < 24 * small + 0.1, (small, big)


@contextlib.contextmanager
def _no_gc() -> Iterator[None]:
    """Time the code, not the collector: after other tests the heap is large, and a cyclic
    collection during the big run (not the small one) looks like quadratic work."""
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def _bulk(raw: dict[str, Any], kind: str, n: int) -> dict[str, Any]:
    data = copy.deepcopy(raw)
    if kind == "variables x functionalities":
        mod = data["modules"][3]
        mod["state"] += [{"name": f"v{i}", "type": "bool", "initial": False} for i in range(n)]
        mod["components"][0]["functionalities"] += [
            {"name": f"f{i}", "description": "x", "duration_s": 1, "message": "{v0}",
             "preconditions": [{"expr": "v0 == false"}],
             "effects": [{"expr": f"v{i} = true"}]} for i in range(n)]
    else:  # the same skill ids on two modules
        for mi in (3, 4):
            mod = data["modules"][mi]
            func = mod["components"][0]["functionalities"][0]["name"]
            mod["skills"] = [{"id": f"Z{i}", "name": f"z{i}", "description": "x",
                              "kind": "process", "realised_by": [func]} for i in range(n)]
    return data


@pytest.mark.slow  # a timing over big files: ~16 s each on 2 cores
@pytest.mark.parametrize("kind", ["variables x functionalities", "shared skill ids"])
def test_cross_reference_checks_are_linear(raw: dict[str, Any], kind: str) -> None:
    """Within the node budget, but quadratic before: seconds for 5000, minutes for more."""
    from flexprod.model.description import parse_description

    def seconds(n: int) -> float:  # the best of three: other work on the machine only adds
        data = _bulk(raw, kind, n)
        best = float("inf")
        for _ in range(3):
            with _no_gc():
                t0 = time.perf_counter()
                parse_description(data)
                best = min(best, time.perf_counter() - t0)
        return best

    small, big = seconds(1000), seconds(8000)
    # 8× the items: about 8× the time when linear, 64× when quadratic (a ratio with room for
    # a busy machine between the two)
    assert big < 24 * small + 0.1, (small, big)


def test_a_big_flat_list_under_the_size_limit_is_refused_by_its_values() -> None:
    text = "[" + ",".join(["1"] * (MAX_NODES + 10)) + "]"
    assert len(text.encode()) < MAX_FILE_BYTES
    with _fast(), pytest.raises(YamlLimitError, match="MAX_NODES"):
        safe_load_limited(text)


def test_a_list_as_initial_of_a_str_variable_is_refused(raw: dict[str, Any],
                                                        tmp_path: Path) -> None:
    """No aliases needed to put a big value where every state answer copies it."""
    path = _with_note(raw, "[x, y, z]", tmp_path)
    _refused_fast(path, "state[", "(note).initial", "a str state variable needs a single str")


@pytest.mark.parametrize(("content", "expected"), [
    (b"id: x\nname: \xff\xfe\n", "not UTF-8"),
    (b"id: x\ncreated: 2001-13-01\n", "month must be in 1..12"),
    (b"id: x\nbig: " + b"1" * 5000 + b"\n", "cannot read the value"),
])
def test_unreadable_values_are_description_errors(tmp_path: Path, content: bytes,
                                                  expected: str) -> None:
    """Before, these escaped as a UnicodeDecodeError or ValueError traceback."""
    path = tmp_path / "plant.yaml"
    path.write_bytes(content)
    _refused_fast(path, "not valid YAML", expected)
    check = runner.invoke(app, ["plant", "check", str(path)])
    assert check.exit_code == 1 and expected in _out(check)
    assert check.exception is None or isinstance(check.exception, SystemExit)


def test_demo_refuses_a_billion_laughs_in_a_separate_process(raw: dict[str, Any],
                                                             tmp_path: Path) -> None:
    """The real command line, as the attack ran it: one line on stderr, exit 1, no
    traceback, and it ends (it grew 23 MB/s for ever)."""
    path = _with_note(raw, _laughs(), tmp_path)
    proc = subprocess.run(
        [sys.executable, "-c", "from flexprod.cli import main; main()", "demo", "--plant",
         str(path), "--time-scale", "instant"],
        capture_output=True, text=True, timeout=60, env={**os.environ, "COLUMNS": "300"},
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: refused: line ")


def test_a_suite_file_gets_the_same_limits(tmp_path: Path) -> None:
    path = tmp_path / "suite.yaml"
    path.write_text("- id: one\n  task: &t " + _laughs() + "\n", encoding="utf-8")
    with pytest.raises(SuiteError, match="refused: line .*MAX_NODES"):
        load_suite(path)
    path.write_text("- &r [*r]\n", encoding="utf-8")
    with pytest.raises(SuiteError, match="recursive YAML alias"):
        load_suite(path)


# --- what must still work ----------------------------------------------------------------


@pytest.mark.parametrize("path", sorted((reference_plant_path().parent).glob("*.yaml")),
                         ids=lambda p: p.name)
def test_shipped_plants_still_load_as_before(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    assert safe_load_limited(text) == yaml.safe_load(text)
    assert load_description(path).modules
    res = runner.invoke(app, ["plant", "check", str(path)])
    assert res.exit_code == 0, _out(res)


def test_the_generated_50_module_plant_still_loads(tmp_path: Path) -> None:
    plant = generate_plant()
    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump(plant.model_dump(mode="json"), sort_keys=False),
                    encoding="utf-8")
    with _fast(FAST_S * 2):
        loaded = load_description(path)
    assert len(loaded.modules) == 50 and loaded == plant
    res = runner.invoke(app, ["plant", "check", str(path)])
    assert res.exit_code == 0 and "50 modules" in _out(res)


def test_modest_anchors_and_merge_keys_still_work(raw: dict[str, Any], tmp_path: Path) -> None:
    """A nameplate shared through an anchor and a merge key: the same plant as written out."""
    plate = raw["modules"][3]["nameplate"]
    data = copy.deepcopy(raw)
    data["modules"][3]["nameplate"] = "PLATE"
    data["modules"][4]["nameplate"] = "MERGED"
    data["modules"][5]["nameplate"] = "SHARED"
    flow = yaml.safe_dump(plate, default_flow_style=True, width=1000).strip()
    text = (yaml.safe_dump(data, sort_keys=False)
            .replace("nameplate: PLATE", f"nameplate: &plate {flow}")
            .replace("nameplate: MERGED", "nameplate: {<<: *plate, serial_number: PT-0001}")
            .replace("nameplate: SHARED", "nameplate: *plate"))
    anchored = tmp_path / "anchored.yaml"
    anchored.write_text(text, encoding="utf-8")
    expected = copy.deepcopy(raw)
    expected["modules"][4]["nameplate"] = {**plate, "serial_number": "PT-0001"}
    expected["modules"][5]["nameplate"] = plate
    plain = tmp_path / "plain.yaml"
    plain.write_text(yaml.safe_dump(expected, sort_keys=False), encoding="utf-8")
    assert load_description(anchored) == load_description(plain)
    assert load_description(anchored).modules[5].nameplate.manufacturer == "EMCO"


@pytest.mark.parametrize("text", [
    "", "# only a comment\n", "---\n", "a: &a 1\nb: *a\n",
    "- &x {a: 1, b: [1, 2]}\n- *x\n- <<: *x\n  c: 3\n",
    "base: &b {x: 1}\nd:\n  <<: [*b]\n  y: 2\n", "? a\n: c\n", "!!set {a, b}",
    "x: !!binary aGVsbG8=", "when: 2001-12-14", "a: []",
    "s: &s [1]\n" + "".join(f"k{i}: *s\n" for i in range(MAX_ALIASES)),
])
def test_the_limited_loader_reads_what_safe_load_reads(parser: str, text: str) -> None:
    assert safe_load_limited(text) == yaml.safe_load(text)


@pytest.mark.parametrize(("text", "problem"), [
    ("a: *nowhere", "undefined alias"), ("a: &x 1\nb: &x 2", "duplicate anchor"),
    ("--- 1\n--- 2", "single document"), ("a: [", "expected"),
    ("? [a, b]\n: c\n", "unhashable key"),
])
def test_broken_yaml_is_still_a_yaml_error(parser: str, text: str, problem: str) -> None:
    with pytest.raises(yaml.YAMLError, match=problem) as exc:
        safe_load_limited(text)
    assert not isinstance(exc.value, YamlLimitError)

