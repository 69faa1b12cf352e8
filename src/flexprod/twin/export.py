"""Write the twin to a file (AAS 3.0 JSON, XML or AASX), atomically, and read it back."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Literal

from basyx.aas import model

from flexprod.errors import TwinError
from flexprod.twin import encoding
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
        return json.dumps(encoding.environment_jsonable(store), indent=2,
                          ensure_ascii=False).encode("utf-8")
    if fmt == "xml":
        return encoding.xml_bytes(encoding.environment_jsonable(store))
    if fmt == "aasx":
        return encoding.aasx_bytes(encoding.environment_jsonable(store))
    raise TwinError(f"unknown export format {fmt!r} (json, xml, aasx)")


def read_twin_file(path: str | Path, fmt: ExportFormat
                   ) -> model.DictIdentifiableStore[model.Identifiable]:
    """Read a file written by :func:`export_twin` into a basyx object store."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise TwinError(f"cannot read {p}: {exc.strerror}") from exc
    if fmt == "json":
        try:
            return encoding.store_from_jsonable(json.loads(data))
        except ValueError as exc:
            raise TwinError(f"{p} is not JSON: {exc}") from exc
    if fmt == "xml":
        return encoding.store_from_xml(data)
    if fmt == "aasx":
        return encoding.store_from_aasx(data)
    raise TwinError(f"unknown format {fmt!r} (json, xml, aasx)")
