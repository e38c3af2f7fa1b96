"""The optional compiled plant: the same numbers as the pure-Python one, and never stale."""

import json
import os
import shutil

import numpy as np
import pytest

from bench.cases import circle
from protocol import VehicleParams
from vehicle_agent import accel
from vehicle_agent.sim.replay import ReplayInput, replay
from vehicle_agent.sim.simulator import Simulation


def test_freshness_follows_the_sources(tmp_path):
    root = tmp_path / "repo"
    for rel in accel.SOURCES.values():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(accel.ROOT / rel, root / rel)
    dest = tmp_path / "accel"
    copies = accel.generate(root, dest)
    assert accel.is_fresh(dest, root)
    # every copy imports the other copies, never the pure modules they were made from
    for copy in copies:
        imports = [
            line for line in copy.read_text().splitlines() if line.startswith(("from ", "import "))
        ]
        for pure in accel.MODULES.values():
            assert not any(pure in line.split() for line in imports), (copy.name, pure)
    assert "vehicle_agent._accel.kinematics" in (dest / "plant.py").read_text()
    (root / accel.SOURCES["kinematics"]).write_text("# edited\n")  # a later edit of a source
    assert not accel.is_fresh(dest, root)
    (dest / accel.MANIFEST).write_text("not json")
    assert not accel.is_fresh(dest, root)
    assert not accel.is_fresh(tmp_path / "missing", root)


BUILT = all(accel.is_compiled(accel.load(name)) for name in accel.MODULES)
REQUIRED = os.environ.get("AGBOT_REQUIRE_ACCEL") == "1"


@pytest.mark.skipif(not BUILT and not REQUIRED, reason="compiled modules not built")
def test_compiled_modules_are_built_and_give_the_same_trajectories():
    assert BUILT, "make builds the compiled modules: they should be here and fresh"
    manifest = json.loads((accel.ACCEL_DIR / accel.MANIFEST).read_text())
    assert set(manifest) == set(accel.SOURCES)
    sc = circle(2).model_copy(update={"duration_s": 15.0})
    a = Simulation(sc, accelerated=False).run()
    b = Simulation(sc, accelerated=True).run()
    assert (a.implementation, b.implementation) == ("python", "compiled")
    np.testing.assert_allclose(a.telemetry, b.telemetry, rtol=0, atol=1e-9)
    # replay goes through it too, static friction's stop and start events included
    t = np.arange(0.0, 20.0, 0.5)
    volts = np.tile([2.5, 2.5, 2.4, 2.6], (len(t), 1)) * np.sin(0.7 * t)[:, None]
    inp = ReplayInput(
        t, volts, np.column_stack([0.3 * np.sin(t), 0.2 * np.cos(t)]), (0.0, 0.0, 0.0)
    )
    r_pure = replay(inp, VehicleParams(), accelerated=False)
    r_fast = replay(inp, VehicleParams(), accelerated=True)
    assert np.count_nonzero(r_pure[:, 4] == 0.0) >= 2  # it stood still at times
    np.testing.assert_allclose(r_pure, r_fast, rtol=0, atol=1e-9)
