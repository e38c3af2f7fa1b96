"""Photos to weed map against the ground truth (issue 5): Pearson r of the map's cells with
the seeded weed field, over several seeds; and the time per photo analysed."""

from __future__ import annotations

import statistics
import time
from typing import Any

from agbot.weed_survey import survey

SEEDS = (1, 2, 3, 4, 5)


def run() -> dict[str, Any]:
    rows = []
    for seed in SEEDS:
        t0 = time.perf_counter()
        s = survey(seed)
        wall = time.perf_counter() - t0
        rows.append({"seed": seed, "r": s.pearson_r, "mae_pct": s.mae_pct,
                     "truth_mean_pct": s.truth_mean_pct, "photos": s.photos,
                     "ms_per_photo": 1e3 * wall / s.photos})  # fmt: skip
    rs = [r["r"] for r in rows]
    return {"runs": rows, "r_median": statistics.median(rs), "r_min": min(rs)}


def report(res: dict[str, Any]) -> str:
    lines = ["weed map from photos (40 x 60 m, samples every 4 m on every 2nd lane, 1 m cells):"]
    for r in res["runs"]:
        lines.append(
            f"  seed {r['seed']}: r {r['r']:.3f}, MAE {r['mae_pct']:.2f} points "
            f"(truth mean {r['truth_mean_pct']:.2f} %), {r['photos']} photos, "
            f"{r['ms_per_photo']:.0f} ms per photo (render + analysis)"
        )
    lines.append(f"  Pearson r median {res['r_median']:.3f}, min {res['r_min']:.3f} (goal >= 0.8)")
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))
