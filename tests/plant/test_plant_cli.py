"""``flexprod plant check`` and the description validation errors it reports."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from flexprod.cli import app
from flexprod.model.description import reference_plant_path

runner = CliRunner()


@pytest.fixture(scope="module")
def raw() -> dict:
    return yaml.safe_load(reference_plant_path().read_text())


def test_check_reference_plant_prints_ok_and_a_table() -> None:
    result = runner.invoke(app, ["plant", "check", str(reference_plant_path())])
    assert result.exit_code == 0, result.output
    assert "OK" in result.output and "6 modules" in result.output
    assert "robotino_7" in result.output and "M1, M2, M3" in result.output


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: d["modules"][2].update(wheels=3), "unknown key 'wheels'"),
        (lambda d: d["modules"][2]["skills"][0]["realised_by"].append("fly"),
         "no functionality 'fly'"),
        (lambda d: d["modules"][2]["state"][1].update(initial="maybe"), "true or false"),
        (lambda d: d["modules"][3]["state"][0].update(initial="ajar"), "'ajar' is not one of"),
        (lambda d: d["modules"][2]["components"][0]["functionalities"][0]["effects"].append(
            {"expr": "speed = 3"}), "'speed' is not a state variable"),
        (lambda d: d["modules"][2]["components"][0]["functionalities"][0].update(
            travel_to="destination"), "no parameter named 'destination'"),
        (lambda d: d["modules"][4]["skills"][0].update(adds_features=["sparkly"]),
         "unknown feature 'sparkly'"),
        (lambda d: d["modules"][4]["components"][0]["functionalities"][0]["parameters"][0]
         .update(default="purple"), "'purple' is not one of"),
        (lambda d: d["stock"][0]["location"].update(module="cnc_9"), "unknown module 'cnc_9'"),
    ],
)
def test_check_reports_description_errors(raw: dict, mutate, expected: str,
                                          tmp_path: Path) -> None:
    data = copy.deepcopy(raw)
    mutate(data)
    f = tmp_path / "plant.yaml"
    f.write_text(yaml.safe_dump(data))
    result = runner.invoke(app, ["plant", "check", str(f)])
    assert result.exit_code == 1
    text = " ".join(result.output.split())
    assert expected in text and "plant.yaml" in text


def test_check_missing_file_and_bad_yaml(tmp_path: Path) -> None:
    result = runner.invoke(app, ["plant", "check", str(tmp_path / "none.yaml")])
    assert result.exit_code == 1 and "cannot read" in result.output
    bad = tmp_path / "bad.yaml"
    bad.write_text("modules: [unclosed")
    result = runner.invoke(app, ["plant", "check", str(bad)])
    assert result.exit_code == 1 and "not valid YAML" in result.output


def test_serve_rejects_bad_options() -> None:
    result = runner.invoke(app, ["plant", "serve", "--time-scale", "warp"])
    assert result.exit_code == 64 and "time scale" in result.output
    result = runner.invoke(app, ["plant", "serve", "--module", "cnc_9"])
    assert result.exit_code == 1 and "unknown module 'cnc_9'" in result.output
