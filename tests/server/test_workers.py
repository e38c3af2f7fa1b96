"""The planning pool: real worker processes, bounded, killed over budget or when cancelled."""

from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path

import pytest

from planner import FieldError, local_polygon
from planner.limits import PlanTimeoutError
from server.errors import BusyError
from server.workers import PlanPool


def sleep_writing_pid(path: str, seconds: float) -> None:
    Path(path).write_text(str(os.getpid()))
    time.sleep(seconds)


def refuse() -> None:
    raise FieldError("no lane fits", loc=("row_spacing",))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead too
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split(") ")[-1][0] != "Z"


def _pid(path: Path, timeout: float = 30.0) -> int:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and path.read_text():
            return int(path.read_text())
        time.sleep(0.02)
    raise AssertionError("the worker never started")


def test_a_plan_comes_back_with_its_result_or_its_error() -> None:
    async def go() -> None:
        pool = PlanPool(workers=1, queue=0, budget_s=60.0)
        try:
            fld = await pool.run(local_polygon, [(0, 0), (50, 0), (50, 30), (0, 30)])
            assert abs(fld.area_m2 - 1500.0) < 1e-6
            with pytest.raises(FieldError) as e:
                await pool.run(refuse)
            assert e.value.loc == ("row_spacing",)  # the location survives the trip
            assert pool.admitted == 0
        finally:
            pool.close()

    asyncio.run(go())


def test_a_full_pool_refuses_with_a_retry_after(tmp_path: Path) -> None:
    async def go() -> None:
        pool = PlanPool(workers=1, queue=1, budget_s=60.0)
        try:
            a = asyncio.ensure_future(pool.run(sleep_writing_pid, str(tmp_path / "a"), 30.0))
            b = asyncio.ensure_future(pool.run(sleep_writing_pid, str(tmp_path / "b"), 30.0))
            await asyncio.sleep(0)  # both admitted: one runs, one waits
            with pytest.raises(BusyError) as e:
                await pool.run(sleep_writing_pid, str(tmp_path / "c"), 30.0)
            assert e.value.retry_after_s >= 1
            pid = await asyncio.to_thread(_pid, tmp_path / "a")
            for t in (a, b):
                t.cancel()
            await asyncio.gather(a, b, return_exceptions=True)
            assert not _alive(pid)  # cancelled: killed, not left running
            assert not (tmp_path / "b").exists()  # the waiting one never started
            assert pool.admitted == 0
        finally:
            pool.close()

    asyncio.run(go())


def test_a_plan_over_its_budget_is_killed(tmp_path: Path) -> None:
    async def go() -> None:
        pool = PlanPool(workers=1, queue=0, budget_s=3.0)
        try:
            t0 = time.monotonic()
            with pytest.raises(PlanTimeoutError):
                await pool.run(sleep_writing_pid, str(tmp_path / "a"), 120.0)
            assert time.monotonic() - t0 < 60.0  # not the two minutes it asked for
            try:
                pid = _pid(tmp_path / "a", timeout=15.0)
            except AssertionError:
                # on a very busy machine the budget can run out before the worker begins:
                # killed then, it never writes its pid (alive, it would within 15 s)
                return
            assert not _alive(pid)
        finally:
            pool.close()

    asyncio.run(go())
