"""Files that are not YAML say where, in the file's name, not PyYAML's "<unicode string>"."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexprod.bench.suite import load_suite
from flexprod.errors import DescriptionError, SuiteError
from flexprod.model import load_description

BROKEN = "id: x\nmodules: [\n  - a: b\n"


def test_a_broken_plant_file_names_the_file_line_and_column(tmp_path: Path) -> None:
    f = tmp_path / "plant.yaml"
    f.write_text(BROKEN)
    with pytest.raises(DescriptionError) as exc:
        load_description(f)
    text = str(exc.value)
    assert text.startswith(f"{f}: not valid YAML: line 3, column ")
    assert "<unicode string>" not in text


def test_a_broken_suite_file_names_the_file_line_and_column(tmp_path: Path) -> None:
    f = tmp_path / "suite.yaml"
    f.write_text(BROKEN)
    with pytest.raises(SuiteError) as exc:
        load_suite(f)
    assert str(exc.value).startswith(f"{f}: not valid YAML: line 3, column ")


def test_a_misspelt_case_key_is_named_before_the_missing_one(tmp_path: Path) -> None:
    f = tmp_path / "suite.yaml"
    f.write_text("- id: one\n  tsk: produce a steel sheet with a hole\n"
                 "  expect: {outcome: done}\n")
    with pytest.raises(SuiteError, match="unknown key 'tsk'"):
        load_suite(f)
