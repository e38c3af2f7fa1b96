"""The layers as Python loads them: the import-linter contracts (pyproject.toml, run by
`make test`) see the imports written in the code; these tests see what importing a module
really loads, package `__init__` files included."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest


def _loaded_after_import(modules: list[str], *, whole_packages: bool = True) -> set[str]:
    """The modules loaded after importing `modules` (each package with all its submodules)."""
    code = (
        "import importlib, pkgutil, sys\n"
        f"for name in {modules!r}:\n"
        "    mod = importlib.import_module(name)\n"
        f"    if {whole_packages!r} and hasattr(mod, '__path__'):\n"
        "        for info in pkgutil.walk_packages(mod.__path__, name + '.'):\n"
        "            importlib.import_module(info.name)\n"
        "print('\\n'.join(sorted(sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout
    return set(out.split())


def test_the_real_vehicle_loads_no_simulator() -> None:
    loaded = _loaded_after_import(
        [
            "vehicle_agent.control",
            "vehicle_agent.estimation",
            "vehicle_agent.model",
            "vehicle_agent.link",
            "vehicle_agent.platforms.hardware",
            "vehicle_agent.runner",
            "vehicle_agent.safety",
            "vehicle_agent.bootstrap",  # the agent's start, for --platform hardware
        ]
    )
    sim = sorted(
        m for m in loaded if m.startswith(("vehicle_agent.sim", "vehicle_agent.platforms.sim"))
    )
    assert sim == []
    assert not any(m.split(".")[0] in ("server", "agbot") for m in loaded)


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        ("viz", ("geo", "planner", "vehicle_agent", "server", "agbot", "transport")),
        (
            "planner",
            (
                "vehicle_agent",
                "server",
                "agbot",
                "viz",
                "transport",
                "fastapi",
                "zenoh",
                "sqlalchemy",
            ),
        ),
        ("geo", ("planner", "vehicle_agent", "server", "agbot", "transport")),
        ("transport", ("geo", "planner", "viz", "vehicle_agent", "server", "agbot", "fastapi")),
        (
            "protocol",
            ("geo", "planner", "vehicle_agent", "server", "agbot", "transport", "zenoh", "fastapi"),
        ),
    ],
)
def test_a_layer_loads_nothing_above_it(module: str, forbidden: tuple[str, ...]) -> None:
    loaded = _loaded_after_import([module])
    above = sorted(m for m in loaded if m.split(".")[0] in forbidden)
    assert above == []


REPO = Path(__file__).resolve().parents[1]
PRODUCT = ("agbot", "server", "vehicle_agent", "planner", "geo", "protocol", "viz", "transport")


def _imported_modules(source: str, package: tuple[str, ...]) -> set[str]:
    """Every module `source` (a module of `package`) imports, relative imports resolved,
    wherever the import stands (inside functions too). For `from M import a` both M and M.a
    count: `a` may be a module."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else ()
            module = ".".join([*base, *([node.module] if node.module else [])])
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def _modules_of(path: Path) -> set[str]:
    return _imported_modules(path.read_text(), path.relative_to(REPO).parent.parts)


def _python_files(top: str) -> list[Path]:
    return sorted(p for p in (REPO / top).rglob("*.py") if "_accel" not in p.parts)


def test_imports_are_resolved_wherever_they_stand() -> None:
    source = (
        "from .conftest import x\n"
        "from .. import conftest\n"
        "def f():\n"
        "    import tests.helpers.api\n"
        "    from ...planner import lanes\n"
    )
    found = _imported_modules(source, ("tests", "server", "api"))
    assert {
        "tests.server.api.conftest",
        "tests.server.conftest",
        "tests.helpers.api",
        "tests.planner.lanes",
    } <= found


def test_no_test_module_imports_a_conftest() -> None:
    offenders = {
        str(path.relative_to(REPO)): sorted(m for m in mods if m.split(".")[-1] == "conftest")
        for path in _python_files("tests")
        if (mods := _modules_of(path))
    }
    assert {k: v for k, v in offenders.items() if v} == {}


@pytest.mark.parametrize("package", PRODUCT)
def test_the_product_never_imports_the_tests(package: str) -> None:
    files = _python_files(package)
    assert files, f"{package} has no modules"
    offenders = {
        str(path.relative_to(REPO)): sorted(m for m in mods if m.split(".")[0] == "tests")
        for path in files
        if (mods := _modules_of(path))
    }
    assert {k: v for k, v in offenders.items() if v} == {}
