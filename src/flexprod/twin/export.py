"""Write the twin to a file (JSON, XML or AASX) with basyx's adapters, and read it back."""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path
from typing import Literal

from basyx.aas import model
from basyx.aas.adapter import aasx
from basyx.aas.adapter.json import read_aas_json_file, write_aas_json_file
from basyx.aas.adapter.xml import read_aas_xml_file, write_aas_xml_file

from flexprod.errors import TwinError
from flexprod.twin.builder import TwinEnvironment

__all__ = ["ExportFormat", "export_twin", "read_twin_file"]

ExportFormat = Literal["json", "xml", "aasx"]


def export_twin(env: TwinEnvironment, path: str | Path, fmt: ExportFormat) -> Path:
    """Write all shells, submodels and concept descriptions of ``env`` to ``path``.

    The file is serialised in memory first and then put in place in one step, so a failed
    export (a bad folder, a full disk) leaves no half-written file and no dangling writer.
    """
    out = Path(path)
    data = _serialise(env, fmt)
    tmp = out.with_name(f".{out.name}.part")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, out)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise TwinError(f"cannot write {out}: {exc.strerror}") from exc
    return out


def _serialise(env: TwinEnvironment, fmt: ExportFormat) -> bytes:
    store = env.object_store()
    if fmt == "json":
        text = io.StringIO()
        write_aas_json_file(text, store)
        return text.getvalue().encode("utf-8")
    if fmt == "xml":
        buf = io.BytesIO()
        write_aas_xml_file(buf, store)
        return buf.getvalue()
    if fmt == "aasx":
        buf = io.BytesIO()
        files = aasx.DictSupplementaryFileContainer()
        with aasx.AASXWriter(buf) as writer:
            # one aas-spec part holding every object (write_aas would drop the concept
            # descriptions, which are referenced by external semantic ids only). A JSON
            # part: basyx 2.2 writes XML in the AAS 3.1 namespace, which AAS 3.0 tools
            # (aas-test-engines 1.0.3) reject, while the JSON is the same in both.
            writer.write_all_aas_objects("/aasx/data.json", store, files, write_json=True)
        return buf.getvalue()
    raise TwinError(f"unknown export format {fmt!r} (json, xml, aasx)")


def read_twin_file(path: str | Path, fmt: ExportFormat
                   ) -> model.DictIdentifiableStore[model.Identifiable]:
    """Read a file written by :func:`export_twin` into a basyx object store."""
    p = Path(path)
    try:
        if fmt == "json":
            with p.open(encoding="utf-8") as f:
                return read_aas_json_file(f, failsafe=False)
        if fmt == "xml":
            with p.open("rb") as f:
                return read_aas_xml_file(f, failsafe=False)
        if fmt == "aasx":
            store: model.DictIdentifiableStore[model.Identifiable] = model.DictIdentifiableStore()
            with aasx.AASXReader(p) as reader:
                reader.read_into(store, aasx.DictSupplementaryFileContainer())
            return store
    except OSError as exc:
        raise TwinError(f"cannot read {p}: {exc.strerror}") from exc
    raise TwinError(f"unknown format {fmt!r} (json, xml, aasx)")
