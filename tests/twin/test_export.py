"""Exported files read back with basyx into the same objects; aas-test-engines accepts them."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
from basyx.aas import model
from typer.testing import CliRunner

from flexprod.cli import app as cli
from flexprod.model.description import PlantDescription
from flexprod.twin.builder import TwinEnvironment
from flexprod.twin.export import export_twin, read_twin_file
from flexprod.twin.reader import find_plant_shell, read_plant
from flexprod.twin.server.serialize import to_json


def canonical(obj: model.Identifiable) -> Any:
    data = to_json(obj)
    if isinstance(obj, model.AssetAdministrationShell):  # a set in basyx: order is arbitrary
        data["submodels"] = sorted(data.get("submodels", []), key=lambda r: str(r))
    return data


@pytest.mark.parametrize("fmt", ["json", "aasx", "xml"])
def test_export_reads_back_into_the_same_objects(tmp_path: Path, env: TwinEnvironment,
                                                 plant: PlantDescription, fmt: str) -> None:
    out = export_twin(env, tmp_path / f"twin.{fmt}", fmt)  # type: ignore[arg-type]
    store = read_twin_file(out, fmt)  # type: ignore[arg-type]
    originals = [*env.shells, *env.submodels, *env.concept_descriptions]
    assert len(store) == len(originals)
    for obj in originals:
        assert canonical(store.get_item(obj.id)) == canonical(obj), obj.id
    shells = [o for o in store if isinstance(o, model.AssetAdministrationShell)]
    twin = read_plant(find_plant_shell(shells), store.get_item,  # type: ignore[arg-type]
                      store.get_item)  # type: ignore[arg-type]
    assert twin.description == plant.model_copy(update={"stock": []})


def test_cli_export(tmp_path: Path) -> None:
    out = tmp_path / "plant.aasx"
    result = CliRunner().invoke(cli, ["twin", "export", str(out), "--format", "aasx",
                                      "--control-url", "http://plant.example:80"])
    assert result.exit_code == 0, result.output
    store = read_twin_file(out, "aasx")
    urls = [e.value for sm in store if isinstance(sm, model.Submodel)
            for e in sm.submodel_element if e.id_short == "StatusService"]
    assert urls and all(str(u).startswith("http://plant.example:80/") for u in urls)
    bad = CliRunner().invoke(cli, ["twin", "export", str(out), "--format", "pdf"])
    assert bad.exit_code == 64


def _ate() -> str | None:
    return os.environ.get("FLEXPROD_ATE") or shutil.which("aas_test_engines") or (
        "/work/venv-ate/bin/aas_test_engines"
        if Path("/work/venv-ate/bin/aas_test_engines").exists() else None)


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["json", "xml", "aasx"])
def test_aas_test_engines_accept_the_exported_file(tmp_path: Path, env: TwinEnvironment,
                                                   fmt: str) -> None:
    ate = _ate()
    if ate is None:
        pytest.skip("aas_test_engines not installed (set FLEXPROD_ATE)")
    out = export_twin(env, tmp_path / f"twin.{fmt}", fmt)  # type: ignore[arg-type]
    run = subprocess.run([ate, "check_file", str(out), "--format", fmt],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:]


@pytest.mark.parametrize("fmt", ["json", "xml", "aasx"])
@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")
def test_a_failed_export_leaves_nothing_behind(tmp_path: Path, env: TwinEnvironment,
                                                fmt: Any) -> None:
    from flexprod.errors import TwinError

    with pytest.raises(TwinError, match="cannot write"):
        export_twin(env, tmp_path / "no" / "such" / f"plant.{fmt}", fmt)
    target = tmp_path / f"plant.{fmt}"
    target.write_text("the previous export")
    (tmp_path / f".plant.{fmt}.part").mkdir()  # the temporary name is taken: the write fails
    with pytest.raises(TwinError):
        export_twin(env, target, fmt)
    assert target.read_text() == "the previous export"
