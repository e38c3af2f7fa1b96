"""Plans of the repository's fields as `agbot plan` writes them, kept to compare byte for byte.

`python -m tests.helpers.golden` (re)writes `tests/data/golden/`: only when a change is meant to
change plans, and the commit says why.
"""

from __future__ import annotations

import gzip
import hashlib
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FIELDS = ROOT / "tests" / "data" / "fields"
GOLDEN = ROOT / "tests" / "data" / "golden"


@dataclass(frozen=True)
class Case:
    name: str
    args: tuple[str, ...]


CASES = (
    Case("nl_188_0deg", (str(FIELDS / "nl_field_188.wkt"), "--row-spacing", "0.5",
                         "--sowing-direction-deg", "0")),
    Case("ee_103_30deg", (str(FIELDS / "ee_field_103.wkt"), "--row-spacing", "0.5",
                          "--sowing-direction-deg", "30", "--headland", "6")),
    Case("ee_103_30deg_coverage", (str(FIELDS / "ee_field_103.wkt"), "--row-spacing", "0.5",
                                   "--sowing-direction-deg", "30", "--headland", "6",
                                   "--mode", "coverage")),
    Case("ee_130_100deg", (str(FIELDS / "ee_field_130.wkt"), "--row-spacing", "0.25",
                           "--sowing-direction-deg", "100", "--sample-spacing", "15",
                           "--sample-every-lanes", "6")),
    Case("at_zones_55deg", (str(FIELDS / "at_isoxml_zones.geojson"), "--feature", "border",
                            "--hole", "zone3", "--row-spacing", "0.5",
                            "--sowing-direction-deg", "55", "--speed", "0.8")),
    Case("nl_188_ab", (str(FIELDS / "nl_field_188.wkt"), "--row-spacing", "1.0",
                       "--ab", "6.54142,51.89677,6.54118,51.89681",
                       "--entry", "6.5405,51.8972")),
    Case("demo_plot_staggered", (str(ROOT / "agbot" / "fields" / "demo_plot.geojson"),
                                 "--row-spacing", "0.5", "--sowing-direction-deg", "0",
                                 "--headland", "3", "--sample-spacing", "4",
                                 "--sample-across", "3", "--sample-pattern", "staggered")),
    Case("demo_plot", (str(ROOT / "agbot" / "fields" / "demo_plot.geojson"), "--row-spacing", "0.5",
                       "--sowing-direction-deg", "0", "--headland", "3",
                       "--sample-spacing", "4", "--sample-every-lanes", "2")),
)  # fmt: skip


def plan_bytes(case: Case) -> tuple[bytes, bytes]:
    """The mission JSON and plan GeoJSON `agbot plan` writes for `case`."""
    from agbot.cli import main

    with tempfile.TemporaryDirectory() as d:
        mission, geojson = Path(d) / "m.json", Path(d) / "m.geojson"
        code = main(["plan", *case.args, "--out", str(mission), "--geojson", str(geojson)])
        if code != 0:
            raise RuntimeError(f"agbot plan {case.name} exited {code}")
        return mission.read_bytes(), geojson.read_bytes()


def golden_paths(case: Case) -> tuple[Path, Path]:
    return GOLDEN / f"{case.name}.mission.json.gz", GOLDEN / f"{case.name}.geojson.gz"


def read_golden(case: Case) -> tuple[bytes, bytes]:
    m, g = golden_paths(case)
    return gzip.decompress(m.read_bytes()), gzip.decompress(g.read_bytes())


def sha(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()[:16]


def write_all() -> None:
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for case in CASES:
        mission, geojson = plan_bytes(case)
        for path, data in zip(golden_paths(case), (mission, geojson), strict=True):
            # mtime 0: the archive's bytes depend only on the plan
            path.write_bytes(gzip.compress(data, compresslevel=9, mtime=0))
        print(f"{case.name}: mission {sha(mission)}, geojson {sha(geojson)}", file=sys.stderr)


if __name__ == "__main__":
    write_all()
