"""The layers as Python loads them: the import-linter contracts (pyproject.toml, run by
`make test`) see the imports written in the code; these tests see what importing a module
really loads, package `__init__` files included."""

from __future__ import annotations

import subprocess
import sys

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
