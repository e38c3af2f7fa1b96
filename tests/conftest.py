from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

import pytest
from hypothesis import HealthCheck, settings

from protocol.transport import ZenohEndpoints
from tests.helpers.chromium import headless_chromium
from tests.helpers.links import parties
from transport import Link, Loopback, LoopbackLink, ZenohLink
from vehicle_agent.sim.harness import free_port

if TYPE_CHECKING:
    from playwright.sync_api import Browser

settings.register_profile(
    "default", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
# HYPOTHESIS_PROFILE=thorough: 30x the examples, for hunting rare counterexamples before CI does
settings.register_profile(
    "thorough", max_examples=2000, deadline=None, suppress_health_check=list(HealthCheck)
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    """Debian's chromium under Playwright (the Makefile installs it; never downloaded). One
    per test module: while Playwright's sync API is up, its event loop counts as running in
    this thread, so a later module's `asyncio.run` on the same worker would be refused."""
    with headless_chromium() as b:
        yield b


@pytest.fixture
def router() -> Iterator[str]:
    """A Zenoh router on a free loopback port: its endpoint."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    r = ZenohLink(ZenohEndpoints(mode="router", listen=[ep]))
    yield ep
    r.close()


@pytest.fixture
def zenoh_links(router: str) -> Iterator[Callable[[], Link]]:
    """Opens another client of `router` on each call (all closed after the test)."""
    yield from parties(lambda: ZenohLink(ZenohEndpoints(mode="client", connect=[router])))


@pytest.fixture
def loopback_links() -> Iterator[Callable[[], Link]]:
    """Opens another party on one in-process loopback on each call (closed after the test)."""
    loopback = Loopback()
    yield from parties(lambda: LoopbackLink(loopback))
