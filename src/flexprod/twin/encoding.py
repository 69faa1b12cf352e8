"""The one place AAS objects become AAS 3.0 JSON, XML or AASX bytes (and back).

The server speaks AAS API 3.0, so every form it serves or exports is metamodel 3.0. basyx
(2.2) models and packages the objects; two of its outputs are not 3.0 as they stand: its JSON
carries empty lists (``"specificAssetIds": []``) where the 3.0 schema wants the key left out
(minItems 1; an empty list also breaks AASd-014), and its XML is in the 3.1 namespace. So JSON
is basyx's with empty lists dropped, XML is written from that JSON by aas-core3.0 (the
metamodel's reference implementation, in the 3.0 namespace by construction), and an AASX is
basyx's package whose aas-spec part holds that JSON.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterable, Mapping
from typing import Any

import aas_core3.jsonization as aas_json
import aas_core3.xmlization as aas_xml
from basyx.aas import model
from basyx.aas.adapter import aasx
from basyx.aas.adapter.json import AASToJsonEncoder, read_aas_json_file

from flexprod.errors import TwinError

__all__ = [
    "AASX_DATA_PART",
    "aasx_bytes",
    "environment_jsonable",
    "jsonable",
    "store_from_aasx",
    "store_from_jsonable",
    "store_from_xml",
    "xml_bytes",
]

AASX_DATA_PART = "/aasx/data.json"
_XML_DECLARATION = b'<?xml version="1.0" encoding="UTF-8"?>\n'

Store = model.DictIdentifiableStore[model.Identifiable]


def jsonable(obj: object) -> Any:
    """The AAS 3.0 JSON form of one basyx object, as Python data."""
    return _without_empty_lists(json.loads(json.dumps(obj, cls=AASToJsonEncoder)))


def _without_empty_lists(data: Any) -> Any:
    if isinstance(data, dict):
        return {k: _without_empty_lists(v) for k, v in data.items()
                if not (isinstance(v, list) and not v)}
    if isinstance(data, list):
        return [_without_empty_lists(v) for v in data]
    return data


def environment_jsonable(objects: Iterable[model.Identifiable]) -> dict[str, Any]:
    """An AAS environment holding ``objects``: shells, submodels, concept descriptions."""
    groups: dict[str, list[Any]] = {
        "assetAdministrationShells": [], "submodels": [], "conceptDescriptions": []}
    for obj in objects:
        if isinstance(obj, model.AssetAdministrationShell):
            groups["assetAdministrationShells"].append(jsonable(obj))
        elif isinstance(obj, model.Submodel):
            groups["submodels"].append(jsonable(obj))
        elif isinstance(obj, model.ConceptDescription):
            groups["conceptDescriptions"].append(jsonable(obj))
    return {key: items for key, items in groups.items() if items}


def xml_bytes(environment: dict[str, Any]) -> bytes:
    """The AAS 3.0 XML of an environment given in its JSON form."""
    try:
        env = aas_json.environment_from_jsonable(environment)
    except aas_json.DeserializationException as exc:
        raise TwinError(f"the environment is not valid AAS 3.0 JSON: {exc.path}: {exc.cause}"
                        ) from exc
    return _XML_DECLARATION + aas_xml.to_str(env).encode("utf-8")


def aasx_bytes(environment: dict[str, Any]) -> bytes:
    """An AASX package with one JSON aas-spec part holding the whole environment.

    One part holding everything (basyx's ``write_aas`` would drop the concept descriptions,
    which only external semantic ids reference); basyx writes the package, relationships and
    core properties, then its part is replaced by the 3.0 JSON.
    """
    buf = io.BytesIO()
    with aasx.AASXWriter(buf) as writer:
        writer.write_all_aas_objects(AASX_DATA_PART, store_from_jsonable(environment),
                                     aasx.DictSupplementaryFileContainer(), write_json=True)
    data = json.dumps(environment, ensure_ascii=False).encode("utf-8")
    return _with_part(buf.getvalue(), AASX_DATA_PART.lstrip("/"), data)


def _with_part(package: bytes, name: str, data: bytes) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(package)) as src, \
            zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        if name not in src.namelist():
            raise TwinError(f"the AASX writer wrote no part {name}")
        for info in src.infolist():
            dst.writestr(info, data if info.filename == name else src.read(info))
    return out.getvalue()


def store_from_jsonable(environment: Mapping[str, Any]) -> Store:
    """basyx objects from an environment in its JSON form (strict: a bad object is an error)."""
    return read_aas_json_file(io.StringIO(json.dumps(environment)), failsafe=False)


def store_from_xml(data: bytes) -> Store:
    """basyx objects from AAS 3.0 XML (read by aas-core3.0, since basyx 2.2 reads only 3.1)."""
    try:
        env = aas_xml.environment_from_str(data.decode("utf-8"))
    except (aas_xml.DeserializationException, UnicodeDecodeError) as exc:
        raise TwinError(f"not AAS 3.0 XML: {exc}") from exc
    jsonable_env = aas_json.to_jsonable(env)
    assert isinstance(jsonable_env, Mapping)  # an environment is a JSON object
    return store_from_jsonable(jsonable_env)


def store_from_aasx(data: bytes) -> Store:
    """basyx objects from an AASX package (its JSON or XML aas-spec parts)."""
    store: Store = model.DictIdentifiableStore()
    with aasx.AASXReader(io.BytesIO(data), failsafe=False) as reader:
        reader.read_into(store, aasx.DictSupplementaryFileContainer())
    return store
