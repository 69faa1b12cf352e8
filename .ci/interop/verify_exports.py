"""Export the twin of every shipped plant as JSON, XML and AASX into OUT and verify each file
with aas-core3.0 (the AAS 3.0 metamodel's reference implementation): print one line, exit 1
on any violation. The files stay in OUT for aas-test-engines' check_file.

    python verify_exports.py OUT
"""

from __future__ import annotations

import json
import sys
import zipfile
from importlib.metadata import version
from pathlib import Path

import aas_core3.jsonization as aas_json
import aas_core3.types as aas_types
import aas_core3.verification as aas_verify
import aas_core3.xmlization as aas_xml

from flexprod.model.description import load_description, reference_plant_path
from flexprod.twin.builder import build_twin
from flexprod.twin.encoding import AASX_DATA_PART
from flexprod.twin.export import export_twin


def environment_of(path: Path) -> aas_types.Environment:
    if path.suffix == ".json":
        return aas_json.environment_from_jsonable(json.loads(path.read_text(encoding="utf-8")))
    if path.suffix == ".xml":
        return aas_xml.environment_from_str(path.read_text(encoding="utf-8"))
    with zipfile.ZipFile(path) as z:
        return aas_json.environment_from_jsonable(json.loads(z.read(AASX_DATA_PART[1:])))


def main(out: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    files = objects = 0
    problems: list[str] = []
    for plant in sorted(reference_plant_path().parent.glob("*.yaml")):
        twin = build_twin(load_description(plant))
        for fmt in ("json", "xml", "aasx"):
            path = export_twin(twin, out / f"{plant.stem}.{fmt}", fmt)  # type: ignore[arg-type]
            env = environment_of(path)
            files += 1
            objects += sum(len(group or []) for group in (
                env.asset_administration_shells, env.submodels, env.concept_descriptions))
            problems += [f"{path.name}: {e.path}: {e.cause}" for e in aas_verify.verify(env)]
    print(f"{'PASS' if not problems else 'FAIL'} aas-core3.0 {version('aas-core3.0')} "
          f"verification: {files} files, {objects} objects, {len(problems)} violations")
    for problem in problems[:20]:
        print("  " + problem)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main(Path(sys.argv[1])))
