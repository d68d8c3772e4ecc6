"""Layer rules and public surfaces (DESIGN.md: arrows point one way)."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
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
            names |= {_layer(a.name) for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(_layer(node.module))
    return names


def _layer(module: str) -> str:
    """The layer (or the outside package) a module belongs to: ``caldoe.optim.x`` is
    optim's; a bare ``optim`` (the folder's name, not installed) counts as optim too."""
    parts = module.split(".")
    return parts[1] if parts[0] == "caldoe" and len(parts) > 1 else parts[0]


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_layers_import_only_downwards(package: str) -> None:
    for path in (ROOT / package).rglob("*.py"):
        bad = _imports(path) & FORBIDDEN[package]
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize(
    "name",
    [
        "caldoe.optim",
        "caldoe.optim.propagation",
        "caldoe.optim.design",
        "caldoe.optim.studies",
        "caldoe.optim.analysis",
        "caldoe.optim.kinematics",
        "caldoe.client",
        "caldoe.schemas",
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


#: The repository's folders installed under the caldoe namespace (examples: the example
#: requests, data read by the service).
LAYERS = ("optim", "schemas", "service", "client", "examples")


def test_every_subpackage_is_installed() -> None:
    """pyproject.toml lists the packages of the caldoe namespace by hand (the folders are
    mapped under it): a new folder with an ``__init__.py`` must be listed there too."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {
        "caldoe." + ".".join(p.parent.relative_to(ROOT).parts)
        for layer in LAYERS
        for p in (ROOT / layer).rglob("__init__.py")
    }
    assert folders | {"caldoe"} == set(config["packages"])
    assert config["package-dir"] == {"caldoe": "caldoe"} | {
        f"caldoe.{layer}": layer for layer in LAYERS
    }
    # the example requests ship with the package (the page starts from them)
    assert config["package-data"]["caldoe.examples"] == ["*.json", "*.csv"]  # network data


def test_the_import_contracts_hold() -> None:
    """pyproject.toml's import-linter contracts: the layers of optim (ground < propagation <
    robot < models < studies < analysis < consumers < catalogue), the service above the
    core, the client on the schemas only, the models independent of each other."""
    out = subprocess.run(
        ["bash", str(ROOT / ".ci" / "lint-imports")],
        capture_output=True,
        text=True,
        timeout=300,
        env={"PYTHON": sys.executable, "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert "0 broken" in out.stdout
