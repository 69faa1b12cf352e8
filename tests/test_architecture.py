"""The layering of DESIGN.md §1 and the explicit public surface of each module."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import flexprod

SRC = Path(flexprod.__file__).resolve().parent

# package -> packages of ours it must never import
FORBIDDEN = {
    "model": ["flexprod.plant", "flexprod.twin", "flexprod.agents", "flexprod.mes",
              "flexprod.cli", "flexprod.bench", "flexprod.stack"],
    "plant": ["flexprod.twin", "flexprod.agents", "flexprod.mes", "flexprod.cli",
              "flexprod.bench", "flexprod.stack"],
    "twin": ["flexprod.plant", "flexprod.agents", "flexprod.mes", "flexprod.cli",
             "flexprod.bench", "flexprod.stack"],
    "agents": ["flexprod.plant", "flexprod.mes", "flexprod.cli", "flexprod.bench",
               "flexprod.stack"],
    "mes": ["flexprod.plant", "flexprod.cli", "flexprod.bench", "flexprod.stack"],
    # a client of the MES's API: it never holds the plant, the MES or a plant URL
    "mcp_server": ["flexprod.plant", "flexprod.mes", "flexprod.cli", "flexprod.bench",
                   "flexprod.stack"],
}


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.level:  # relative import: resolve against the file's package
                pkg = ".".join(path.relative_to(SRC.parent).parent.parts)
                base = pkg.rsplit(".", node.level - 1)[0] if node.level > 1 else pkg
                names.append(f"{base}.{node.module}")
            else:
                names.append(node.module)
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_layers_import_only_downwards(package: str) -> None:
    offenders = []
    for path in sorted((SRC / package).rglob("*.py")):
        for name in _imports(path):
            for bad in FORBIDDEN[package]:
                if name == bad or name.startswith(bad + "."):
                    offenders.append(f"{path.relative_to(SRC)} imports {name}")
    assert offenders == []


def _modules() -> list[str]:
    return sorted(
        m.name for m in pkgutil.walk_packages([str(SRC)], prefix="flexprod.")
        if not m.name.split(".")[-1].startswith("_")
    )


@pytest.mark.parametrize("name", _modules())
def test_every_module_declares_an_honest_public_surface(name: str) -> None:
    mod = importlib.import_module(name)
    exported = getattr(mod, "__all__", None)
    if exported is None:
        # command modules and app entry points are not libraries; everything else declares it
        assert name.startswith(("flexprod.cli.", "flexprod.bench.suites")) or name.endswith(
            "__main__"), f"{name} has no __all__"
        return
    missing = [n for n in exported if not hasattr(mod, n)]
    assert missing == [], f"{name}.__all__ names missing attributes: {missing}"
