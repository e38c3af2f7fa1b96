"""The base station's rehearser: `agbot rehearse` in a worker process per rehearsal, so a
long one never holds the API's interpreter; its progress is read from its output."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
from collections import deque
from pathlib import Path

from server.rehearsal import ProgressFn, RehearsalError, RehearsalRequest

_PROGRESS = re.compile(r"leg (\d+)/(\d+) rehearsed")


class SubprocessRehearser:
    """`agbot rehearse` with `workers` processes of its own, given up after `timeout_s`."""

    def __init__(self, *, workers: int = 1, timeout_s: float = 3600.0) -> None:
        self.workers, self.timeout_s = workers, timeout_s
        self._procs: set[subprocess.Popen[str]] = set()
        self._lock = threading.Lock()

    def __call__(self, request: RehearsalRequest, out: Path, *, progress: ProgressFn) -> None:
        mission = out / "mission.json"
        mission.write_text(request.mission.model_dump_json() + "\n", encoding="utf-8")
        cmd = [sys.executable, "-m", "agbot", "rehearse", str(mission), "--out", str(out)]
        cmd += ["--row-spacing", repr(request.row_spacing), "--workers", str(self.workers)]
        if request.holes:
            holes = out / "keep_out.geojson"
            feats = [{"type": "Feature", "properties": {}, "geometry": g} for g in request.holes]
            holes.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
            cmd += ["--keep-out", str(holes)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        with self._lock:
            self._procs.add(proc)
        timer = threading.Timer(self.timeout_s, proc.kill)
        timer.start()
        errors: deque[str] = deque(maxlen=5)
        reader = threading.Thread(target=lambda: errors.extend(proc.stderr or ()), daemon=True)
        reader.start()
        try:
            for line in proc.stdout or ():
                m = _PROGRESS.search(line)
                if m:
                    progress(int(m[1]), int(m[2]))
            code = proc.wait()
            reader.join(timeout=5.0)
        finally:
            timer.cancel()
            with self._lock:
                self._procs.discard(proc)
        if code != 0:
            said = " ".join(e.strip() for e in errors if e.strip())[-500:]
            raise RehearsalError(f"the rehearsal stopped (exit {code}): {said or 'no message'}")

    def close(self) -> None:
        with self._lock:
            procs = list(self._procs)
        for p in procs:
            p.kill()
