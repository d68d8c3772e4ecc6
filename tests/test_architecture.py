"""Layer rules and public surfaces (DESIGN.md: arrows point one way)."""

from __future__ import annotations

import ast
import importlib
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FORBIDDEN = {
    "optim": {
        "pydantic",
        "pydantic_settings",
        "fastapi",
        "httpx",
        "uvicorn",
        "schemas",
        "service",
        "client",
    },
    "schemas": {"optim", "service", "client", "numpy", "casadi", "scipy", "fastapi"},
    "client": {"optim", "service", "numpy", "casadi", "scipy", "fastapi"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_layers_import_only_downwards(package: str) -> None:
    for path in (ROOT / package).rglob("*.py"):
        bad = _imports(path) & FORBIDDEN[package]
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize(
    "name",
    [
        "optim",
        "optim.propagation",
        "optim.design",
        "optim.studies",
        "optim.kinematics",
        "client",
        "schemas",
    ],
)
def test_all_is_the_public_surface(name: str) -> None:
    mod = importlib.import_module(name)
    public = {
        n
        for n, v in vars(mod).items()
        if not n.startswith("_")
        and not isinstance(v, types.ModuleType)
        and n not in {"annotations"}
    }
    assert set(mod.__all__) == public
