"""LossyLink: every message it drops is one draw of a seeded stream (so a run repeats), and
inside a link cut everything is lost either way. On the loopback, where nothing else is."""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable

import pytest

from transport import Link, LossyLink, MessageLoss, Query, Sample

Open = Callable[[], Link]


def _stream(rate: float, seed: int) -> Callable[[], bool]:
    """The drops MessageLoss(rate, seed) decides, in order, computed independently."""
    rng = random.Random(seed)
    return lambda: rng.random() < rate


def _wait(cond: Callable[[], bool]) -> None:
    deadline = time.monotonic() + 5.0
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def test_puts_are_dropped_by_the_seeded_stream_and_counted(loopback_links: Open) -> None:
    base = loopback_links()
    got: list[bytes] = []
    base.declare_subscriber("k/**", lambda s: got.append(s.payload))
    loss = MessageLoss(0.3, seed=7)
    lossy = LossyLink(loopback_links(), loss)
    pub = lossy.declare_publisher("k/pub")
    sent = [str(i).encode() for i in range(400)]
    for i, p in enumerate(sent):  # both ways out: puts and a publisher's
        if i % 2:
            lossy.put("k/put", p)
        else:
            pub.put(p)
    drops = _stream(0.3, 7)
    expected = [p for p in sent if not drops()]
    base.put("k/end", b"end")  # the loopback delivers in the order of the puts: the last
    _wait(lambda: got[-1:] == [b"end"])
    assert got[:-1] == expected
    assert loss.dropped == len(sent) - len(expected) and loss.passed == len(expected)
    assert 80 < loss.dropped < 160  # about 30 %


def test_the_same_seed_loses_the_same_messages_another_seed_others(loopback_links: Open) -> None:
    def run(seed: int) -> list[int]:
        base = loopback_links()
        got: list[int] = []
        base.declare_subscriber("d/k", lambda s: got.append(int(s.payload)))
        lossy = LossyLink(loopback_links(), MessageLoss(0.5, seed=seed))
        for i in range(100):
            lossy.put("d/k", str(i).encode())
        base.put("d/k", b"-1")
        _wait(lambda: got[-1:] == [-1])
        return got[:-1]

    assert run(1) == run(1)
    assert run(1) != run(2)


def test_a_query_is_lost_on_the_way_out_or_its_answer_on_the_way_back(
    loopback_links: Open,
) -> None:
    served: list[bytes] = []

    def serve(q: Query) -> None:
        served.append(q.payload)
        q.reply(q.payload)

    loopback_links().declare_queryable("q/k", serve)
    loss = MessageLoss(0.4, seed=3)
    lossy = LossyLink(loopback_links(), loss)
    drops = _stream(0.4, 3)
    want_served, want_answered = [], []
    for i in range(200):
        p = str(i).encode()
        got = lossy.query("q/k", p, timeout_s=2.0)
        if drops():
            assert got == []  # lost on the way out: the base never saw it
            continue
        want_served.append(p)
        if drops():
            assert got == []  # lost on the way back, after the base acted on it
        else:
            want_answered.append(p)
            assert [r.payload for r in got] == [p]
    assert served == want_served and 0 < len(want_answered) < len(want_served) < 200


def test_error_replies_pass_without_a_draw(loopback_links: Open) -> None:
    loopback_links().declare_queryable("e/k", lambda q: q.reply_err(b"no"))
    loss = MessageLoss(0.5, seed=11)
    lossy = LossyLink(loopback_links(), loss)
    drops = _stream(0.5, 11)
    for _ in range(50):
        got = lossy.query("e/k", timeout_s=2.0)
        assert [(r.payload, r.error) for r in got] == ([] if drops() else [(b"no", True)])
    assert loss.dropped + loss.passed == 50  # one draw per query: the request's


def test_what_arrives_is_lost_too_samples_and_queries(loopback_links: Open) -> None:
    loss = MessageLoss(0.5, seed=5)
    lossy = LossyLink(loopback_links(), loss)
    heard: list[bytes] = []
    asked: list[bytes] = []
    lock = threading.Lock()

    def hear(s: Sample) -> None:
        with lock:
            heard.append(s.payload)

    lossy.declare_subscriber("in/data", hear)

    def ask(q: Query) -> None:
        asked.append(q.payload)
        q.reply(b"")

    lossy.declare_queryable("in/ask", ask)
    other = loopback_links()
    drops = _stream(0.5, 5)
    want_heard, want_asked = [], []
    for i in range(100):
        p = str(i).encode()
        other.put("in/data", p)

        def drawn(n: int = 2 * i + 1) -> bool:  # the sample's draw before the query's
            return loss.dropped + loss.passed == n

        _wait(drawn)
        if not drops():
            want_heard.append(p)
        answered = other.query("in/ask", p, timeout_s=2.0)
        if drops():
            assert answered == []  # unanswered: the callback never ran
        else:
            want_asked.append(p)
    assert heard == want_heard and asked == want_asked


def test_inside_a_cut_everything_is_lost_and_outside_nothing(loopback_links: Open) -> None:
    now = [0.0]
    loss = MessageLoss(0.0, cuts=[(10.0, 20.0)], clock=lambda: now[0])
    base = loopback_links()
    got: list[float] = []
    base.declare_subscriber("c/k", lambda s: got.append(float(s.payload)))
    base.declare_queryable("c/ask", lambda q: q.reply(b"here"))
    lossy = LossyLink(loopback_links(), loss)
    answered = []
    for t in (0.0, 9.9, 10.0, 15.0, 19.99, 20.0, 30.0):
        now[0] = t
        lossy.put("c/k", str(t).encode())
        answered.append(bool(lossy.query("c/ask", timeout_s=2.0)))
    base.put("c/k", b"-1")
    _wait(lambda: got[-1:] == [-1.0])
    assert got[:-1] == [0.0, 9.9, 20.0, 30.0]
    assert answered == [True, True, False, False, False, True, True]
    assert loss.cut_dropped == 6 and loss.dropped == 0  # a put and a query each, 3 times


def test_liveliness_passes_and_closing_closes_the_inner_link(loopback_links: Open) -> None:
    inner = loopback_links()
    lossy = LossyLink(inner, MessageLoss(0.9, seed=0))
    token = lossy.declare_token("t/k")
    assert loopback_links().live_tokens("t/**", timeout_s=1.0) == ["t/k"]
    token.remove()
    lossy.close()
    with pytest.raises(Exception, match="closed"):
        inner.put("t/k", b"")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rate": 1.0}, "not in"),
        ({"rate": -0.1}, "not in"),
        ({"rate": 0.1, "cuts": [(5.0, 5.0)], "clock": time.monotonic}, "ends before"),
        ({"rate": 0.1, "cuts": [(1.0, 2.0)]}, "need a clock"),
    ],
)
def test_impossible_losses_are_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        MessageLoss(**kwargs)  # type: ignore[arg-type]
