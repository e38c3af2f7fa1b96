"""The contract every Link keeps, run against each: the in-process loopback, and Zenoh clients
of a real router on loopback. The loopback is only worth its place in the other tests if it
answers as Zenoh does, so each case here runs on both and asserts the same.

Zenoh's declarations reach the other parties a moment after they are made: a case first
probes until the path works (`until`), then asserts what it is about."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from transport import (
    Congestion,
    Link,
    LinkError,
    Priority,
    Query,
    Reliability,
    Reply,
    Sample,
)
from transport._keyexpr import check, intersects

Open = Callable[[], Link]


@pytest.fixture(params=["loopback", "zenoh"])
def open_link(request: pytest.FixtureRequest) -> Open:
    opener: Open = request.getfixturevalue(f"{request.param}_links")
    return opener


class Inbox:
    """What a subscriber heard, as (key, payload)."""

    def __init__(self) -> None:
        self.got: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()

    def __call__(self, sample: Sample) -> None:
        with self._lock:
            self.got.append((sample.key, sample.payload))

    def payloads(self) -> list[bytes]:
        with self._lock:
            return [p for _, p in self.got]


def until(cond: Callable[[], bool], *, each: Callable[[], Any] | None = None) -> None:
    """Wait for `cond`, calling `each` (a probe) every round; fail after 5 s."""
    deadline = time.monotonic() + 5.0
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        if each is not None:
            each()
        time.sleep(0.02)


def answer(payload: bytes) -> Callable[[Query], None]:
    return lambda q: q.reply(payload)


def test_a_put_reaches_every_matching_subscriber_its_own_party_included(open_link: Open) -> None:
    a, b = open_link(), open_link()
    star, deep, exact, other = Inbox(), Inbox(), Inbox(), Inbox()
    a.declare_subscriber("c/*/x", star)
    a.declare_subscriber("c/**", deep)
    a.declare_subscriber("c/a/x", exact)
    a.declare_subscriber("c/b", other)
    until(lambda: bool(star.got and deep.got and exact.got), each=lambda: b.put("c/a/x", b"p"))
    until(lambda: bool(other.got), each=lambda: b.put("c/b", b"probe"))
    for box in (star, deep, exact, other):
        box.got.clear()
    b.put("c/a/x", b"one")
    b.put("c/a/y/x", b"deeper")
    b.put("c/b", b"marker")  # after the others, from the same party: it arrives after them
    until(lambda: bool(other.got))
    assert star.got == exact.got == [("c/a/x", b"one")]
    assert deep.got == [("c/a/x", b"one"), ("c/a/y/x", b"deeper"), ("c/b", b"marker")]
    assert other.got == [("c/b", b"marker")]
    a.put("c/a/x", b"own")
    until(lambda: exact.payloads()[-1:] == [b"own"])


def test_puts_from_one_party_arrive_whole_and_in_order(open_link: Open) -> None:
    a, b = open_link(), open_link()
    box = Inbox()
    a.declare_subscriber("o/k", box)
    until(lambda: bool(box.got), each=lambda: b.put("o/k", b"probe"))
    box.got.clear()
    sent = [str(i).encode() * 50 for i in range(300)]
    for p in sent:
        b.put("o/k", p, congestion=Congestion.BLOCK, priority=Priority.DATA_HIGH, express=True)
    until(lambda: len(box.got) == len(sent))
    assert box.payloads() == sent


def test_a_publisher_puts_on_its_key_until_it_is_removed(open_link: Open) -> None:
    a, b = open_link(), open_link()
    box = Inbox()
    a.declare_subscriber("p/**", box)
    pub = b.declare_publisher(
        "p/k", congestion=Congestion.BLOCK, priority=Priority.DATA, reliability=Reliability.RELIABLE
    )
    assert pub.key == "p/k"
    until(lambda: bool(box.got), each=lambda: pub.put(b"probe"))
    box.got.clear()
    pub.put(b"last")
    until(lambda: bool(box.got))
    pub.remove()
    with pytest.raises(LinkError):
        pub.put(b"after")
    pub.remove()  # again: nothing
    b.put("p/marker", b"marker")
    until(lambda: len(box.got) == 2)
    assert box.got == [("p/k", b"last"), ("p/marker", b"marker")]


def test_a_removed_subscriber_hears_nothing_more(open_link: Open) -> None:
    a, b = open_link(), open_link()
    gone, stays = Inbox(), Inbox()
    handle = a.declare_subscriber("r/k", gone)
    a.declare_subscriber("r/k", stays)
    until(lambda: bool(gone.got and stays.got), each=lambda: b.put("r/k", b"probe"))
    handle.remove()
    handle.remove()  # again: nothing
    before = len(gone.got)
    b.put("r/k", b"after")
    until(lambda: stays.payloads()[-1:] == [b"after"])
    assert len(gone.got) == before


def test_a_query_gets_its_queryables_answer_to_what_it_sent(open_link: Open) -> None:
    a, b = open_link(), open_link()
    seen: list[tuple[str, bytes]] = []

    def echo(q: Query) -> None:
        seen.append((q.key, q.payload))
        q.reply(q.payload[::-1])

    a.declare_queryable("q/*", echo)
    until(lambda: bool(b.query("q/probe", timeout_s=1.0)))
    assert b.query("q/one", b"abc", timeout_s=2.0) == [Reply("q/one", b"cba")]
    assert b.query("q/two", timeout_s=2.0) == [Reply("q/two", b"")]
    assert seen[-2:] == [("q/one", b"abc"), ("q/two", b"")]
    assert a.query("q/own", b"x", timeout_s=2.0) == [Reply("q/own", b"x")]  # its own party


def test_errors_come_first_then_one_reply_per_key_the_last(open_link: Open) -> None:
    a, b = open_link(), open_link()

    def several(q: Query) -> None:
        q.reply(b"first", key="m/a")
        q.reply(b"b", key="m/b")
        q.reply(b"second", key="m/a")
        q.reply_err(b"and a complaint")

    a.declare_queryable("m/*", several)
    until(lambda: bool(b.query("m/*", timeout_s=1.0)))
    replies = b.query("m/*", timeout_s=2.0)
    assert replies[0] == Reply("m/*", b"and a complaint", error=True)
    assert sorted(replies[1:], key=lambda r: r.key) == [Reply("m/a", b"second"), Reply("m/b", b"b")]


def test_a_query_nobody_answers_ends_at_once(open_link: Open) -> None:
    a, b = open_link(), open_link()
    calls: list[str] = []
    a.declare_queryable("s/k", lambda q: calls.append(q.key))  # answers nothing
    until(lambda: bool(calls), each=lambda: b.query("s/k", timeout_s=1.0))
    t0 = time.monotonic()
    assert b.query("s/k", timeout_s=5.0) == []
    assert b.query("s/nobody", timeout_s=5.0) == []
    assert time.monotonic() - t0 < 2.0


def test_a_slow_queryable_costs_the_asker_its_timeout_and_no_more(open_link: Open) -> None:
    a, b = open_link(), open_link()
    release, started = threading.Event(), threading.Event()

    def slow(q: Query) -> None:
        if q.payload == b"slow":
            started.set()
            release.wait(5.0)
        q.reply(q.payload)

    a.declare_queryable("t/k", slow)
    until(lambda: bool(b.query("t/k", b"fast", timeout_s=1.0)))
    t0 = time.monotonic()
    replies = b.query("t/k", b"slow", timeout_s=0.3)
    took = time.monotonic() - t0
    assert started.is_set() and replies == [Reply("t/k", b"Timeout", error=True)]
    assert 0.25 < took < 2.0
    release.set()
    assert b.query("t/k", b"again", timeout_s=2.0) == [Reply("t/k", b"again")]


def test_a_reply_on_a_key_the_query_did_not_ask_for_is_refused(open_link: Open) -> None:
    a, b = open_link(), open_link()
    refused: list[LinkError] = []

    def astray(q: Query) -> None:
        try:
            q.reply(b"", key="u/elsewhere")
        except LinkError as e:
            refused.append(e)

    a.declare_queryable("u/k", astray)
    until(lambda: bool(refused), each=lambda: b.query("u/k", timeout_s=1.0))
    assert b.query("u/k", timeout_s=2.0) == []


def test_a_removed_queryable_answers_no_more(open_link: Open) -> None:
    a, b = open_link(), open_link()
    handle = a.declare_queryable("v/k", answer(b"yes"))
    until(lambda: bool(b.query("v/k", timeout_s=1.0)))
    handle.remove()
    until(lambda: b.query("v/k", timeout_s=1.0) == [])


def test_a_failing_callback_is_logged_and_the_link_goes_on(
    open_link: Open, caplog: pytest.LogCaptureFixture
) -> None:
    a, b = open_link(), open_link()
    box = Inbox()

    def fussy(sample: Sample) -> None:
        box(sample)
        if sample.payload == b"boom":
            raise RuntimeError("boom")

    a.declare_subscriber("f/k", fussy)
    until(lambda: bool(box.got), each=lambda: b.put("f/k", b"probe"))
    b.put("f/k", b"boom")
    b.put("f/k", b"after")
    until(lambda: box.payloads()[-1:] == [b"after"])
    assert any("a callback on f/k failed" in r.getMessage() for r in caplog.records)


def test_tokens_are_alive_while_declared_and_their_link_is_open(open_link: Open) -> None:
    a, b = open_link(), open_link()
    token = a.declare_token("l/a")
    c = open_link()
    c.declare_token("l/c")
    until(lambda: sorted(b.live_tokens("l/**", timeout_s=1.0)) == ["l/a", "l/c"])
    assert b.live_tokens("l/c", timeout_s=1.0) == ["l/c"]
    token.remove()
    c.close()
    until(lambda: b.live_tokens("l/**", timeout_s=1.0) == [])


def test_invalid_keys_are_refused(open_link: Open) -> None:
    a = open_link()
    for key in ("", "bad//key", "/lead", "trail/", "a/**/**", "a/**/*"):
        with pytest.raises(LinkError):
            a.put(key, b"")
        with pytest.raises(LinkError):
            a.declare_subscriber(key, lambda s: None)
        with pytest.raises(LinkError):
            a.query(key, timeout_s=0.5)


def test_a_closed_link_refuses_work_and_its_handles_still_remove(open_link: Open) -> None:
    a = open_link()
    handle = a.declare_subscriber("z/k", lambda s: None)
    a.close()
    a.close()  # again: nothing
    handle.remove()
    with pytest.raises(LinkError):
        a.put("z/k", b"")


def test_parties_put_and_query_from_many_threads_at_once(open_link: Open) -> None:
    base, box = open_link(), Inbox()
    base.declare_subscriber("h/*/data", box)
    base.declare_queryable("h/*/ask", lambda q: q.reply(q.payload))
    parties = [open_link() for _ in range(3)]

    def ready(i: int, p: Link) -> None:
        until(lambda: bool(p.query(f"h/{i}/ask", timeout_s=1.0)))
        key = f"h/{i}/data"
        until(lambda: key in {k for k, _ in box.got}, each=lambda: p.put(key, b"probe"))

    for i, p in enumerate(parties):
        ready(i, p)
    box.got.clear()
    answered: list[bool] = []

    def work(i: int, p: Link) -> None:
        for n in range(40):
            p.put(f"h/{i}/data", str(n).encode(), congestion=Congestion.BLOCK)
            if n % 4 == 0:
                replies = p.query(f"h/{i}/ask", b"n", timeout_s=5.0)
                answered.append(replies == [Reply(f"h/{i}/ask", b"n")])

    threads = [threading.Thread(target=work, args=(i, p)) for i, p in enumerate(parties)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    until(lambda: len(box.got) == 3 * 40)
    for i in range(3):
        mine = [int(p) for k, p in box.got if k == f"h/{i}/data"]
        assert mine == list(range(40))  # each party's in its own order
    assert answered == [True] * 30


CHUNKS = st.sampled_from(["a", "b", "*", "**"])


@given(st.lists(CHUNKS, min_size=1, max_size=5), st.lists(CHUNKS, min_size=1, max_size=5))
def test_the_loopback_takes_and_matches_keys_as_zenoh_does(a: list[str], b: list[str]) -> None:
    ka, kb = "/".join(a), "/".join(b)
    valid = []
    for k in (ka, kb):
        try:
            zenoh.KeyExpr(k)
        except zenoh.ZError:
            with pytest.raises(LinkError):
                check(k)
            continue
        assert check(k) == k
        valid.append(k)
    if len(valid) == 2:
        assert intersects(ka, kb) == zenoh.KeyExpr(ka).intersects(zenoh.KeyExpr(kb))
