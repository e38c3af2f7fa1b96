"""The planning pool: plans are made in worker processes, a few at once, off the event loop
and outside any database session.

Each plan gets a process of its own, forked from a forkserver that has the planner imported
already (a fork costs milliseconds; a runaway plan is killed, not waited for). At most
`workers` run at once and `queue` more wait; beyond that `PlanPool.run` raises `BusyError`
(the API's 503 with Retry-After). A plan over its time budget is killed (`PlanTimeoutError`,
a 422), and so is one whose caller is cancelled: a client that goes away, or the server
stopping.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.context import ForkServerContext
from multiprocessing.process import BaseProcess
from typing import Any, TypeVar

from planner.limits import PlanTimeoutError
from server.errors import BusyError

log = logging.getLogger(__name__)
T = TypeVar("T")
# imported once by the forkserver, so that each worker forked from it starts warm
PRELOAD = ["server.planning"]


def _work(out: Connection, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
    """The worker process: `fn(*args)`, its result or its exception sent back."""
    try:
        res: tuple[bool, Any] = (True, fn(*args))
    except Exception as e:  # sent to the caller, who raises it
        res = (False, e)
    try:
        out.send(res)
    except BrokenPipeError:
        pass  # the caller went away (its client left): no one is waiting for the answer
    finally:
        out.close()


class PlanPool:
    """At most `workers` plans at once, `queue` more waiting, each at most `budget_s`."""

    def __init__(self, *, workers: int, queue: int, budget_s: float) -> None:
        self.workers, self.queue, self.budget_s = workers, queue, budget_s
        self._ctx: ForkServerContext = multiprocessing.get_context("forkserver")
        self._ctx.set_forkserver_preload(PRELOAD)
        self._slots = asyncio.Semaphore(workers)
        self._admitted = 0  # running plus waiting
        self._procs: set[BaseProcess] = set()
        self._closed = False

    @property
    def admitted(self) -> int:
        return self._admitted

    def retry_after_s(self) -> int:
        """A guess at when a slot frees: half a budget, at least a second."""
        return max(1, round(self.budget_s / 2))

    async def run(self, fn: Callable[..., T], /, *args: Any) -> T:
        """`fn(*args)` in a worker process: its result, or the exception it raised. Cancelling
        the caller kills the worker."""
        if self._closed or self._admitted >= self.workers + self.queue:
            raise BusyError(
                f"{self.workers} plans are being made and {self.queue} wait: try again soon",
                retry_after_s=self.retry_after_s(),
            )
        self._admitted += 1
        try:
            async with self._slots:
                return await self._in_process(fn, args)
        finally:
            self._admitted -= 1

    async def _in_process(self, fn: Callable[..., T], args: tuple[Any, ...]) -> T:
        loop = asyncio.get_running_loop()
        recv, send = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(target=_work, args=(send, fn, args), daemon=True)
        await asyncio.to_thread(proc.start)  # the forkserver's first start takes a while
        send.close()
        self._procs.add(proc)
        ready: asyncio.Future[None] = loop.create_future()

        def readable() -> None:
            if not ready.done():
                ready.set_result(None)

        loop.add_reader(recv.fileno(), readable)
        try:
            try:
                await asyncio.wait_for(ready, timeout=self.budget_s)
            except TimeoutError:
                raise PlanTimeoutError(
                    f"planning took over its {self.budget_s:g} s budget: plan a smaller "
                    "field or space the rows or samples wider"
                ) from None
            loop.remove_reader(recv.fileno())
            try:
                ok, value = await asyncio.to_thread(recv.recv)
            except EOFError:  # it died without an answer (killed, or out of memory)
                raise RuntimeError(f"the planning worker died (exit {proc.exitcode})") from None
            if not ok:
                raise value
            out: T = value
            return out
        finally:
            loop.remove_reader(recv.fileno())
            recv.close()
            # waiting for the worker's exit (a 50 ha plan's process takes a while to tear
            # down) is not the event loop's work: /health would wait as long. It is no
            # longer close()'s to stop from here on
            self._procs.discard(proc)
            await asyncio.to_thread(_stop, proc)

    def close(self) -> None:
        """Kill whatever still runs (the server is stopping)."""
        self._closed = True
        for proc in list(self._procs):
            _stop(proc)
        self._procs.clear()


def _stop(proc: BaseProcess) -> None:
    if proc.is_alive():
        proc.kill()
    with contextlib.suppress(Exception):
        proc.join(2.0)
    with contextlib.suppress(ValueError):
        proc.close()
