"""The read-only object store the AAS server serves: shells, submodels, concept descriptions.

Lookups raise :class:`~flexprod.errors.TwinNotFoundError`; the REST edge maps that to 404.
"""

from __future__ import annotations

import re

from basyx.aas import model

from flexprod.errors import TwinNotFoundError, TwinRequestError
from flexprod.twin.builder import TwinEnvironment
from flexprod.twin.values import children

__all__ = ["TwinStore", "parse_id_short_path"]

_NAME = r"[A-Za-z][A-Za-z0-9_-]*"
_PATH_RE = re.compile(rf"{_NAME}(\[\d+\])*(\.{_NAME}(\[\d+\])*)*")
_TOKEN_RE = re.compile(rf"({_NAME})|\[(\d+)\]")


def parse_id_short_path(path: str) -> list[str | int]:
    """Split ``a.b[2].c`` into ``["a", "b", 2, "c"]``; TwinRequestError if malformed."""
    if not _PATH_RE.fullmatch(path):
        raise TwinRequestError(f"{path!r} is not a valid idShort path")
    return [name if name else int(index) for name, index in _TOKEN_RE.findall(path)]


class TwinStore:
    """Shells, submodels and concept descriptions in a stable order, looked up by id."""

    def __init__(self, env: TwinEnvironment):
        self.env = env
        self.shells = list(env.shells)
        self.submodels = list(env.submodels)
        self.concept_descriptions = list(env.concept_descriptions)
        self._shells = {s.id: s for s in self.shells}
        self._submodels = {s.id: s for s in self.submodels}
        self._cds = {c.id: c for c in self.concept_descriptions}

    def shell(self, shell_id: str) -> model.AssetAdministrationShell:
        shell = self._shells.get(shell_id)
        if shell is None:
            raise TwinNotFoundError(f"no shell with id {shell_id!r}")
        return shell

    def submodel(self, submodel_id: str) -> model.Submodel:
        sm = self._submodels.get(submodel_id)
        if sm is None:
            raise TwinNotFoundError(f"no submodel with id {submodel_id!r}")
        return sm

    def concept_description(self, cd_id: str) -> model.ConceptDescription:
        cd = self._cds.get(cd_id)
        if cd is None:
            raise TwinNotFoundError(f"no concept description with id {cd_id!r}")
        return cd

    def submodel_ids(self, shell_id: str) -> list[str]:
        """The ids of a shell's submodels in a stable order."""
        shell = self.shell(shell_id)
        order = self.env.submodel_order.get(shell_id)
        if order is not None:
            return list(order)
        return sorted(str(ref.key[0].value) for ref in shell.submodel)

    def shell_submodel(self, shell_id: str, submodel_id: str) -> model.Submodel:
        """A submodel reached through a shell: 404 unless the shell refers to it."""
        if submodel_id not in self.submodel_ids(shell_id):
            raise TwinNotFoundError(f"shell {shell_id!r} has no submodel {submodel_id!r}")
        return self.submodel(submodel_id)

    @staticmethod
    def element(submodel: model.Submodel, path: str) -> model.SubmodelElement:
        """The element at an idShort path (``Functionalities.move_dock.Parameters[0]``)."""
        node: model.Submodel | model.SubmodelElement = submodel
        for token in parse_id_short_path(path):
            if isinstance(token, int):
                if not isinstance(node, model.SubmodelElementList):
                    raise TwinNotFoundError(f"{path!r}: index [{token}] on a non-list")
                items = list(node.value)
                if token >= len(items):
                    raise TwinNotFoundError(f"{path!r}: index [{token}] out of range")
                node = items[token]
            else:
                if isinstance(node, model.SubmodelElementList):
                    raise TwinNotFoundError(f"{path!r}: list items have no idShort")
                found = next((e for e in _named_children(node) if e.id_short == token), None)
                if found is None:
                    raise TwinNotFoundError(
                        f"submodel {submodel.id!r} has no element at {path!r}")
                node = found
        assert isinstance(node, model.SubmodelElement)
        return node


def _named_children(node: model.Submodel | model.SubmodelElement) -> list[model.SubmodelElement]:
    if isinstance(node, model.AnnotatedRelationshipElement):
        return list(node.annotation)
    return children(node)
